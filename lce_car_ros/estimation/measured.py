"""A measured run of a car's wheel: loading and checking it.

Two sources: a CSV with the header ``t_s,theta_rad`` (seconds on any clock, θ unwrapped in
radians, the encoder's zero anywhere), or a rosbag2 bag with ``sensor_msgs/msg/JointState``
on a topic (default ``/joint_states``) for a joint (default ``wheel``), read with the
project's own reader (:mod:`lce_car_ros.bag.reader`) and timed by the header stamps.

Everything that cannot be a wheel's record is refused with :class:`MeasurementError`, one line
naming the bad value and what is allowed: no samples or a single one, NaN or infinite values,
time that does not increase, wrong columns, a topic or joint that is not there, and an angle
that no wheel gives: one that jumps by more than π between two samples (a wrapped angle, or
a record too slow to follow the wheel), or beyond :data:`MAX_ABS_ANGLE`.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from lce_car_ros.core.errors import LceCarError, shown

FloatArray = npt.NDArray[np.float64]

CSV_HEADER = ("t_s", "theta_rad")
DEFAULT_TOPIC = "/joint_states"
DEFAULT_JOINT = "wheel"
MAX_ABS_ANGLE = 1.0e9  # rad: about 1.6e8 turns
MAX_JUMP = math.pi  # rad between two consecutive samples
MAX_SAMPLES = 10**7


class MeasurementError(LceCarError):
    """A measured record that cannot be used."""


@dataclass(frozen=True)
class Measurement:
    """θ [rad] at t [s]; ``t_s`` starts at 0 (``start_s`` is the first sample's clock time)."""

    t_s: FloatArray
    theta_rad: FloatArray
    start_s: float
    source: str

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1])

    @property
    def rate_hz(self) -> float:
        return float((self.t_s.size - 1) / self.t_s[-1])


def checked(t: FloatArray, theta: FloatArray, source: str) -> Measurement:
    """A :class:`Measurement` of clock times ``t`` and angles ``theta``, or :class:`MeasurementError`."""
    if t.size == 0:
        raise MeasurementError(f"{source}: no samples; allowed: at least 2 samples of (t_s, theta_rad)")
    if t.size == 1:
        raise MeasurementError(f"{source}: a single sample; allowed: at least 2 samples of (t_s, theta_rad)")
    if t.size > MAX_SAMPLES:
        raise MeasurementError(f"{source}: {t.size} samples; allowed: at most {MAX_SAMPLES}")
    for name, values in (("t_s", t), ("theta_rad", theta)):
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise MeasurementError(f"{source}: sample {bad[0]}: {name} = {float(values[bad[0]])!r}; "
                                   "allowed: a finite number")
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0.0)
    if bad.size:
        i = int(bad[0]) + 1
        raise MeasurementError(f"{source}: sample {i}: t_s = {float(t[i])!r} after {float(t[i - 1])!r}; "
                               "allowed: strictly increasing time")
    big = np.flatnonzero(np.abs(theta) > MAX_ABS_ANGLE)
    if big.size:
        raise MeasurementError(f"{source}: sample {big[0]}: theta_rad = {float(theta[big[0]])!r}; "
                               f"allowed: |θ| ≤ {MAX_ABS_ANGLE:g} rad")
    jumps = np.flatnonzero(np.abs(np.diff(theta)) > MAX_JUMP)
    if jumps.size:
        i = int(jumps[0]) + 1
        raise MeasurementError(
            f"{source}: sample {i}: theta_rad jumps from {float(theta[i - 1])!r} to {float(theta[i])!r}; allowed: an "
            "unwrapped wheel angle that moves less than π rad between samples (unwrap a wrapped angle; sample faster)")
    return Measurement(t - t[0], theta.copy(), float(t[0]), source)


def load_csv(path: str | Path) -> Measurement:
    source = str(path)
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            rows = list(csv.reader(handle))
    except UnicodeDecodeError:
        raise MeasurementError(f"{source}: not UTF-8 text; allowed: a CSV with the header t_s,theta_rad") from None
    except FileNotFoundError:
        raise MeasurementError(f"{source}: no such file; allowed: a CSV file or a rosbag2 bag directory") from None
    except csv.Error as exc:
        raise MeasurementError(f"{source}: not a CSV ({exc}); allowed: a CSV with the header t_s,theta_rad") from None
    if not rows or tuple(c.strip() for c in rows[0]) != CSV_HEADER:
        got = ",".join(rows[0]) if rows else "an empty file"
        raise MeasurementError(f"{source}: header {shown(got)}; allowed: exactly t_s,theta_rad")
    values = np.empty((len(rows) - 1, 2))
    for i, row in enumerate(rows[1:]):
        if len(row) != 2:
            raise MeasurementError(f"{source}: line {i + 2}: {len(row)} columns; allowed: 2 (t_s,theta_rad)")
        for j, cell in enumerate(row):
            try:
                values[i, j] = float(cell)
            except ValueError:
                raise MeasurementError(f"{source}: line {i + 2}: {CSV_HEADER[j]} = {shown(cell)}; allowed: a "
                                       "decimal number") from None
    return checked(values[:, 0], values[:, 1], source)


def load_bag(path: str | Path, topic: str = DEFAULT_TOPIC, joint: str = DEFAULT_JOINT) -> Measurement:
    from lce_car_ros.bag.reader import read_bag  # noqa: PLC0415 - mcap only for bags

    bag = read_bag(path)
    source = f"{path} {topic}"
    info = bag.topics.get(topic)
    if info is None:
        names = ", ".join(sorted(bag.topics)) or "none"
        raise MeasurementError(f"{path}: no topic {shown(topic)}; allowed: one of the bag's topics ({names})")
    if info.type != "sensor_msgs/msg/JointState":
        raise MeasurementError(f"{source}: type {info.type}; allowed: sensor_msgs/msg/JointState")
    decode = bag.decoder()
    t: list[float] = []
    theta: list[float] = []
    seen: set[str] = set()
    for message in bag.by_topic(topic):
        msg = decode(message)
        joints = list(msg.name)
        seen.update(joints)
        if joint not in joints:
            continue
        k = joints.index(joint)
        if k >= len(msg.position):
            raise MeasurementError(f"{source}: joint {shown(joint)} has no position at {message.log_time} ns; "
                                   "allowed: JointState with a position per name")
        t.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
        theta.append(float(msg.position[k]))
    if not t:
        names = ", ".join(sorted(seen)) or "none"
        raise MeasurementError(f"{source}: no joint {shown(joint)}; allowed: one of the joints there ({names})")
    return checked(np.asarray(t), np.asarray(theta), source)


def load(path: str | Path, topic: str = DEFAULT_TOPIC, joint: str = DEFAULT_JOINT) -> Measurement:
    """A bag (a directory or an ``.mcap`` file) or else a CSV."""
    target = Path(path)
    if target.is_dir() or target.suffix == ".mcap":
        return load_bag(target, topic, joint)
    return load_csv(target)


def write_csv(path: str | Path, t_s: FloatArray, theta_rad: FloatArray) -> None:
    """The CSV layout :func:`load_csv` reads (full float precision)."""
    with open(path, "w", encoding="utf-8") as handle:
        handle.write(",".join(CSV_HEADER) + "\n")
        for t, th in zip(t_s, theta_rad, strict=True):
            handle.write(f"{float(t)!r},{float(th)!r}\n")
