"""The live view under attack (issue 20 item 6): one log line per dead client, rate-limited, and
the heap given back after clients leave."""

from __future__ import annotations

import json
import logging
import socket
import struct
import threading
import time

import pytest

from lce_car_ros.foxglove import logs
from lce_car_ros.foxglove.logs import MAX_LINES, REMEMBERED, WINDOW_S, ClientLogFilter
from lce_car_ros.foxglove.memory import TRIM_DELAY_S, HeapTrimmer

POLLER = "foxglove.websocket.connected_client.poller"


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def record(message: str, name: str = POLLER) -> logging.LogRecord:
    return logging.LogRecord(name, logging.ERROR, "poller.rs", 1, message, None, None)


def sdk_line(client: str, reason: str = "Broken pipe (os error 32)") -> str:
    return f"Error sending message to client {client}: IO error: {reason}"


def test_one_line_per_dead_client_reworded():
    f = ClientLogFilter(Clock())
    first = record(sdk_line("127.0.0.1:4000"))
    assert f.filter(first)
    assert first.getMessage() == ("live view: client 127.0.0.1:4000 is gone (Broken pipe (os error 32)); "
                                  "its later send errors are not logged")
    assert not any(f.filter(record(sdk_line("127.0.0.1:4000"))) for _ in range(1000))
    received = record("Error receiving from client 127.0.0.1:4001: IO error: Connection reset by peer (os error 104)")
    assert f.filter(received) and "client 127.0.0.1:4001 is gone (Connection reset by peer" in received.getMessage()
    other = record("Server listening on 127.0.0.1:8765")
    assert f.filter(other) and other.getMessage() == "Server listening on 127.0.0.1:8765"  # untouched


def test_dead_clients_are_rate_limited_and_counted_when_the_next_window_opens():
    clock = Clock()
    f = ClientLogFilter(clock)
    passed = [f.filter(record(sdk_line(f"10.0.0.1:{port}"))) for port in range(200)]
    assert sum(passed) == MAX_LINES and passed[:MAX_LINES] == [True] * MAX_LINES
    clock.now += WINDOW_S
    late = record(sdk_line("10.0.0.2:1"))
    assert f.filter(late)
    assert late.getMessage().endswith(f"({200 - MAX_LINES} more clients were gone in the last {WINDOW_S:g} s, "
                                      "not logged)")


def test_the_filter_remembers_a_bounded_number_of_clients():
    clock = Clock()
    f = ClientLogFilter(clock)
    for port in range(REMEMBERED + 500):
        clock.now += WINDOW_S  # a fresh window each time: every new client passes
        assert f.filter(record(sdk_line(f"10.1.0.1:{port}")))
    assert len(f._seen) == REMEMBERED


def test_the_heap_is_trimmed_once_a_while_after_a_leave():
    clock = Clock()
    calls: list[int] = []
    heap = HeapTrimmer(clock, trim=lambda pad: calls.append(pad) or 1)
    assert not heap.poll()
    heap.left()
    clock.now += 0.5 * TRIM_DELAY_S
    assert not heap.poll()
    heap.left()  # another leave: wait from the last one
    clock.now += 0.6 * TRIM_DELAY_S
    assert not heap.poll()
    clock.now += 0.5 * TRIM_DELAY_S
    assert heap.poll() and calls == [0]
    assert not heap.poll() and heap.trims == 1  # once per burst of leaves


def test_the_heap_trimmer_finds_glibcs_malloc_trim():
    import ctypes.util

    if ctypes.util.find_library("c") is None:
        pytest.skip("no C library to load")
    clock = Clock()
    heap = HeapTrimmer(clock)
    heap.left()
    clock.now += TRIM_DELAY_S
    assert heap.poll() == (heap._trim is not None)


class Lines(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(record.getMessage())


def test_reset_clients_of_a_live_view_give_one_line_each_at_most():
    """A real server (bind, as `lce-car sim --foxglove` starts it) with data flowing on a channel,
    12 clients subscribed that reset their sockets: the SDK fails hundreds of sends to them."""
    from websockets.sync.client import connect

    from lce_car_ros.foxglove.server import bind

    view = bind(port=0)
    handler = Lines()
    root = logging.getLogger()
    root.addHandler(handler)
    stop = threading.Event()
    channel = view.channels["/clock"]

    def pump() -> None:
        payload = b"\x00\x01\x00\x00" + b"\x00" * 8
        while not stop.is_set():
            for _ in range(50):
                channel.log(payload + b"\x00" * 4000)  # big enough to fill the socket buffers
            time.sleep(0.002)

    thread = threading.Thread(target=pump, daemon=True)
    thread.start()
    clients = []
    try:
        for _ in range(12):
            ws = connect(view.url, subprotocols=["foxglove.sdk.v1"], open_timeout=10)
            channels = []
            deadline = time.monotonic() + 10
            while not channels and time.monotonic() < deadline:
                message = ws.recv(timeout=5)
                if isinstance(message, str) and json.loads(message).get("op") == "advertise":
                    channels = json.loads(message)["channels"]
            clock = next(c for c in channels if c["topic"] == "/clock")
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": clock["id"]}]}))
            clients.append(ws)
        time.sleep(1.0)  # not reading: the server's queue to each fills
        for ws in clients:
            ws.socket.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
            ws.socket.close()  # a reset, no close handshake
        deadline = time.monotonic() + 15.0
        while time.monotonic() < deadline and not any("client" in line for line in handler.lines):
            time.sleep(0.1)
        time.sleep(2.0)  # the failed sends go on for a while
    finally:
        stop.set()
        thread.join(timeout=5)
        view.close()
        root.removeHandler(handler)
    about_clients = [line for line in handler.lines if "client" in line]
    assert about_clients, "the SDK logged no failed send to the reset clients"
    assert all(line.startswith("live view: client ") for line in about_clients), about_clients[:3]
    gone = [line.split()[3] for line in about_clients]
    assert len(gone) == len(set(gone)) <= MAX_LINES  # one per client, at most MAX_LINES in the window
    assert logs.install() is logs.install()  # one filter per process
