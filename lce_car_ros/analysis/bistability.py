"""Bistability made visible: a basin-of-attraction map and a hysteresis sweep.

* **Basin map**: for a grid of initial conditions (θ(0), ω(0)), the attractor each settles on
  (:class:`~lce_car_ros.core.limit_cycle.Attractor`: rolling, static or not converged).
* **Hysteresis**: one parameter stepped through its values and back, each run started from the
  state the previous one settled in (the rolling orbit's section state, or the wheel at rest at its
  rest angle with settled ropes). Where the two directions disagree the model is bistable.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lce_car_ros.analysis.pool import Runner, default_runner
from lce_car_ros.core.limit_cycle import Attractor, find_attractor, settled_state
from lce_car_ros.core.metrics import Pattern
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers.reference import WheelState

CODES = {Pattern.STATIC: 0, Pattern.SELF_PROPULSION: 1, Pattern.UNDETERMINED: 2}


@dataclass(frozen=True)
class BasinMap:
    """``codes[i, j]``: 0 static, 1 rolling, 2 not converged, for θ(0) = ``angles[j]``, ω(0) = ``speeds[i]``."""

    parameters: Parameters
    angles: tuple[float, ...]
    speeds: tuple[float, ...]
    codes: tuple[tuple[int, ...], ...]
    rolling_speed: float  # v̄ of the rolling attractor found (NaN if none)

    def share(self, code: int) -> float:
        a = np.array(self.codes)
        return float(np.mean(a == code))

    def as_dict(self) -> dict[str, object]:
        return {"angles": list(self.angles), "speeds": list(self.speeds), "codes": [list(r) for r in self.codes],
                "rolling_speed": self.rolling_speed, "share_static": self.share(0),
                "share_rolling": self.share(1), "share_not_converged": self.share(2)}


def basin_map(p: Parameters, angles: Sequence[float], speeds: Sequence[float],
              runner: Runner | None = None) -> BasinMap:
    """The attractor of every initial condition of the grid (one pool call)."""
    cases = [p.replace(initial_angle=float(a), initial_angular_velocity=float(w)) for w in speeds for a in angles]
    results = (runner or default_runner())(cases)
    codes = [CODES[r.pattern] for r in results]
    rolling = [r.mean_speed for r in results if r.pattern is Pattern.SELF_PROPULSION and r.converged]
    grid = tuple(tuple(codes[i * len(angles) : (i + 1) * len(angles)]) for i in range(len(speeds)))
    return BasinMap(p, tuple(float(a) for a in angles), tuple(float(w) for w in speeds), grid,
                    float(np.median(rolling)) if rolling else math.nan)


@dataclass(frozen=True)
class HysteresisSweep:
    name: str
    forward: tuple[tuple[float, Attractor], ...]
    backward: tuple[tuple[float, Attractor], ...]

    def bistable_values(self) -> tuple[float, ...]:
        """Values where the two directions settle on different patterns."""
        back = {v: a.pattern for v, a in self.backward}
        return tuple(v for v, a in self.forward if v in back and back[v] is not a.pattern)

    def as_dict(self) -> dict[str, object]:
        def rows(part: tuple[tuple[float, Attractor], ...]) -> list[dict[str, object]]:
            return [{"value": v, **a.as_dict()} for v, a in part]

        return {"name": self.name, "forward": rows(self.forward), "backward": rows(self.backward),
                "bistable_values": list(self.bistable_values())}


def hysteresis(base: Parameters, name: str, values: Sequence[float]) -> HysteresisSweep:
    """Step ``name`` through ``values`` and back, each run from the previous run's settled state.

    The first run starts from ``base``'s initial condition. When the parameter changes, the
    state is carried over as it is (temperatures included), as a live change would.
    """
    legs = []
    state: WheelState | None = None
    for leg_values in (list(values), list(values)[::-1]):
        leg = []
        for v in leg_values:
            p = base.replace(**{name: float(v)})
            a = find_attractor(p, state)
            state = settled_state(p, a)
            leg.append((float(v), a))
        legs.append(tuple(leg))
    return HysteresisSweep(name, legs[0], legs[1])


def plot_basin(m: BasinMap, path: str | Path) -> Path:
    from matplotlib.colors import ListedColormap  # noqa: PLC0415

    from lce_car_ros.analysis.report import _pyplot, _save  # noqa: PLC0415

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    a = np.array(m.angles) / math.pi
    w = np.array(m.speeds)
    cmap = ListedColormap(["0.75", "C0", "C3"])
    ax.pcolormesh(a, w, np.array(m.codes), cmap=cmap, vmin=-0.5, vmax=2.5, shading="nearest")
    ax.set(xlabel="θ(0) / π", ylabel="ω(0) (1/τ)",
           title=f"Basins at T0 = {m.parameters.limit_temperature:g}: grey static, blue rolling "
                 f"(v̄ = {m.rolling_speed:.4g}), red not converged")
    ax.plot([1.75], [1.0], "k*", ms=10, label="the paper's initial condition (eq. 18)")
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    return _save(fig, Path(path))


def fine_window(values: Sequence[float], share: float = 1e-3) -> tuple[float, float] | None:
    """The span of the values stepped finer than ``share`` of the whole range (a fine step near an
    end), or None if the step is uniform-ish."""
    v = np.sort(np.unique(np.asarray(values, dtype=float)))
    if v.size < 3:
        return None
    fine = np.flatnonzero(np.diff(v) < share * (v[-1] - v[0]))
    if fine.size == 0:
        return None
    return float(v[fine[0]]), float(v[fine[-1] + 1])


def last_rolling(part: Sequence[tuple[float, Attractor]]) -> float | None:
    """The last value of a leg at which the attractor still rolls (converged), before the first static one."""
    last = None
    for v, a in part:
        if a.converged and a.pattern is Pattern.SELF_PROPULSION:
            last = v
        elif a.converged and a.pattern is Pattern.STATIC and last is not None:
            return last
    return last


def _draw_legs(ax: Any, h: HysteresisSweep, window: tuple[float, float] | None, ms: float) -> None:
    first, last = h.forward[0][0], h.forward[-1][0]
    for part, style, label in ((h.forward, "o-", f"from {first:.3g} to {last:.3g}"),
                               (h.backward, "s--", f"back to {first:.3g}")):
        pts = [(v, a) for v, a in part if window is None or window[0] <= v <= window[1]]
        xs: list[float] = []
        ys: list[float] = []
        for k, (v, a) in enumerate(pts):
            if k and a.pattern is not pts[k - 1][1].pattern:  # break the line where the pattern changes
                xs.append(math.nan)
                ys.append(math.nan)
            xs.append(v)
            ys.append(a.mean_speed if a.converged else math.nan)
        ax.plot(xs, ys, style, ms=ms, label=label)
    two = [(v, a.mean_speed) for v, a in h.forward
           if a.converged and a.cycles == 2 and (window is None or window[0] <= v <= window[1])]
    if two:
        ax.plot([v for v, _ in two], [y for _, y in two], "o", mfc="none", color="C3", ms=ms + 3,
                label="period 2 (after the flip)")


def plot_hysteresis(h: HysteresisSweep, path: str | Path) -> Path:
    """v̄ of each leg's attractors; where the values are stepped finely near an end, an inset
    zooms on that span (period-2 attractors marked) and the last rolling value is named."""
    from matplotlib.ticker import MaxNLocator  # noqa: PLC0415

    from lce_car_ros.analysis.bifurcation import axis_label  # noqa: PLC0415
    from lce_car_ros.analysis.report import _pyplot, _save  # noqa: PLC0415

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.6))
    _draw_legs(ax, h, None, 4)
    bistable = set(h.bistable_values())
    ordered = sorted(v for v, _ in h.forward)
    run: list[float] = []
    for v in [*ordered, math.nan]:  # one shaded span per run of neighbouring bistable values
        if v in bistable:
            run.append(v)
        elif run:
            ax.axvspan(min(run), max(run), color="C2", alpha=0.12, lw=0)
            run = []
    window = fine_window([v for v, _ in h.forward])
    end = last_rolling(h.forward)
    if window is not None:
        inset = ax.inset_axes((0.08, 0.42, 0.42, 0.5))
        _draw_legs(inset, h, window, 3)
        step = float(np.min(np.diff(np.sort([v for v, _ in h.forward if window[0] <= v <= window[1]]))))
        title = f"zoom: step {step:.1g}"
        if end is not None and window[0] <= end <= window[1]:
            inset.axvline(end, color="k", lw=0.6, ls=":")
            title += f"; last rolling {end:.6g}"
        inset.set_title(title, fontsize=7)
        inset.tick_params(labelsize=6)
        inset.ticklabel_format(axis="x", useOffset=False)
        inset.xaxis.set_major_locator(MaxNLocator(4))
        inset.legend(fontsize=5.5, loc="center right")
        ax.indicate_inset_zoom(inset, edgecolor="0.4")
    ax.set(xlabel=axis_label(h.name), ylabel="v̄ of the attractor (L_i/τ)",
           title="Hysteresis: each run starts from the previous run's attractor (green: bistable)\n"
                 "lines broken where the pattern changes")
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    return _save(fig, Path(path))
