"""DDS defaults that every process of the package applies before ``rclpy.init``.

An environment variable the user set is never overridden (docs/twin.md, "DDS hygiene"):

* ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: discovery and traffic on loopback only.
* ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``: Fast DDS over UDP on loopback, without its shared-memory
  transport. With shared memory, a SIGKILLed peer stalled a surviving node's process (its
  liveliness too) for 1–3 s, so the peer watch named the missing node late or not at all: the
  engine-kill test failed in 5 of 83 runs with shared memory and in none of 31 with UDP only
  (both on an otherwise idle machine; beside a full test run, UDP only still failed 2 of 5 by
  late detection, 1.0 and 1.2 s).
"""

from __future__ import annotations

import os

DEFAULTS = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}


def apply_defaults() -> None:
    """Set each of :data:`DEFAULTS` that the environment does not set already."""
    for name, value in DEFAULTS.items():
        os.environ.setdefault(name, value)
