"""``stand_in_car``: a car with an encoder on its wheel, for the tracker's and the fit's tests and demos.

Publishes what a real encoder driver publishes: ``sensor_msgs/JointState`` (joint ``joint``,
position only, in rad) on ``topic`` with the sensor-data QoS (best effort, depth 5), stamped
by the sensor's own clock: the node's clock at start plus k / ``encoder_rate`` for reading k.
Each reading is the encoder model of :mod:`lce_car_ros.estimation.sensor` (``encoder_counts``
per turn, white ``encoder_noise`` counts, zero at ``encoder_offset`` rad) of a car integrated by
the event-accurate kernel of :mod:`lce_car_ros.estimation.kernel`.

Every model group of the schema is a parameter of this node (declared from the schema, checked
by it on every set): ``ros2 param set /stand_in_car limit_temperature 0.0`` switches the light
off from the next reading on. ``speed`` paces the readings at ``speed`` × real time (the sensor
clock still advances 1 / ``encoder_rate`` per reading); ``duration`` (sensor seconds, 0: no end)
ends the node. The fit and the tracker never read these parameters.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from typing import Any, TypeVar

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rclpy.utilities import ok as rclpy_ok
from rclpy.utilities import try_shutdown
from sensor_msgs.msg import JointState

from lce_car_ros.core.errors import LceCarError
from lce_car_ros.core.schema import Parameters
from lce_car_ros.estimation.sensor import Encoder
from lce_car_ros.estimation.synthetic import EncoderCar
from lce_car_ros.nodes._params import as_float_if_exact, declare_schema, guard_parameter_services, validate

N = TypeVar("N", bound=Node)
MAX_BURST = 200  # readings published in one timer turn at most (a stalled machine catches up slowly)
ENCODER = {"encoder_counts": 4096, "encoder_noise": 0.5, "encoder_rate": 100.0, "encoder_offset": 0.0}
OTHER = {"topic": "/car/joint_states", "joint": "wheel", "seed": 0, "speed": 1.0, "duration": 0.0}


class StandInCar(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("stand_in_car", **kwargs)
        self.parameters = declare_schema(self)
        for name, value in {**ENCODER, **OTHER}.items():
            read_only = name in ("encoder_rate", "topic", "joint", "seed", "speed", "duration")
            self.declare_parameter(name, value, ParameterDescriptor(name=name, read_only=read_only))
        self.encoder = self._encoder({})
        self.add_pre_set_parameters_callback(
            lambda ps: as_float_if_exact(ps, frozenset({"encoder_noise", "encoder_offset"})))
        self.add_on_set_parameters_callback(self._on_set)
        guard_parameter_services(self)
        self.joint = str(self.get_parameter("joint").value)
        self.duration = float(self.get_parameter("duration").value)
        self.speed = float(self.get_parameter("speed").value)
        if not (math.isfinite(self.speed) and 0.0 < self.speed <= 1000.0):
            raise LceCarError(f"speed: got {self.speed!r}; allowed: a factor in (0, 1000]")
        self.publisher = self.create_publisher(JointState, str(self.get_parameter("topic").value),
                                               qos_profile_sensor_data)
        self.car = EncoderCar(self.parameters, self.encoder, int(self.get_parameter("seed").value))
        self.stamp0_ns = self.get_clock().now().nanoseconds
        self.wall0 = time.monotonic()
        self.finished = False
        self.timer = self.create_timer(min(0.01, 1.0 / (self.encoder.rate_hz * self.speed)), self._tick)

    def _encoder(self, changes: dict[str, Any]) -> Encoder:
        value = {name: changes.get(name, self.get_parameter(name).value) for name in ENCODER}
        return Encoder(counts=int(value["encoder_counts"]), noise_counts=float(value["encoder_noise"]),
                       rate_hz=float(value["encoder_rate"]), offset_rad=float(value["encoder_offset"]))

    def _on_set(self, changes: list[Any]) -> SetParametersResult:
        model = {p.name: p.value for p in changes if p.name in Parameters.SPECS}
        encoder = {p.name: p.value for p in changes if p.name in ENCODER}
        try:
            parameters = validate(model, self.parameters)
            sensor = self._encoder(encoder)
        except LceCarError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.parameters = parameters
        self.encoder = sensor
        if hasattr(self, "car"):
            self.car.set_parameters(parameters)
            self.car.encoder = sensor
        return SetParametersResult(successful=True)

    @property
    def k(self) -> int:
        return self.car.k

    def reading(self) -> tuple[int, float]:
        """Advance the car by one reading's interval; the stamp [ns] and the reading [rad]."""
        stamp = self.stamp0_ns + round(self.car.k * 1e9 / self.encoder.rate_hz)
        _, theta = self.car.read()
        return stamp, theta

    def _tick(self) -> None:
        if self.finished:
            return
        due = math.floor((time.monotonic() - self.wall0) * self.encoder.rate_hz * self.speed) + 1
        for _ in range(min(MAX_BURST, due - self.k)):
            if self.duration > 0.0 and self.k / self.encoder.rate_hz > self.duration:
                self.finished = True
                return
            stamp, theta = self.reading()
            msg = JointState()
            msg.header.stamp.sec = stamp // 10**9
            msg.header.stamp.nanosec = stamp % 10**9
            msg.header.frame_id = "base_link"
            msg.name = [self.joint]
            msg.position = [theta]
            self.publisher.publish(msg)


def spin(node: Any) -> None:
    """Spin ``node`` until Ctrl-C, an external shutdown or ``node.finished``."""
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while rclpy_ok() and not getattr(node, "finished", False):
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()


def run_until_finished(make: Callable[[], N], rclpy_args: list[str] | None, *,
                       on_exit: Callable[[N], None] | None = None, name: str | None = None) -> int:
    """The main loop of the car-facing nodes (``stand_in_car``, ``tracker``, and ``lce-car car`` /
    ``track``): loopback DDS defaults, ``rclpy.init``, the node from ``make``, :func:`spin` until
    Ctrl-C or ``node.finished``, then ``on_exit(node)``, the node destroyed and rclpy shut down.

    A node that cannot be made (a bad parameter) is, with ``name`` (a node's own executable), one
    line ``<name>: error: ...`` and exit 2; without it the error is raised for the CLI's handler.
    (``nodes/_lockstep.run_node`` is the twin nodes' loop: it needs a ``TwinNode`` and its
    ``on_stop`` and never ends on ``finished``, so it does not fit these two.)
    """
    from lce_car_ros.nodes._dds import apply_defaults  # noqa: PLC0415

    apply_defaults()
    rclpy.init(args=rclpy_args)
    try:
        node = make()
    except (LceCarError, ValueError) as exc:
        try_shutdown()
        if name is None:
            raise
        print(f"{name}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except Exception:
        try_shutdown()
        raise
    try:
        spin(node)
    finally:
        if on_exit is not None:
            on_exit(node)
        node.destroy_node()  # type: ignore[no-untyped-call]
        try_shutdown()
    return 0


def main(args: list[str] | None = None) -> int:
    from lce_car_ros.nodes._cli import exit_on_help  # noqa: PLC0415 - shared -h (nodes/_cli.py)

    exit_on_help("stand_in_car", __doc__, args)
    return run_until_finished(StandInCar, args if args is not None else sys.argv, name="stand_in_car")


if __name__ == "__main__":
    sys.exit(main())
