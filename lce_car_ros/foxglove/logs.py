"""The SDK's log lines about clients, made one line per dead client and rate-limited.

foxglove-sdk 0.30 logs through Python's ``logging`` (its Rust log records, named after the Rust
modules). A client that vanishes without closing (killed, a half-open socket, a reset) makes its
poller log ``Error sending message to client ADDR: IO error: Broken pipe`` for every message it
still had queued: an attack with a few hundred such clients wrote 33,539 lines to stderr.

:class:`ClientLogFilter`, installed on the SDK's loggers by :func:`install` (idempotent), lets
the first line about each client through, reworded as ``live view: client ADDR is gone (REASON);
its later send errors are not logged``, drops the rest for that client, and lets through at most
:data:`MAX_LINES` such lines in any :data:`WINDOW_S` wall seconds; what it dropped over the limit
is counted in one line when the next window opens. It remembers the last :data:`REMEMBERED`
clients (bounded memory, whatever the number of clients). Other records pass untouched.
"""

from __future__ import annotations

import collections
import logging
import re
import threading
import time
from collections.abc import Callable

SDK_LOGGERS = ("foxglove.websocket.connected_client.poller", "foxglove.websocket.connected_client",
               "foxglove.websocket.server", "foxglove.websocket")
MAX_LINES = 5
WINDOW_S = 10.0
REMEMBERED = 4096
_CLIENT = re.compile(r"(?:to|from|for) client (\S+?):? (?:IO error: )?(.*)$")


class ClientLogFilter(logging.Filter):
    """See the module docstring. ``clock``: wall seconds (injectable for tests)."""

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__()
        self._clock = clock
        self._lock = threading.Lock()
        self._seen: collections.OrderedDict[str, None] = collections.OrderedDict()
        self._window_start = -float("inf")
        self._in_window = 0
        self._dropped = 0  # over the rate limit in the last window

    def filter(self, record: logging.LogRecord) -> bool:
        match = _CLIENT.search(record.getMessage())
        if match is None:
            return True
        client, reason = match.group(1), match.group(2).strip() or "error"
        with self._lock:
            if client in self._seen:
                self._seen.move_to_end(client)
                return False
            self._seen[client] = None
            if len(self._seen) > REMEMBERED:
                self._seen.popitem(last=False)
            now = self._clock()
            note = ""
            if now - self._window_start >= WINDOW_S:
                if self._dropped:
                    note = f" ({self._dropped} more clients were gone in the last {WINDOW_S:g} s, not logged)"
                self._window_start, self._in_window, self._dropped = now, 0, 0
            if self._in_window >= MAX_LINES:
                self._dropped += 1
                return False
            self._in_window += 1
        record.msg = f"live view: client {client} is gone ({reason}); its later send errors are not logged{note}"
        record.args = ()
        return True


_INSTALLED: list[ClientLogFilter] = []  # the process's one filter, once installed
_INSTALL_LOCK = threading.Lock()


def install() -> ClientLogFilter:
    """Put one :class:`ClientLogFilter` on the SDK's loggers (once per process) and return it."""
    with _INSTALL_LOCK:
        if not _INSTALLED:
            _INSTALLED.append(ClientLogFilter())
            for name in SDK_LOGGERS:
                logging.getLogger(name).addFilter(_INSTALLED[0])
        return _INSTALLED[0]
