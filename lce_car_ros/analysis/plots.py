"""PNG figures of a recorded run laid out like the paper's Fig. 2 and Fig. 3 (matplotlib, Agg).

* ``fig2.png``: (a) speed v against time, (b) phase trajectory: speed against the wheel angle
  within a cycle, θ mod 2π/n (the transient grey, the steady window's limit cycle in colour).
* ``fig3.png``: (a) driving torque and (b) damping torque against the wheel angle over the
  steady window (θ mod 2π/n); (c) rope length, (d) speed and (e) rope tension against time;
  (f) tension against the angle. All dimensionless, as in the paper.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from lce_car_ros.analysis.bag_series import RecordedRun
from lce_car_ros.core.errors import LceCarError

FIGURES = ("fig2.png", "fig3.png")


def _pyplot() -> Any:
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    return plt


def check_output_directory(out: str | Path) -> Path:
    """``out`` may exist (as a directory) but none of the figure files in it may."""
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise LceCarError(f"{path}: exists and is not a directory; allowed: a directory for the PNG files")
    taken = [name for name in FIGURES if (path / name).exists()]
    if taken:
        raise LceCarError(f"{path / taken[0]}: already exists; refusing to overwrite it (choose a new --plots)")
    return path


def write_plots(run: RecordedRun, out: str | Path) -> list[Path]:
    """Write ``fig2.png`` and ``fig3.png`` into ``out`` (created if needed); returns their paths."""
    path = check_output_directory(out)
    path.mkdir(parents=True, exist_ok=True)
    plt = _pyplot()
    s = run.series
    t, theta, speed = s["t"], s["theta"], s["speed"]
    n = run.parameters.tube_count
    steady = t >= 0.5 * t[-1]
    cycle = 2.0 * math.pi / n
    angle = np.mod(theta, cycle)
    written = []

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    axes[0].plot(t, speed, lw=0.8)
    axes[0].set(xlabel="t", ylabel="v", title="(a) time course")
    axes[1].plot(angle[~steady], speed[~steady], ".", ms=1, color="0.7", label="transient")
    axes[1].plot(angle[steady], speed[steady], ".", ms=1.5, label="steady window (limit cycle)")
    axes[1].set(xlabel="θ mod 2π/n [rad]", ylabel="v", title="(b) phase trajectory")
    axes[1].legend(fontsize=7)
    fig.suptitle(f"{run.path.name}: {run.summary().pattern.value}")
    fig.tight_layout()
    written.append(_save(fig, path / FIGURES[0], plt))

    fig, ax = plt.subplots(3, 2, figsize=(10, 11))
    ax[0, 0].plot(angle[steady], s["drive_torque"][steady], ".", ms=1.5)
    ax[0, 0].set(xlabel="θ mod 2π/n [rad]", ylabel="driving torque", title="(a)")
    ax[0, 1].plot(angle[steady], s["damping_torque"][steady], ".", ms=1.5)
    ax[0, 1].set(xlabel="θ mod 2π/n [rad]", ylabel="damping torque", title="(b)")
    for i in range(n):
        ax[1, 0].plot(t, s[f"rope_length_{i}"], lw=0.8, label=f"tube {i}")
        ax[2, 0].plot(t, s[f"tension_{i}"], lw=0.8, label=f"tube {i}")
        ax[2, 1].plot(angle[steady], s[f"tension_{i}"][steady], ".", ms=1.5, label=f"tube {i}")
    ax[1, 0].set(xlabel="t", ylabel="rope length L/L_i", title="(c)")
    ax[1, 1].plot(t, speed, lw=0.8)
    ax[1, 1].set(xlabel="t", ylabel="v", title="(d)")
    ax[2, 0].set(xlabel="t", ylabel="tension F_l", title="(e)")
    ax[2, 1].set(xlabel="θ mod 2π/n [rad]", ylabel="tension F_l", title="(f)")
    ax[1, 0].legend(fontsize=7)
    fig.tight_layout()
    written.append(_save(fig, path / FIGURES[1], plt))
    return written


def _save(fig: Any, target: Path, plt: Any) -> Path:
    tmp = target.with_name(f".{target.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    try:
        import os  # noqa: PLC0415

        os.link(tmp, target)  # never overwrite, even if the file appeared meanwhile
    except FileExistsError:
        raise LceCarError(f"{target}: already exists; refusing to overwrite it") from None
    finally:
        tmp.unlink(missing_ok=True)
    return target
