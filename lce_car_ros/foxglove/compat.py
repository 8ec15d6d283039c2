"""Both WebSocket subprotocols on one address: a thin TCP adapter in front of the SDK's server.

foxglove-sdk 0.30.3 accepts only the subprotocol ``foxglove.sdk.v1`` (and ``.v1.1``) and answers
HTTP 400 to a client that offers only ``foxglove.websocket.v1`` (Lichtblick, older Foxglove
versions, clients written from the published specification). The two are the same protocol
under two names (Foxglove's own statement; Lichtblick and Flora accept the new name by adding it
to their list), so the adapter only renames:

* it listens on the live view's public address and passes each connection to the SDK's server,
  which listens on an ephemeral loopback port only;
* in a client's HTTP upgrade request (at most :data:`MAX_HEAD` bytes, within
  :data:`HEAD_TIMEOUT_S`) that offers ``foxglove.websocket.v1`` and no ``foxglove.sdk.*``, the
  ``Sec-WebSocket-Protocol`` header becomes ``foxglove.sdk.v1``, and in the server's 101 reply
  it goes back to ``foxglove.websocket.v1``; a request offering ``foxglove.sdk.v1`` passes
  unchanged (``Sec-WebSocket-Accept`` depends on the key only, not on the protocol);
* after the handshake, bytes pass untouched both ways. One thread pumps every connection
  (non-blocking sockets, a selector); a peer that does not read has at most :data:`MAX_PENDING`
  bytes queued for it, after which its other side is not read until it drains (the SDK's own
  per-client backlog then drops old messages, as for a slow client without the adapter).

A connection whose head is too long, too slow or not HTTP is closed. The SDK sees every client as
coming from 127.0.0.1 (the adapter).
"""

from __future__ import annotations

import contextlib
import selectors
import socket
import threading
import time

OLD = b"foxglove.websocket.v1"
NEW = b"foxglove.sdk.v1"
MAX_HEAD = 16384  # bytes of an HTTP request or response head
HEAD_TIMEOUT_S = 10.0
MAX_PENDING = 1 << 18  # bytes queued for one side before the other side is no longer read
CHUNK = 65536
TURN_S = 0.05


def rewrite_request(head: bytes) -> tuple[bytes, bool]:
    """The request head with ``foxglove.websocket.v1`` offered as ``foxglove.sdk.v1`` where it
    offers no ``foxglove.sdk.*``; and whether it was renamed."""
    lines = head.split(b"\r\n")
    offered = [t.strip() for line in lines if line.lower().startswith(b"sec-websocket-protocol:")
               for t in line.split(b":", 1)[1].split(b",")]
    if OLD not in offered or any(t.startswith(b"foxglove.sdk.") for t in offered):
        return head, False
    kept = [line for line in lines if not line.lower().startswith(b"sec-websocket-protocol:")]
    return b"\r\n".join([kept[0], b"Sec-WebSocket-Protocol: " + NEW, *kept[1:]]), True


def rewrite_response(head: bytes) -> bytes:
    """The server's reply head with the chosen ``foxglove.sdk.v1`` named ``foxglove.websocket.v1``."""
    lines = head.split(b"\r\n")
    out = [b"Sec-WebSocket-Protocol: " + OLD if line.lower().startswith(b"sec-websocket-protocol:")
           and line.split(b":", 1)[1].strip() == NEW else line for line in lines]
    return b"\r\n".join(out)


def _read_head(sock: socket.socket, deadline: float) -> tuple[bytes, bytes] | None:
    """(head including its blank line, the bytes after it), or None: too long, too slow, closed."""
    data = b""
    while b"\r\n\r\n" not in data:
        left = deadline - time.monotonic()
        if left <= 0 or len(data) > MAX_HEAD:
            return None
        sock.settimeout(left)
        try:
            got = sock.recv(4096)
        except OSError:
            return None
        if not got:
            return None
        data += got
    end = data.index(b"\r\n\r\n") + 4
    if end > MAX_HEAD:
        return None
    return data[:end], data[end:]


class _Pipe:
    """One client and its upstream connection, each with the bytes queued for it."""

    def __init__(self, client: socket.socket, upstream: socket.socket) -> None:
        self.ends = (client, upstream)
        self.pending = {client: bytearray(), upstream: bytearray()}

    def other(self, sock: socket.socket) -> socket.socket:
        return self.ends[1] if sock is self.ends[0] else self.ends[0]


class SubprotocolAdapter:
    """Listens on ``host``:``port`` (0: any free port) and passes connections to 127.0.0.1:``upstream_port``.

    :class:`OSError` from the constructor if it cannot listen there."""

    def __init__(self, host: str, port: int, upstream_port: int) -> None:
        self.upstream_port = upstream_port
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self._listener = socket.socket(family, socket.SOCK_STREAM)
        try:
            self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._listener.bind((host, port))
            self._listener.listen(128)
        except OSError:
            self._listener.close()
            raise
        self._listener.setblocking(False)
        self.port = int(self._listener.getsockname()[1])
        self._selector = selectors.DefaultSelector()
        self._selector.register(self._listener, selectors.EVENT_READ, None)
        self._pipes: dict[socket.socket, _Pipe] = {}
        self._watching: dict[socket.socket, int] = {}  # the selector events each end is registered for
        self._new: list[_Pipe] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.renamed = 0  # handshakes renamed from foxglove.websocket.v1
        self._thread = threading.Thread(target=self._run, name="lce_car_foxglove_adapter", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            self._adopt()
            for key, events in self._selector.select(TURN_S):
                sock: socket.socket = key.fileobj  # type: ignore[assignment]
                if sock is self._listener:
                    self._accept()
                    continue
                pipe = self._pipes.get(sock)
                if pipe is None:
                    continue
                if events & selectors.EVENT_WRITE and not self._flush(sock, pipe):
                    continue
                if events & selectors.EVENT_READ:
                    self._pump(sock, pipe)

    def _accept(self) -> None:
        try:
            client, _address = self._listener.accept()
        except OSError:
            return
        threading.Thread(target=self._handshake, args=(client,), daemon=True).start()

    def _handshake(self, client: socket.socket) -> None:
        """The upgrade, renamed where needed, on a thread of its own (blocking, bounded by HEAD_TIMEOUT_S)."""
        deadline = time.monotonic() + HEAD_TIMEOUT_S
        upstream = None
        try:
            request = _read_head(client, deadline)
            if request is None:
                raise OSError("no upgrade request")
            head, rest = request
            head, renamed = rewrite_request(head)
            upstream = socket.create_connection(("127.0.0.1", self.upstream_port), timeout=HEAD_TIMEOUT_S)
            upstream.sendall(head + rest)
            reply = _read_head(upstream, deadline)
            if reply is None:
                raise OSError("no upgrade reply")
            answer, more = reply
            client.settimeout(HEAD_TIMEOUT_S)
            client.sendall((rewrite_response(answer) if renamed else answer) + more)
        except OSError:
            for s in (client, upstream):
                if s is not None:
                    with contextlib.suppress(OSError):
                        s.close()
            return
        if renamed:
            self.renamed += 1
        for s in (client, upstream):
            s.setblocking(False)
        with self._lock:
            if self._stop.is_set():
                client.close()
                upstream.close()
                return
            self._new.append(_Pipe(client, upstream))

    def _adopt(self) -> None:
        with self._lock:
            new, self._new = self._new, []
        for pipe in new:
            for s in pipe.ends:
                self._pipes[s] = pipe
                self._selector.register(s, selectors.EVENT_READ, None)
                self._watching[s] = selectors.EVENT_READ

    def _interest(self, pipe: _Pipe) -> None:
        """Watch each end for reading while its peer is not backed up, for writing while it has bytes queued."""
        for s in pipe.ends:
            if s not in self._pipes:
                return
            events = 0
            if len(pipe.pending[pipe.other(s)]) < MAX_PENDING:
                events |= selectors.EVENT_READ
            if pipe.pending[s]:
                events |= selectors.EVENT_WRITE
            was = self._watching.get(s, 0)
            if events == was:
                continue
            with contextlib.suppress(KeyError, ValueError, OSError):
                if not events:
                    self._selector.unregister(s)
                elif not was:
                    self._selector.register(s, events, None)
                else:
                    self._selector.modify(s, events, None)
            self._watching[s] = events

    def _pump(self, sock: socket.socket, pipe: _Pipe) -> None:
        try:
            data = sock.recv(CHUNK)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            self._drop(pipe)
            return
        peer = pipe.other(sock)
        pipe.pending[peer] += data
        self._flush(peer, pipe)

    def _flush(self, sock: socket.socket, pipe: _Pipe) -> bool:
        """Send what is queued for ``sock``; False if the pipe broke."""
        queued = pipe.pending[sock]
        while queued:
            try:
                sent = sock.send(queued)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self._drop(pipe)
                return False
            del queued[:sent]
        self._interest(pipe)
        return True

    def _drop(self, pipe: _Pipe) -> None:
        for s in pipe.ends:
            self._pipes.pop(s, None)
            if self._watching.pop(s, 0):
                with contextlib.suppress(KeyError, ValueError, OSError):
                    self._selector.unregister(s)
            with contextlib.suppress(OSError):
                s.close()

    @property
    def connections(self) -> int:
        return len(self._pipes) // 2

    def close(self, flush_s: float = 0.3) -> None:
        """Stop accepting, let queued bytes (the server's close frames) go out for up to ``flush_s``, close all."""
        deadline = time.monotonic() + flush_s
        while time.monotonic() < deadline and any(p.pending[s] for p in list(self._pipes.values()) for s in p.ends):
            time.sleep(0.02)
        self._stop.set()
        self._thread.join(timeout=2.0)
        with self._lock:
            new, self._new = self._new, []
        for pipe in [*new, *{id(p): p for p in self._pipes.values()}.values()]:
            for s in pipe.ends:
                with contextlib.suppress(OSError):
                    s.close()
        self._pipes.clear()
        with contextlib.suppress(OSError):
            self._listener.close()
        self._selector.close()
