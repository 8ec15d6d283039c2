"""Both subprotocols on the live view's address (issue 21 item 7): a client offering only the
published ``foxglove.websocket.v1`` connects and gets the same protocol as one offering
``foxglove.sdk.v1``; the SDK alone refuses it with HTTP 400."""

from __future__ import annotations

import json
import socket
import struct
import threading
import time

import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from lce_car_ros.foxglove.compat import NEW, OLD, SubprotocolAdapter, rewrite_request, rewrite_response

REQUEST = (b"GET / HTTP/1.1\r\nHost: 127.0.0.1:8765\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
           b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
           b"Sec-WebSocket-Protocol: foxglove.websocket.v1\r\n\r\n")


def test_the_request_is_renamed_only_where_it_offers_the_old_name_alone():
    head, renamed = rewrite_request(REQUEST)
    assert renamed and b"Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n" in head and OLD not in head
    assert head.startswith(b"GET / HTTP/1.1\r\n") and head.endswith(b"\r\n\r\n")
    assert head.replace(b"Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n", b"") == \
        REQUEST.replace(b"Sec-WebSocket-Protocol: foxglove.websocket.v1\r\n", b"")
    both = REQUEST.replace(b"foxglove.websocket.v1", b"foxglove.sdk.v1, foxglove.websocket.v1")
    assert rewrite_request(both) == (both, False)  # the SDK chooses itself
    other = REQUEST.replace(b"foxglove.websocket.v1", b"chat")
    assert rewrite_request(other) == (other, False)
    reply = b"HTTP/1.1 101 Switching Protocols\r\nsec-websocket-protocol: foxglove.sdk.v1\r\n\r\n"
    assert rewrite_response(reply) == b"HTTP/1.1 101 Switching Protocols\r\nSec-WebSocket-Protocol: " + OLD + \
        b"\r\n\r\n"
    assert NEW == b"foxglove.sdk.v1"


@pytest.fixture
def server():
    """The SDK's server with one channel carrying a message every 5 ms, and the adapter in front."""
    import foxglove
    from foxglove import Schema

    context = foxglove.Context()
    channel = foxglove.Channel("/x", schema=Schema(name="std_msgs/msg/String", encoding="ros2msg",
                                                   data=b"string data"), message_encoding="cdr", context=context)
    sdk = foxglove.start_server(name="t", host="127.0.0.1", port=0, context=context)
    adapter = SubprotocolAdapter("127.0.0.1", 0, sdk.port)
    stop = threading.Event()

    def pump() -> None:
        j = 0
        while not stop.is_set():
            channel.log(b"\x00\x01\x00\x00" + struct.pack("<I", 4) + b"%04d" % (j % 10000), log_time=j)
            j += 1
            time.sleep(0.005)

    thread = threading.Thread(target=pump, daemon=True)
    thread.start()
    yield sdk, adapter
    stop.set()
    thread.join(timeout=5)
    sdk.stop()
    adapter.close()


def _session(url: str, protocols: list[str]) -> tuple[str | None, dict[str, object], list[bytes]]:
    with connect(url, subprotocols=protocols, open_timeout=10) as ws:  # type: ignore[arg-type]
        info = json.loads(ws.recv(timeout=10))
        advertised = None
        while advertised is None:
            m = ws.recv(timeout=10)
            if isinstance(m, str) and json.loads(m)["op"] == "advertise":
                advertised = json.loads(m)["channels"][0]
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": advertised["id"]}]}))
        data: list[bytes] = []
        while len(data) < 20:
            m = ws.recv(timeout=10)
            if isinstance(m, bytes) and m[0] == 0x01:
                data.append(m)
        return ws.subprotocol, info, data


def test_an_old_client_connects_through_the_adapter_and_gets_the_same_protocol(server):
    sdk, adapter = server
    with pytest.raises(InvalidStatus) as refused:  # the SDK alone: HTTP 400
        connect(f"ws://127.0.0.1:{sdk.port}", subprotocols=["foxglove.websocket.v1"], open_timeout=10)
    assert refused.value.response.status_code == 400
    url = f"ws://127.0.0.1:{adapter.port}"
    old = _session(url, ["foxglove.websocket.v1"])
    new = _session(url, ["foxglove.sdk.v1"])
    assert old[0] == "foxglove.websocket.v1" and new[0] == "foxglove.sdk.v1"
    assert old[1]["op"] == new[1]["op"] == "serverInfo" and old[1]["name"] == new[1]["name"] == "t"
    for _protocol, _info, data in (old, new):
        for m in data:  # Message Data: opcode, subscription id, log time, the payload untouched
            assert m[0] == 0x01 and struct.unpack_from("<I", m, 1)[0] == 7
            assert m[13:21] == b"\x00\x01\x00\x00\x04\x00\x00\x00"
    assert adapter.renamed == 1


def test_the_adapter_closes_a_connection_that_sends_no_upgrade(server, monkeypatch):
    from lce_car_ros.foxglove import compat

    _sdk, adapter = server
    monkeypatch.setattr(compat, "HEAD_TIMEOUT_S", 0.5)
    garbage = socket.create_connection(("127.0.0.1", adapter.port), timeout=5)
    garbage.sendall(b"\x16\x03\x01 not http at all")
    garbage.settimeout(5)
    assert garbage.recv(100) == b""  # closed, nothing sent back
    garbage.close()
    too_long = socket.create_connection(("127.0.0.1", adapter.port), timeout=5)
    too_long.sendall(b"GET / HTTP/1.1\r\nX: " + b"a" * 20000)
    too_long.settimeout(5)
    assert too_long.recv(100) == b""
    too_long.close()
    _protocol, _info, data = _session(f"ws://127.0.0.1:{adapter.port}", ["foxglove.websocket.v1"])
    assert len(data) == 20  # still serving


def test_the_adapter_refuses_a_port_in_use():
    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen(1)
    try:
        with pytest.raises(OSError, match="in use"):
            SubprotocolAdapter("127.0.0.1", taken.getsockname()[1], 1)
    finally:
        taken.close()


def test_the_live_view_serves_an_old_client_on_its_one_address():
    """`bind` (as `lce-car sim --foxglove` starts it): its URL takes both subprotocols."""
    from lce_car_ros.foxglove.server import SERVER_NAME, bind

    view = bind(port=0)
    try:
        assert view.address.port == view.adapter.port != view.server.port
        for offered in (["foxglove.websocket.v1"], ["foxglove.sdk.v1"]):
            with connect(view.url, subprotocols=offered, open_timeout=10) as ws:  # type: ignore[arg-type]
                assert ws.subprotocol == offered[0]
                info = json.loads(ws.recv(timeout=10))
                assert info["op"] == "serverInfo" and info["name"] == SERVER_NAME
                topics: set[str] = set()
                while "/odom" not in topics:
                    m = json.loads(ws.recv(timeout=10))
                    if m["op"] == "advertise":
                        topics |= {c["topic"] for c in m["channels"]}
                assert {"/clock", "/tf", "/lce_car/markers"} <= topics
    finally:
        view.close()
