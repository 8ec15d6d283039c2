"""``light_source``: decides each tube's illumination over every exchange (coupling.LightRole).

Input: /lce_car/wheel_step. Outputs: /lce_car/illumination_schedule (lockstep) and
/lce_car/illumination. Owns limit_temperature, illumination_angle, ambient_temperature.
"""

from __future__ import annotations

import sys
from typing import Any

from lce_car_ros.core.coupling import LightRole, WheelStep
from lce_car_ros.core.schema import Node, owned_by
from lce_car_ros.nodes import topics
from lce_car_ros.nodes._lockstep import TwinNode, float_array, run_node
from lce_car_ros.nodes._params import static_types


class LightSource(TwinNode):
    ROLE = Node.LIGHT_SOURCE
    ROLE_CLASS = LightRole
    INPUT = topics.WHEEL_STEP

    def declare_controls(self) -> None:
        """No run controls here; the schema parameters, declared by now, get static types."""
        static_types(self, (s.name for s in owned_by(self.ROLE)))

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.schedule_pub = self.topic_publisher(topics.SCHEDULE)
        self.illumination_pub = self.topic_publisher(topics.ILLUMINATION)
        self.role: LightRole | None = None

    def process(self, k: int, data: tuple[float, ...], revs: tuple[int, int, int]) -> None:
        assert self.in_force is not None
        self._exchange_dt_s = data[5]
        if self.role is None:
            self.role = LightRole(self.in_force)
        self.role.parameters = self.in_force
        schedule = self.role.schedule(WheelStep(data), revs)
        assert schedule.k == k
        self.schedule_pub.publish(float_array(schedule.data, self.run_id))
        if self.observed(self.illumination_pub):
            self.illumination_pub.publish(float_array(LightRole.illumination(schedule), self.run_id))


def main(args: list[str] | None = None) -> int:
    from lce_car_ros.nodes._cli import exit_on_help  # noqa: PLC0415 - shared -h (nodes/_cli.py)

    exit_on_help("light_source", __doc__, args)
    return run_node(LightSource, args)


if __name__ == "__main__":
    sys.exit(main())
