"""DDS defaults that every process of the package applies before ``rclpy.init``.

Loopback only unless the user chose otherwise (docs/twin.md, "DDS hygiene"): an environment
variable the user set is never overridden.
"""

from __future__ import annotations

import os


def apply_defaults() -> None:
    """``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless already set."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
