"""The scene of a running twin, exchange by exchange, from the lockstep arrays a recorder receives.

:class:`LiveScene` takes the wheel step and the torque law of each exchange k (the arrays as
published, SI) and, once both are in, gives the scene records of k: /robot_description and
/tf_static (the fixed joints, wheel → tube_i; once, first, as robot_state_publisher sends them),
then every ``every``-th exchange its /tf (the moving joints) and /lce_car/markers, stamped t_k. The state
of k is what the bag reader rebuilds (``coupling.TrajectoryBuilder``'s row k): t = t_k, θ,
ω from the wheel step, the rope temperatures at t_k from the law's first piece. So the /tf of
a recorded bag equals :func:`~lce_car_ros.scene.messages.scene_records` of the bag byte for
byte; the label's v̄ is the mean speed so far, R (θ − θ(0)) / t, marked "so far", and its
pattern "at the run's end" (:func:`~lce_car_ros.scene.outcome.running_label`): the run's
pattern is known only at its end. :meth:`LiveScene.closing_records` gives, when the recording
ends, the markers of the last scene exchange again with the final label: the attractor from
that state, as ``lce-car analyze`` finds it (:func:`~lce_car_ros.scene.outcome.attractor_label`),
so a bag's label panel ends on the run's answer.

Parameter changes during a run are not followed: sizes, the zone and the colour scale stay
those of the parameters at start. Odom's origin (x = R (θ − θ(0))) is each segment's: θ(0) is
the wheel angle of the segment's exchange 0, so after a SetEntityState (a reset to a placed wheel,
nodes/sim_control.py) the scene's odom starts at 0 where the car was placed, as /odom does.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

from lce_car_ros.core.coupling import LAW_FIXED, Codec, TorqueLaw
from lce_car_ros.core.errors import LceCarError
from lce_car_ros.core.schema import Parameters
from lce_car_ros.scene.frames import moving_transforms, static_transforms
from lce_car_ros.scene.markers import markers
from lce_car_ros.scene.messages import (
    MARKER_ARRAY_TYPE,
    MARKERS,
    ROBOT_DESCRIPTION,
    STRING_TYPE,
    TF,
    TF_STATIC,
    TF_TYPE,
    SceneRecord,
    description_cdr,
    markers_cdr,
    tf_cdr,
)
from lce_car_ros.scene.outcome import PENDING, attractor_label, running_label
from lce_car_ros.scene.state import CarState
from lce_car_ros.scene.urdf import robot_description

RUNNING = PENDING  # the pattern the label gives while the run goes on


class LiveScene:
    """Scene records of a running twin; feed :meth:`add_step` and :meth:`add_law` in any order."""

    def __init__(self, parameters: Parameters, every: int = 1, theta0: float | None = None) -> None:
        """``theta0``: θ(0) [rad] for the label's v̄ when the scene starts after exchange 0."""
        if isinstance(every, bool) or not isinstance(every, int) or every < 1:
            raise LceCarError(f"scene: every = {str(every)[:20]}; allowed: an integer >= 1")
        self.parameters = parameters
        # the parameters of the scene's states: those at start, with θ(0) of the segment, so that
        # odom starts at 0 where a SetEntityState placed the car (its exchange 0's θ), as /odom does
        self._segment = parameters
        self.every = every
        self._codec = Codec.of(parameters)
        self._steps: dict[int, Sequence[float]] = {}
        self._laws: dict[int, Sequence[float]] = {}
        self._theta0: float | None = theta0
        self.described = False
        self._last: tuple[CarState, bool, float] | None = None  # the latest scene state, moving, direction
        self.exchanges = 0  # exchanges turned into scene states (k = 0 and every ``every``-th)

    def wanted(self, k: int) -> bool:
        """Whether exchange k gives scene records (k = 0, and every ``every``-th); the others are
        dropped unread, so a sparse scene costs the recorder next to nothing between them."""
        return k % self.every == 0

    def add_step(self, values: Sequence[float]) -> Iterator[SceneRecord]:
        """A wheel step as published (``data``); the scene records it completes."""
        k = int(values[0])
        if not self.wanted(k):
            return iter(())
        self._steps[k] = values
        return self._take(k)

    def add_law(self, values: Sequence[float]) -> Iterator[SceneRecord]:
        """A torque law as published (``data``); the scene records it completes."""
        k = int(values[0])
        if not self.wanted(k):
            return iter(())
        self._laws[k] = values
        return self._take(k)

    def _take(self, k: int) -> Iterator[SceneRecord]:
        if k not in self._steps or k not in self._laws:
            return
        step, law = self._steps.pop(k), self._laws.pop(k)
        if k == 0:  # a segment starts (the run, a reset, a SetEntityState): its θ(0) is odom's origin
            theta0 = float(step[6])
            try:
                self._segment = self.parameters if theta0 == self.parameters.initial_angle else \
                    self.parameters.replace(initial_angle=theta0)
            except LceCarError:  # not a valid initial_angle: odom's origin stays the start's
                self._segment = self.parameters
        state = self.state(k, step, law)
        if k == 0:
            self._theta0 = state.theta
        self.exchanges += 1
        stamp = state.stamp_ns
        if not self.described:
            self.described = True
            urdf = robot_description(self.parameters)
            yield SceneRecord(ROBOT_DESCRIPTION, STRING_TYPE, stamp, description_cdr(urdf))
            yield SceneRecord(TF_STATIC, TF_TYPE, stamp, tf_cdr(static_transforms(self.parameters), stamp))
        mean = float("nan") if self._theta0 is None or state.t <= 0 else \
            self.parameters.wheel_radius * (state.theta - self._theta0) / state.t
        yield SceneRecord(TF, TF_TYPE, stamp, tf_cdr(moving_transforms(state), stamp))
        if self._last is None or k == 0 or state.t >= self._last[0].t:  # k = 0: a reset's new segment
            self._last = (state, bool(step[9]) if len(step) > 10 else state.omega != 0.0,
                          float(step[10]) if len(step) > 10 else 1.0)
        yield SceneRecord(MARKERS, MARKER_ARRAY_TYPE, stamp, markers_cdr(markers(state, running_label(mean)), stamp))

    def closing_records(self, parameters: Parameters | None = None) -> Iterator[SceneRecord]:
        """At the end of a recording: the markers of the latest scene exchange again, stamped as
        it was, labelled with the run's pattern and v̄ (the attractor from that state with
        ``parameters``, those in force at the end; default: those at start). Nothing if no scene
        exchange came. A search costs about as long as ``lce-car analyze``'s (a second or so)."""
        if self._last is None:
            return
        state, moving, direction = self._last
        p = parameters or self._segment
        label = attractor_label(p, CarState(state.t, state.theta, state.omega, state.temperatures, p, state.exchange),
                                moving, direction)
        yield SceneRecord(MARKERS, MARKER_ARRAY_TYPE, state.stamp_ns,
                          markers_cdr(markers(state, label), state.stamp_ns))

    def state(self, k: int, step: Sequence[float], law: Sequence[float]) -> CarState:
        """The car at t_k, decoded as the bag reader decodes it (``TrajectoryBuilder``)."""
        c = self._codec
        n = self.parameters.tube_count
        first = TorqueLaw(tuple(float(v) for v in law)).piece_rows()[0]
        temps = tuple(c.from_celsius(v) for v in first[LAW_FIXED + n:LAW_FIXED + 2 * n])
        return CarState(c.from_seconds(float(step[1])), float(step[6]), c.from_rad_per_s(float(step[7])),
                        temps, self._segment, k)
