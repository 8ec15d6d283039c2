"""``lce_engine``: rope temperatures and the torque law of every exchange (coupling.EngineRole).

Input: /lce_car/illumination_schedule. Outputs: /lce_car/torque_law (lockstep),
/lce_car/rope_temperature (one message per tube, frame ``tube_<i>``), /lce_car/wrench,
/lce_car/torques, /lce_car/ball_displacement, /lce_car/rope_length, /lce_car/rope_tension.
"""

from __future__ import annotations

import sys
from typing import Any

from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import Temperature

from lce_car_ros.core.coupling import EngineRole, Schedule
from lce_car_ros.core.schema import Node, owned_by
from lce_car_ros.nodes import topics
from lce_car_ros.nodes._lockstep import TwinNode, float_array, run_node
from lce_car_ros.nodes._params import static_types


class LceEngine(TwinNode):
    ROLE = Node.LCE_ENGINE
    ROLE_CLASS = EngineRole
    INPUT = topics.SCHEDULE

    def declare_controls(self) -> None:
        """No run controls here; the schema parameters, declared by now, get static types."""
        static_types(self, (s.name for s in owned_by(self.ROLE)))

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.pubs = {
            t.name: self.topic_publisher(t)
            for t in (topics.TORQUE_LAW, topics.TEMPERATURE, topics.WRENCH, topics.TORQUES, topics.DISPLACEMENT,
                      topics.ROPE_LENGTH, topics.ROPE_TENSION)
        }
        self.role: EngineRole | None = None

    def process(self, k: int, data: tuple[float, ...], revs: tuple[int, int, int]) -> None:
        assert self.in_force is not None
        self._exchange_dt_s = data[5]
        if self.role is None:
            self.role = EngineRole(self.in_force)
        self.role.parameters = self.in_force
        law, out = self.role.law(Schedule(data), revs)
        self.pubs[topics.TORQUE_LAW.name].publish(float_array(law.data, self.run_id))
        stamp = self.stamp_of(out.t_s)
        temp_pub = self.pubs[topics.TEMPERATURE.name]
        if self.observed(temp_pub):
            for i, c in enumerate(out.celsius):
                msg = Temperature()
                msg.header.stamp = stamp
                msg.header.frame_id = f"tube_{i}"
                msg.temperature = c
                msg.variance = 0.0
                temp_pub.publish(msg)
        if self.observed(wrench_pub := self.pubs[topics.WRENCH.name]):
            wrench = WrenchStamped()
            wrench.header.stamp = stamp
            wrench.header.frame_id = "base_link"
            wrench.wrench.torque.y = out.total_nm  # about the axle (+y): θ grows, the car rolls forward
            wrench_pub.publish(wrench)
        head = (float(k), out.t_s)
        for t, values in ((topics.TORQUES, (out.drive_nm, out.damping_nm, out.total_nm)),
                          (topics.DISPLACEMENT, out.displacement_m), (topics.ROPE_LENGTH, out.rope_length_m),
                          (topics.ROPE_TENSION, out.tension_n)):
            if self.observed(pub := self.pubs[t.name]):
                pub.publish(float_array((*head, *values), self.run_id))

def main(args: list[str] | None = None) -> int:
    from lce_car_ros.nodes._cli import exit_on_help  # noqa: PLC0415 - shared -h (nodes/_cli.py)

    exit_on_help("lce_engine", __doc__, args)
    return run_node(LceEngine, args)


if __name__ == "__main__":
    sys.exit(main())
