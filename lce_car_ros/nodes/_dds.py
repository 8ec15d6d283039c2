"""DDS defaults that every process of the package applies before ``rclpy.init``.

An environment variable the user set is never overridden (docs/twin.md, its opening section):

* ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: discovery and traffic on loopback only.
* ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``: Fast DDS's built-in transports cut to UDP, without its
  shared-memory transport. **It has no effect under ``LOCALHOST``**: rmw_fastrtps (Jazzy) then
  turns the built-in transports off and configures its own, a shared-memory one and UDPv4 on
  127.0.0.1. Measured 2026-12-22: with ``LOCALHOST`` a node has its ``dds.shm.<port>`` threads and
  /dev/shm its ``fastrtps_*`` segments with this variable set or not; in a private network
  namespace with the range unset or ``SUBNET`` the variable removes them. So it applies only
  where the user chose another range. (It was set because the engine-kill test failed in 5 of
  83 runs and then in none of 31; both series ran under ``LOCALHOST``, so both had shared
  memory, and that difference was not the transport's: docs/faults.md, "Killing a node".)
* ``FASTRTPS_DEFAULT_PROFILES_FILE`` = :data:`PROFILE` (unless it or ``FASTDDS_DEFAULT_PROFILES_FILE``
  is set): a participant lease of 3 s instead of Fast DDS's 20 s. A SIGKILLed reader (a standalone
  recorder) stayed matched for the whole lease; once the twin's keep-last histories (5000
  samples) were full of samples it never acknowledged, every write waited on it: a paced twin
  (rtf 5) fell from 50 to ~8 τ/s for 20-40 s. With the profile it ran on at 50 τ/s. (Fast DDS
  2.14, as in Jazzy, reads the FASTRTPS_ name; the FASTDDS_ one is Fast DDS 3's.)
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from xml.etree import ElementTree

from lce_car_ros.core.errors import LceCarError

DEFAULTS = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}
PROFILE = Path(__file__).with_name("fastdds_profile.xml")
PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def apply_defaults() -> None:
    """Set each of :data:`DEFAULTS` that the environment does not set already, and the profile."""
    for name, value in DEFAULTS.items():
        os.environ.setdefault(name, value)
    if PROFILE.is_file() and not any(os.environ.get(v) for v in PROFILE_VARIABLES):
        os.environ[PROFILE_VARIABLES[0]] = str(PROFILE)


MAX_DOMAIN_ID = 232  # Fast DDS: 7400 + 250·id + offsets must stay a UDP port; 233 and up abort the process


class DdsStartError(LceCarError):
    """The environment would make DDS fail to start (or abort the process): refused before ``rclpy.init``."""


def start_problem() -> str | None:
    """Why DDS cannot start in this environment (one line, naming the variable), or None.

    Checked: ``ROS_DOMAIN_ID`` (an integer 0–232: Fast DDS exits the process with status 1 and a
    line on stdout for 233 and up), and a profiles file named by the user (it must exist and be
    well-formed XML: Fast DDS prints its parser errors on stdout and silently runs with its
    defaults, a 20 s lease among them)."""
    domain = os.environ.get("ROS_DOMAIN_ID", "")
    if domain.strip() and (not domain.strip().isascii() or not domain.strip().isdigit()
                           or int(domain) > MAX_DOMAIN_ID):
        return (f"ROS_DOMAIN_ID: got {domain!r}; allowed: an integer from 0 to {MAX_DOMAIN_ID} (Fast DDS computes its "
                "UDP ports from it); nothing started")
    for name in PROFILE_VARIABLES:
        value = os.environ.get(name)
        if not value or Path(value) == PROFILE:
            continue
        try:
            ElementTree.parse(value)  # the user's own file, parsed as Fast DDS would
        except OSError as exc:
            return (f"{name}: {value}: {exc.strerror or exc}; allowed: a readable Fast DDS XML profiles file; "
                    "nothing started")
        except ElementTree.ParseError as exc:
            return (f"{name}: {value}: not well-formed XML ({exc}); allowed: a Fast DDS XML profiles file; "
                    "nothing started")
    return None


def require_startable() -> None:
    """:class:`DdsStartError` with :func:`start_problem`'s line, if any."""
    problem = start_problem()
    if problem is not None:
        raise DdsStartError(problem)


@contextlib.contextmanager
def dds_output_to_stderr() -> Iterator[None]:
    """Point file descriptor 1 at stderr while DDS runs: Fast DDS writes its log lines to stdout,
    which then held more than a command's own output (not JSON under ``--json``)."""
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no stdout at all
        yield
        return
    try:
        os.dup2(2, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
