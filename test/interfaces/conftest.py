"""The ROS interface packages that ``make install`` builds from ``interfaces/`` into the venv."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

PACKAGES = ("simulation_interfaces", "tf2_msgs")  # visualization_msgs: its wheel (requirements.lock)


def missing_interfaces(prefix: Path) -> list[str]:
    """The packages of :data:`PACKAGES` that ``prefix`` lacks (no ament index marker or no Python package)."""
    site = prefix / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    return [name for name in PACKAGES
            if not (prefix / "share/ament_index/resource_index/packages" / name).is_file()
            or not (site / name / "__init__.py").is_file()]


@pytest.fixture
def interfaces() -> Path:
    """The prefix holding the built interfaces; fails (never skips) where they are not built."""
    prefix = Path(sys.prefix)
    missing = missing_interfaces(prefix)
    if missing:
        pytest.fail(f"ROS interfaces not built into {prefix}: {', '.join(missing)}; run `make install` "
                    "(scripts/build_interfaces.py) first", pytrace=False)
    return prefix
