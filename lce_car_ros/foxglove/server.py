"""The live view: a Foxglove WebSocket server (foxglove-sdk) and the rclpy node that feeds it.

The public address is the subprotocol adapter's (:mod:`lce_car_ros.foxglove.compat`: clients
offering ``foxglove.websocket.v1`` are served as well as ``foxglove.sdk.v1`` ones); the SDK's
server listens on an ephemeral loopback port behind it. Dead clients are logged once each and
rate-limited (:mod:`~lce_car_ros.foxglove.logs`); the heap is trimmed after clients leave
(:mod:`~lce_car_ros.foxglove.memory`).

:func:`bind` starts the server before the twin (so a port in use is one line before anything
else starts, a bag directory included); :meth:`LiveView.attach` is the factory ``lce-car sim``
passes to :func:`lce_car_ros.nodes.sim.run_twin`. It creates the relay node in the twin's rclpy
context and namespace, spun by an executor of its own in a thread of its own (``node`` is
None for the twin's executor), so neither a Foxglove client nor the SDK's handlers ever hold
up the twin's executor.

The relay subscribes to a twin topic only while some client subscribes to its channel (as
foxglove_bridge does; an observer topic of an unrecorded twin is then published only while
someone looks, docs/twin.md "Observer topics") and passes the serialized CDR bytes on untouched,
logged at the message's own sim time (its header stamp, or t_k of an array; else the last
/clock). /clock is always read: each one is sent as the server's time (``broadcast_time``),
so the client's clock is the twin's sim time. /lce_car/markers is built from the wheel steps and
torque laws (:class:`~lce_car_ros.scene.live.LiveScene`, every ``scene_every``-th exchange).
``/parameter_events`` is always read too: the twin nodes' changes go to the clients subscribed
to those parameters. The twin's simulator-control services (pause, play, step, reset, state) are
offered as Foxglove services through the relay's clients (:mod:`~lce_car_ros.foxglove.services`).
"""

from __future__ import annotations

import contextlib
import errno
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import foxglove
import numpy as np
from foxglove import Schema, StatusLevel
from foxglove.websocket import Capability, ChannelView, Client, ServerListener
from rcl_interfaces.msg import ParameterEvent
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import qos_profile_parameter_events
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray

from lce_car_ros.bag.cdr import float64_array, leading_stamp_ns
from lce_car_ros.core.errors import LceCarError
from lce_car_ros.core.schema import Parameters
from lce_car_ros.foxglove import logs
from lce_car_ros.foxglove.channels import (
    CLOCK_READER_DEPTH,
    MESSAGE_ENCODING,
    SCHEMA_ENCODING,
    Relayed,
    reader_qos,
    relayed,
)
from lce_car_ros.foxglove.compat import SubprotocolAdapter
from lce_car_ros.foxglove.memory import HeapTrimmer
from lce_car_ros.foxglove.parameters import SEPARATOR, ParameterBridge, guarded, to_foxglove
from lce_car_ros.foxglove.services import SimControlBridge, services
from lce_car_ros.nodes import topics
from lce_car_ros.nodes.executor import make_executor
from lce_car_ros.nodes.recorder import DEFAULT_SCENE_EVERY
from lce_car_ros.scene.live import LiveScene
from lce_car_ros.scene.messages import MARKERS

DEFAULT_HOST = "127.0.0.1"
INTERNAL_HOST = "127.0.0.1"  # the SDK's own server listens here, on an ephemeral port, behind the adapter
DEFAULT_PORT = 8765
FAILURE_FLUSH_S = 0.3  # wall s the SDK gets to send the failures of calls a close ended
SERVER_NAME = "lce_car_ros"
NODE_NAME = "lce_car_foxglove"
SPIN_S = 0.05  # wall s of one turn of the relay's executor: how soon a (un)subscription or close takes effect


class LiveViewError(LceCarError):
    """The live view cannot start (the port is in use, the host cannot be bound)."""


@dataclass(frozen=True)
class Address:
    """Where the server listens."""

    host: str
    port: int

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"


class _Listener(ServerListener):
    """The SDK's server listener: records (un)subscriptions for the relay's thread and answers
    parameter requests through the :class:`ParameterBridge` once the twin runs."""

    def __init__(self, view: LiveView) -> None:
        self.view = view

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        del client
        self.view.requests.put((channel.topic, 1))

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        del client
        self.view.requests.put((channel.topic, -1))

    def on_get_parameters(self, client: Client, param_names: list[str],
                          request_id: str | None = None) -> list[foxglove.Parameter]:
        del client, request_id
        bridge = self.view.parameters
        if bridge is None:
            return []
        return guarded(lambda: bridge.get(param_names), self.view.error)

    def on_set_parameters(self, client: Client, parameters: list[foxglove.Parameter],
                          request_id: str | None = None) -> list[foxglove.Parameter]:
        del client, request_id
        bridge = self.view.parameters
        if bridge is None:
            self.view.error("parameters: the twin has not started yet; try again in a moment")
            return []

        def body() -> list[foxglove.Parameter]:
            outcome = bridge.set(parameters)
            for line in outcome.refusals:
                self.view.error(line)
            return list(outcome.values)

        return guarded(body, self.view.error)


def bind(host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, scene_every: int = DEFAULT_SCENE_EVERY) -> LiveView:
    """Start the server on ``host``:``port`` (0: any free port) with the twin's channels;
    :class:`LiveViewError` if it cannot listen there."""
    return LiveView(host, port, scene_every)


class LiveView:
    """The server and its channels; :meth:`attach` adds the relay once the twin starts."""

    node: Any = None  # nothing for the twin's executor: the relay spins in its own thread

    def __init__(self, host: str, port: int, scene_every: int = DEFAULT_SCENE_EVERY) -> None:
        self.scene_every = scene_every
        self.requests: queue.SimpleQueue[tuple[str, int]] = queue.SimpleQueue()
        self.parameters: ParameterBridge | None = None
        self.sim_control: SimControlBridge | None = None
        self.closed = False
        logs.install()  # one line per dead client, rate-limited (the SDK logs one per message it fails to send)
        self._context = foxglove.Context()
        self.relayed = {r.name: r for r in relayed()}
        self.channels = {
            r.name: foxglove.Channel(r.name, schema=Schema(name=r.type_name, encoding=SCHEMA_ENCODING, data=r.schema),
                                     message_encoding=MESSAGE_ENCODING, context=self._context)
            for r in self.relayed.values()
        }
        try:  # the public address: the adapter that serves both subprotocols (foxglove/compat.py)
            self.adapter = SubprotocolAdapter(host, port, 0)
        except OSError as exc:
            reason = exc.strerror or str(exc)
            in_use = exc.errno == errno.EADDRINUSE or "in use" in reason
            option, hint = (("--foxglove", "choose another with --foxglove PORT, or stop the program that listens "
                             "there") if in_use else ("--foxglove-host", "allowed: an address of this host "
                                                      f"(default {DEFAULT_HOST})"))
            raise LiveViewError(f"{option}: cannot listen on {Address(host, port).url}: {reason}; {hint}") from None
        try:  # the SDK's server, on loopback only, behind the adapter
            self.server = foxglove.start_server(
                name=SERVER_NAME, host=INTERNAL_HOST, port=0,
                capabilities=[Capability.Parameters, Capability.Services, Capability.Time],
                server_listener=_Listener(self), context=self._context,
                services=services(lambda: self.sim_control, lambda: self.closed))
        except RuntimeError as exc:
            self.adapter.close(flush_s=0.0)
            reason = str(exc).removeprefix("FoxgloveError: ")
            raise LiveViewError(f"--foxglove: cannot start the live view's server on {INTERNAL_HOST}: {reason}") \
                from None
        self.adapter.upstream_port = self.server.port
        self.address = Address(host, self.adapter.port)
        self._relay: _Relay | None = None

    @property
    def url(self) -> str:
        return self.address.url

    def error(self, message: str) -> None:
        """A status message of level error to every client (how the protocol reports a refusal)."""
        if not self.closed:
            self.server.publish_status(message, StatusLevel.Error)

    def attach(self, context: Any, config: Any) -> LiveView:
        """The ``run_twin`` attachment factory: start the relay in the twin's context and namespace."""
        self._relay = _Relay(self, context, config)
        self.parameters = self._relay.parameters
        self.sim_control = self._relay.sim_control
        return self

    def close(self) -> None:
        """Stop the relay and the server (idempotent; quick: the twin's stop does not wait on it)."""
        if self.closed:
            return
        self.closed = True
        self.parameters = None
        self.sim_control = None
        if self._relay is not None:
            self._relay.close()
        self.server.stop()
        self.adapter.close()  # after the server: its close frames still go out
        for channel in self.channels.values():
            channel.close()


def relay_scene(parameters: Parameters, every: int) -> LiveScene:
    """The relay's scene of a twin started with ``parameters``: θ(0) = their initial_angle, so the
    label's v̄ so far, R (θ − θ(0)) / t, is known when the view starts mid-run (a client that
    subscribes after the lockstep history has moved past k = 0; it read "v̄ = -" then). A reset's
    (or SetEntityState's) exchange 0, when it comes, sets θ(0) afresh."""
    return LiveScene(parameters, every, theta0=float(parameters.initial_angle))


class _Relay:
    """The rclpy side: subscriptions per subscribed channel, /clock as server time, the parameter
    clients; all rclpy calls of this node are made on its own thread (requests are queued)."""

    def __init__(self, view: LiveView, context: Any, config: Any) -> None:
        self.view = view
        self.node = Node(NODE_NAME, namespace=str(getattr(config, "namespace", "/")), context=context,
                         start_parameter_services=False)
        self.parameters = ParameterBridge(self.node, self.node.get_namespace())
        self.sim_control = SimControlBridge(self.node)
        self.clock_ns = 0
        self.scene = relay_scene(config.parameters, view.scene_every)
        self._subscribers: dict[str, int] = {}  # channel → clients subscribed
        self.heap = HeapTrimmer()
        self._subscriptions: dict[str, list[Any]] = {}
        clock = topics.CLOCK
        self._clock = self.node.create_subscription(clock.message_class, clock.ros_name, self._on_clock,
                                                    reader_qos(False, CLOCK_READER_DEPTH), raw=True)
        self._events = self.node.create_subscription(ParameterEvent, "/parameter_events", self._on_parameter_event,
                                                     qos_profile_parameter_events)
        self._executor = make_executor(context)
        self._executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name="lce_car_foxglove", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self._take_requests()
            self.heap.poll()
            try:
                self._executor.spin_once(timeout_sec=SPIN_S)
            except (ExternalShutdownException, RuntimeError):
                return

    def _take_requests(self) -> None:
        while True:
            try:
                name, change = self.view.requests.get_nowait()
            except queue.Empty:
                return
            r = self.view.relayed.get(name)
            if r is None:
                continue
            if change < 0:
                self.heap.left()  # a client unsubscribed or went: give its queues' pages back soon
            count = max(0, self._subscribers.get(name, 0) + change)
            self._subscribers[name] = count
            if name == topics.CLOCK.name:
                continue  # always read (_on_clock relays it while subscribed)
            if count and name not in self._subscriptions:
                self._subscriptions[name] = [
                    self.node.create_subscription(t.message_class, t.ros_name, self._relay_of(r, t),
                                                  reader_qos(r.latched), raw=True)
                    for t in r.sources
                ]
            elif not count and name in self._subscriptions:
                for sub in self._subscriptions.pop(name):
                    self.node.destroy_subscription(sub)

    def _on_clock(self, data: bytes) -> None:
        stamp = leading_stamp_ns(data)
        if stamp is None:
            return
        self.clock_ns = stamp  # in order (one reliable writer); back to 0 at a reset, as the twin's clock
        self.view.server.broadcast_time(self.clock_ns)
        if self._subscribers.get(topics.CLOCK.name):
            self.view.channels[topics.CLOCK.name].log(data, log_time=stamp)

    def _on_parameter_event(self, event: Any) -> None:
        """A twin node's parameters changed (by Foxglove, ``lce-car param set`` or the node itself):
        the new values to the clients subscribed to them (capability parametersSubscribe)."""
        if event.node not in self.parameters.nodes:
            return
        changed = [to_foxglove(f"{event.node}{SEPARATOR}{p.name}", p.value)
                   for p in (*event.new_parameters, *event.changed_parameters)]
        values = [p for p in changed if p is not None]
        if values and not self.view.closed:
            self.view.server.publish_parameter_values(values)

    def _relay_of(self, r: Relayed, source: topics.Topic) -> Callable[[bytes], None]:
        channel = self.view.channels[r.name]
        if r.name == MARKERS:
            return lambda data: self._on_scene_source(source, data)

        def relay(data: bytes) -> None:
            stamp = leading_stamp_ns(data) if r.stamp == "stamp" else array_time_ns(data) if r.stamp == "array" \
                else None
            channel.log(data, log_time=self.clock_ns if stamp is None else stamp)

        return relay

    def _on_scene_source(self, source: topics.Topic, data: bytes) -> None:
        values = _floats(data)
        if len(values) < 8:
            return
        try:
            if not self.scene.wanted(int(values[0])):
                return
            row = values.tolist()
            records = list(self.scene.add_step(row) if source is topics.WHEEL_STEP else self.scene.add_law(row))
        except (LceCarError, IndexError, ValueError, OverflowError):
            return  # a malformed array gives no scene
        channel = self.view.channels[MARKERS]
        for record in records:
            if record.topic == MARKERS:
                channel.log(record.data, log_time=record.stamp_ns)

    def close(self) -> None:
        if self.sim_control.close():
            # the handler has returned; the SDK sends its failure from its own thread: give it a
            # moment before the server stops (CI once lost it, stopping at once)
            time.sleep(FAILURE_FLUSH_S)
        self._stop.set()
        self._thread.join(timeout=2.0)
        with contextlib.suppress(Exception):
            self._executor.shutdown(timeout_sec=0.5)
        with contextlib.suppress(Exception):
            self.node.destroy_node()  # type: ignore[no-untyped-call]


def _floats(data: bytes) -> Any:
    values = float64_array(data)
    if values is None:
        values = np.asarray(deserialize_message(data, Float64MultiArray).data, dtype=np.float64)
    return values


def array_time_ns(data: bytes) -> int | None:
    """t_k of a twin array (``data[1]``, seconds) in ns; None if it has none."""
    try:
        values = _floats(data)
    except Exception:  # a malformed array is relayed at the last clock
        return None
    if len(values) < 2 or not values[1] >= 0.0:
        return None
    return round(float(values[1]) * 1e9)
