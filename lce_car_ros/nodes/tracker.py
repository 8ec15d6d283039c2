"""``tracker``: follows a running car from its wheel encoder and says when it departs from its model.

Subscribes to ``sensor_msgs/JointState`` on ``measured_topic`` (joint ``joint``) with the QoS a
real encoder driver uses: sensor-data best effort (default; it also receives from reliable
publishers), or reliable (``reliable:=true``). Each reading goes through the ensemble Kalman
filter of :mod:`lce_car_ros.estimation.filter` over the model groups given to this node (its
own schema parameters, never the car's), estimating θ, ω, each rope's temperature (hence each
ball's displacement x = k_l α T / (k_s + k_l)) and the groups named in ``free`` (comma-separated).

Publishes under its namespace, each stamped with the reading's header stamp:
``tracked/odom`` (nav_msgs/Odometry, x = R θ, covariance filled), ``tracked/joint_states``
(θ + encoder offset, ω), ``tracked/temperatures`` (sensor_msgs/Temperature per rope, frame
``tube_<i>``, °C and variance), ``tracked/parameters`` (Float64MultiArray: mean and standard
deviation of each freed group, names in the layout's labels), ``tracked/prediction``
(Float64MultiArray: v̄ [m/s] over the next ``horizon`` τ, the horizon [s], the time to a lasting
stop [s], inf if the car keeps rolling), and ``/diagnostics`` status ``lce_car/tracker``: OK
while the normalised innovations of the last ``window`` readings are χ²-consistent, WARN or
ERROR when they are not, with the time and the direction of the departure.
"""

from __future__ import annotations

import array
import math
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState, Temperature
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from lce_car_ros.core.errors import LceCarError
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.units import Scales
from lce_car_ros.estimation.filter import (
    DEFAULT_MEMBERS,
    DEFAULT_WINDOW,
    PREDICTION_HORIZON_TAU,
    Alarm,
    EnsembleFilter,
    InnovationMonitor,
)
from lce_car_ros.estimation.sensor import Encoder, effective_variance
from lce_car_ros.nodes._params import declare_schema

STATUS_NAME = "lce_car/tracker"
FORECAST_EVERY = 50  # readings between two forecasts
DIAGNOSTICS_EVERY_S = 1.0  # measurement seconds between two /diagnostics (and at every change of level)
LEVELS = {"OK": DiagnosticStatus.OK, "WARN": DiagnosticStatus.WARN, "ERROR": DiagnosticStatus.ERROR}
_ENC = Encoder()
OPTIONS: dict[str, Any] = {
    "measured_topic": "/joint_states", "joint": "wheel", "free": "", "duration": 0.0,
    "encoder_offset": 0.0, "noise": math.sqrt(effective_variance(_ENC.noise_rad, _ENC.resolution_rad)),
    "members": DEFAULT_MEMBERS, "reliable": False, "window": DEFAULT_WINDOW, "seed": 0,
    "horizon": PREDICTION_HORIZON_TAU,
}


@dataclass
class Summary:
    """What the tracker says at exit."""

    alarms: list[Alarm] = field(default_factory=list)
    latencies_s: list[float] = field(default_factory=list)
    first_t_s: float | None = None
    last_t_s: float | None = None
    wall_first: float | None = None
    wall_last: float | None = None
    estimates: dict[str, tuple[float, float]] = field(default_factory=dict)
    forecast: dict[str, float] = field(default_factory=dict)

    def as_json(self) -> dict[str, object]:
        count = len(self.latencies_s)
        wall = (self.wall_last or 0.0) - (self.wall_first or 0.0)
        lat = np.asarray(self.latencies_s) * 1e3
        return {
            "estimates": {k: {"value": v, "stddev": s} for k, (v, s) in self.estimates.items()},
            "alarms": [{"t_s": a.t_s, "level": a.level, "message": a.message} for a in self.alarms],
            "measurements": count,
            "update_rate_hz": (count - 1) / wall if count > 1 and wall > 0 else 0.0,
            "compute_rate_hz": count / float(np.sum(self.latencies_s)) if count else 0.0,
            "latency_ms": {"median": float(np.median(lat)) if count else None,
                           "p95": float(np.percentile(lat, 95)) if count else None},
            "measured_span_s": (self.last_t_s - self.first_t_s) if self.first_t_s is not None
            and self.last_t_s is not None else 0.0,
            "prediction": self.forecast,
        }


class Tracker(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("tracker", **kwargs)
        self.base = declare_schema(self)
        for name, value in OPTIONS.items():
            self.declare_parameter(name, value, ParameterDescriptor(name=name, read_only=True))
        self.opt = {name: self.get_parameter(name).value for name in OPTIONS}
        self.free = tuple(n.strip() for n in str(self.opt["free"]).split(",") if n.strip())
        for name in self.free:
            if name not in Parameters.SPECS or Parameters.SPECS[name].group.value != "model":
                raise LceCarError(f"free: {name!r}; allowed: model groups of the schema, comma-separated")
        if not (math.isfinite(float(self.opt["noise"])) and float(self.opt["noise"]) > 0):
            raise LceCarError(f"noise: got {self.opt['noise']!r}; allowed: a standard deviation in rad > 0")
        if int(self.opt["members"]) < 8 or int(self.opt["window"]) < 2:
            raise LceCarError("members: at least 8; window: at least 2")
        warm_up(self.base)  # numba's compiled kernels loaded before the first reading arrives
        self.scales = Scales.of(self.base)
        self.joint = str(self.opt["joint"])
        self.duration = float(self.opt["duration"])
        reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)  # type: ignore[no-untyped-call]
        qos = reliable if self.opt["reliable"] else qos_profile_sensor_data
        self.subscription = self.create_subscription(JointState, str(self.opt["measured_topic"]), self._on_reading, qos)
        self.pub_odom = self.create_publisher(Odometry, "tracked/odom", 10)
        self.pub_joint = self.create_publisher(JointState, "tracked/joint_states", 10)
        self.pub_temp = self.create_publisher(Temperature, "tracked/temperatures", 10)
        self.pub_params = self.create_publisher(Float64MultiArray, "tracked/parameters", 10)
        self.pub_pred = self.create_publisher(Float64MultiArray, "tracked/prediction", 10)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.filter: EnsembleFilter | None = None
        self.monitor = InnovationMonitor(window=int(self.opt["window"]))
        self.level = "OK"
        self.summary = Summary()
        self.first: tuple[float, float] | None = None
        self.count = 0
        self.last_diag_t = -math.inf
        self.finished = False
        self.recent_nu: list[float] = []

    def _on_reading(self, msg: JointState) -> None:  # noqa: PLR0911 - one return per reading it skips
        wall = time.perf_counter()
        if self.finished or self.joint not in msg.name:
            return
        k = list(msg.name).index(self.joint)
        if k >= len(msg.position):
            return
        reading = float(msg.position[k])
        t_s = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        if not math.isfinite(reading):
            return
        if self.first is None:
            self.first = (t_s, reading)
            self.summary.first_t_s = t_s
            return
        if self.filter is None:
            t0, y0 = self.first
            if t_s <= t0:
                return
            omega = (reading - y0) / (t_s - t0) * self.base.time_scale
            self.filter = EnsembleFilter(self.base, reading, t_s, offset_rad=float(self.opt["encoder_offset"]),
                                         noise_rad=float(self.opt["noise"]), free=self.free,
                                         members=int(self.opt["members"]), seed=int(self.opt["seed"]),
                                         omega_guess=omega)
            return
        f = self.filter
        if t_s <= f.t_s:
            return  # an old or repeated reading (best effort may reorder nothing, but a restart may)
        f.predict_to(t_s)
        nu, s = f.update(reading)
        level = self.monitor.add(nu, s)
        self.recent_nu.append(nu)
        if len(self.recent_nu) > self.monitor.window:
            self.recent_nu.pop(0)
        self.count += 1
        self._publish(msg.header.stamp, t_s)
        if level != self.level:
            self._alarm(t_s, level)
        if level != self.level or t_s - self.last_diag_t >= DIAGNOSTICS_EVERY_S:
            self.level = level
            self._diagnostics(msg.header.stamp, t_s)
        self.summary.last_t_s = t_s
        self.summary.latencies_s.append(time.perf_counter() - wall)
        if self.summary.wall_first is None:
            self.summary.wall_first = wall
        self.summary.wall_last = wall
        if self.duration > 0 and t_s - (self.summary.first_t_s or t_s) >= self.duration:
            self.finish()

    def _alarm(self, t_s: float, level: str) -> None:
        mean_nu = float(np.mean(self.recent_nu)) if self.recent_nu else 0.0
        if level == "OK":
            message = f"back to the model: mean NIS {self.monitor.mean_nis:.3g} over {self.monitor.window} readings"
        else:
            way = "behind (less drive or more resistance than the model)" if mean_nu < 0 else \
                "ahead of (more drive or less resistance than the model)"
            what = "innovations too large" if self.monitor.departure == "size" else "innovations of one sign"
            message = (f"the wheel angle departs from the model ({what}): mean NIS {self.monitor.mean_nis:.3g}, "
                       f"mean z {self.monitor.mean_z:.3g} over the last {self.monitor.window} readings "
                       f"(p = {self.monitor.p_value:.2g}); the wheel runs {way}, mean innovation {mean_nu:.3g} rad")
        self.summary.alarms.append(Alarm(t_s, level, message))
        logger = self.get_logger()  # type: ignore[no-untyped-call]
        if level == "OK":
            logger.info(message)
        else:
            logger.warning(f"{level}: {message}")

    def _publish(self, stamp: Any, t_s: float) -> None:
        f = self.filter
        assert f is not None
        est = f.estimates()
        theta, s_theta = est["theta_rad"]
        omega, s_omega = est["omega_rad_s"]
        radius = self.base.wheel_radius * self.base.length_scale
        odom = Odometry()
        odom.header.stamp = stamp
        odom.header.frame_id = "odom"
        odom.child_frame_id = "base_link"
        odom.pose.pose.position.x = radius * theta
        odom.pose.pose.orientation.w = 1.0
        pose_cov = [0.0] * 36
        pose_cov[0] = (radius * s_theta) ** 2
        for i in (7, 14, 21, 28, 35):
            pose_cov[i] = 1e-12  # planar, straight: y, z and the rotations are known
        odom.pose.covariance = pose_cov
        odom.twist.twist.linear.x = radius * omega
        twist_cov = [0.0] * 36
        twist_cov[0] = (radius * s_omega) ** 2
        twist_cov[35] = s_omega**2
        for i in (7, 14, 21, 28):
            twist_cov[i] = 1e-12
        odom.twist.covariance = twist_cov
        self.pub_odom.publish(odom)
        joint = JointState()
        joint.header.stamp = stamp
        joint.header.frame_id = "base_link"
        joint.name = [self.joint]
        joint.position = [theta + f.offset]
        joint.velocity = [omega]
        self.pub_joint.publish(joint)
        for i in range(self.base.tube_count):
            mean, sd = est[f"temperature_{i + 1}"]
            temp = Temperature()
            temp.header.stamp = stamp
            temp.header.frame_id = f"tube_{i + 1}"
            temp.temperature = self.scales.celsius(mean)
            temp.variance = (self.scales.ambient_k * sd) ** 2
            self.pub_temp.publish(temp)
        if self.free:
            values: list[float] = []
            for name in self.free:
                values.extend(est[name])
            self.pub_params.publish(_labelled(values, ",".join(self.free) + "|mean,stddev"))
        self.summary.estimates = est
        if self.count % FORECAST_EVERY == 1:
            fc = f.forecast(float(self.opt["horizon"]))
            self.summary.forecast = {"mean_speed_m_s": fc.mean_speed_m_s, "horizon_s": fc.horizon_s,
                                     "time_to_stop_s": fc.time_to_stop_s, "t_s": t_s}
            self.pub_pred.publish(_labelled([fc.mean_speed_m_s, fc.horizon_s, fc.time_to_stop_s],
                                            "mean_speed_m_s,horizon_s,time_to_stop_s"))

    def _diagnostics(self, stamp: Any, t_s: float) -> None:
        self.last_diag_t = t_s
        status = DiagnosticStatus()
        status.level = LEVELS[self.level]
        status.name = STATUS_NAME
        status.hardware_id = self.get_name()
        last = self.summary.alarms[-1] if self.summary.alarms else None
        status.message = "the car behaves like its model" if self.level == "OK" else (last.message if last else "")
        status.values = [KeyValue(key="t_s", value=f"{t_s:.6f}"),
                         KeyValue(key="mean_nis", value=f"{self.monitor.mean_nis:.4g}"),
                         KeyValue(key="p_value", value=f"{self.monitor.p_value:.3g}"),
                         KeyValue(key="window", value=str(self.monitor.window))]
        array_msg = DiagnosticArray()
        array_msg.header.stamp = stamp
        array_msg.status = [status]
        self.pub_diag.publish(array_msg)

    def finish(self) -> None:
        self.finished = True


def warm_up(base: Parameters) -> None:
    """One predict, update and forecast of a small ensemble: loads every kernel the tracker calls."""
    f = EnsembleFilter(base, 0.0, 0.0, noise_rad=1e-3, members=8, omega_guess=1.0)
    f.predict_to(0.01)
    f.update(0.01)
    f.forecast(1.0)


def _labelled(values: list[float], label: str) -> Float64MultiArray:
    msg = Float64MultiArray()
    dim = MultiArrayDimension()
    dim.label = label
    dim.size = len(values)
    dim.stride = len(values)
    msg.layout.dim = [dim]
    msg.data = array.array("d", values)
    return msg


def main(args: list[str] | None = None) -> int:
    import json  # noqa: PLC0415

    from lce_car_ros.nodes._cli import exit_on_help  # noqa: PLC0415
    from lce_car_ros.nodes.stand_in_car import run_until_finished  # noqa: PLC0415

    exit_on_help("tracker", __doc__, args)

    def report(node: Tracker) -> None:
        print(json.dumps(_finite(node.summary.as_json()), indent=2))

    return run_until_finished(Tracker, args if args is not None else sys.argv, on_exit=report, name="tracker")


def _finite(value: object) -> object:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return value


if __name__ == "__main__":
    sys.exit(main())
