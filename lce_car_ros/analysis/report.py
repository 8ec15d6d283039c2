"""Figures (PNG) and the Markdown report that sets the paper's claims beside this model's numbers.

Figures are drawn with matplotlib's Agg backend and written through
:func:`lce_car_ros.cli._common.write_new_file` semantics by the caller (never overwriting).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from lce_car_ros.analysis.calibration import GridPoint
from lce_car_ros.analysis.critical import PI, CriticalResult
from lce_car_ros.analysis.phase import PhaseDiagram
from lce_car_ros.analysis.sweeps import TREND_RANGES, Sweep, TrendRow
from lce_car_ros.core.limit_cycle import Attractor
from lce_car_ros.core.metrics import Pattern
from lce_car_ros.core.solvers.base import Trajectory


def _pyplot() -> Any:
    import matplotlib  # noqa: PLC0415 - drawing is optional; keep imports light

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    return plt


def _save(fig: object, path: Path) -> Path:
    if path.exists():
        raise FileExistsError(f"{path}: already exists; refusing to overwrite it")
    tmp = path.with_name(f".{path.name}.tmp")
    fig.savefig(tmp, dpi=110, format="png")  # type: ignore[attr-defined]
    tmp.rename(path)
    _pyplot().close(fig)
    return path


def _value_text(name: str, v: float) -> str:
    return f"{v / PI:.3g}π" if name == "illumination_angle" else f"{v:.3g}"


def _runs_of(flags: Sequence[bool]) -> list[tuple[int, int]]:
    """[i, j) index runs where ``flags`` holds."""
    out, start = [], None
    for k, f in enumerate([*flags, False]):
        if f and start is None:
            start = k
        elif not f and start is not None:
            out.append((start, k))
            start = None
    return out


def _spread(ys: Sequence[float]) -> float:
    """(max − min)/mean of the finite values (NaN if none)."""
    y = np.array([v for v in ys if math.isfinite(v)])
    return float((y.max() - y.min()) / np.mean(np.abs(y))) if y.size and np.mean(np.abs(y)) > 0 else math.nan


def plot_sweep(
    s: Sweep, path: Path, cycles: Sequence[tuple[float, Trajectory]] = (),
    absent: Sequence[tuple[float, Attractor]] = (),
) -> Path:
    """Write :func:`draw_sweep` to a new PNG at ``path``."""
    if path.exists():
        raise FileExistsError(f"{path}: already exists; refusing to overwrite it")
    return _save(draw_sweep(s, cycles, absent), path)


def draw_sweep(
    s: Sweep, cycles: Sequence[tuple[float, Trajectory]] = (), absent: Sequence[tuple[float, Attractor]] = (),
) -> Any:
    """(a) limit cycles (ω against θ, one revolution) and (b) v̄ and A against the value.

    (a) names the values asked for (``absent``: the paper draws a cycle there) that have no
    rolling orbit in this model. (b) draws the rolling points as lines broken wherever the
    attractor is not rolling, static points as open grey markers at 0 (never joined to the
    rolling ones), both axes from 0 so a small relative change looks small (the relative
    spread of each quantity over the rolling points is in the legend), and shades the paper's
    Table 2 range, the only range Table 3's trends are judged on.
    """
    plt = _pyplot()
    panel_a = bool(cycles) or bool(absent)
    fig, axes = plt.subplots(1, 2 if panel_a else 1, figsize=(12 if panel_a else 6.5, 5.4))
    axes = np.atleast_1d(axes)
    angle = s.name == "illumination_angle"
    scale = PI if angle else 1.0
    if panel_a:
        ax = axes[0]
        for value, tr in cycles:
            ax.plot(np.mod(tr.theta, 2 * PI), tr.omega, ".", ms=1.5, label=f"{s.name}={_value_text(s.name, value)}")
        for value, a in absent:
            why = f"{a.pattern.value} in this model" if a.converged else "did not converge"
            ax.plot([], [], " ", label=f"{s.name}={_value_text(s.name, value)}: {why} (paper draws a cycle)")
        ax.set_xlabel("θ mod 2π [rad]")
        ax.set_ylabel("ω [1/τ]")
        ax.set_title("(a) limit cycles (the converged orbits, one revolution)")
        ax.legend(fontsize=7, markerscale=5, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2)
    ax = axes[-1]
    xs = np.array(s.values) / scale
    rolling = [q.converged and q.pattern is Pattern.SELF_PROPULSION for q in s.summaries]
    static = [q.converged and q.pattern is Pattern.STATIC for q in s.summaries]
    lost = [not q.converged for q in s.summaries]
    speeds, amps = np.array(s.speeds), np.array(s.amplitudes)
    roll_v = [v for v, r in zip(speeds, rolling, strict=True) if r]
    roll_a = [v for v, r in zip(amps, rolling, strict=True) if r]
    trend = TREND_RANGES.get(s.name)
    if trend is not None:
        ax.axvspan(trend[0] / scale, trend[1] / scale, color="C2", alpha=0.08, lw=0,
                   label="Table 2 range (Table 3 verdicts judged here only)")
    ax2 = ax.twinx()
    for k, (i, j) in enumerate(_runs_of(rolling)):
        ax.plot(xs[i:j], speeds[i:j], "o-", color="C0", ms=4,
                label=f"v̄, rolling (spread {_spread(roll_v):.2g} of its mean)" if k == 0 else None)
        ax2.plot(xs[i:j], amps[i:j], "s--", color="C1", ms=4,
                 label=f"A, rolling (spread {_spread(roll_a):.2g} of its mean)" if k == 0 else None)
    if any(static):
        xs_static = xs[np.array(static)]
        ax.plot(xs_static, np.zeros_like(xs_static), "o", mfc="none", color="0.45", ms=6,
                label="static (v̄ = A = 0), not joined")
    if any(lost):
        ax.plot(xs[np.array(lost)], np.zeros(int(sum(lost))), "x", color="C3", ms=7, label="not converged")
    ax.set_xlabel(f"{s.name} / π" if angle else s.name)
    ax.set_ylabel("v̄ [L_i/τ]", color="C0")
    ax2.set_ylabel("A [L_i]", color="C1")
    top_v = max(roll_v, default=1.0)
    top_a = max(roll_a, default=1.0)
    top_v, top_a = (1.1 * top_v if top_v > 0 else 1.0), (1.1 * top_a if top_a > 0 else 1.0)
    ax.set_ylim(-0.04 * top_v, top_v)  # the same share below 0 on both axes: their zeros line up
    ax2.set_ylim(-0.04 * top_a, top_a)
    handles = [h for a in (ax, ax2) for h in a.get_legend_handles_labels()[0]]
    labels = [lab for a in (ax, ax2) for lab in a.get_legend_handles_labels()[1]]
    ax.legend(handles, labels, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2)
    ax.set_title("(b) self-propulsion speed and ball amplitude (axes from 0)")
    fig.tight_layout()
    return fig


def plot_phase(d: PhaseDiagram, path: Path) -> Path:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 5))
    initial = "paper" if "paper" in d.patterns else next(iter(d.patterns))
    grid = np.array([[1.0 if p == "self-propulsion" else (np.nan if p == "invalid" else 0.0) for p in row]
                     for row in d.patterns[initial]])
    tt, aa = np.meshgrid(d.t0, d.alpha)
    ax.scatter(tt[grid == 1], aa[grid == 1], s=12, c="C2", label=f"self-propulsion ({initial} IC)")
    ax.scatter(tt[grid == 0], aa[grid == 0], s=12, c="0.6", label=f"static ({initial} IC)")
    # eq. (21) from its dense evaluation (a smooth curve), the grid's own values if that is absent
    alpha, with_m, printed = ((d.curve_alpha, d.curve_t0, d.curve_printed_t0) if d.curve_alpha
                              else (d.alpha, d.analytic_t0, d.printed_t0))
    ax.plot(with_m, alpha, "k-", lw=2, label=f"eq. (21) with M ({len(alpha)} α)")
    ax.plot(printed, alpha, "k:", lw=1, label="eq. (21) printed (M = 1)")
    pad_t, pad_a = 0.03 * (max(d.t0) - min(d.t0)), 0.03 * (max(d.alpha) - min(d.alpha))
    ax.set_xlim(min(d.t0) - pad_t, max(d.t0) + pad_t)
    ax.set_ylim(min(d.alpha) - pad_a, max(d.alpha) + pad_a)
    for k, style in zip(d.simulated_t0, ("C3-", "C4--"), strict=False):
        ax.plot(d.simulated_t0[k], d.alpha, style, label=f"simulated boundary ({k})")
    ax.set_xlabel("T0")
    ax.set_ylabel("α")
    ax.set_title("Fig. 5: phase diagram")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    return _save(fig, path)


def plot_critical(r: CriticalResult, path: Path) -> Path:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 2.6))
    xs = [v for v, _ in r.scan]
    ys = [1 if p == "self-propulsion" else 0 for _, p in r.scan]
    ax.step(xs, ys, where="mid", color="C0", label="pattern (1 = self-propulsion)")
    for v in r.values:
        ax.axvline(v, color="C3", label=f"simulated {v:.4g}")
    for v in r.analytic:
        ax.axvline(v, color="k", ls="--", label=f"eq. (21) {v:.4g}")
    for v in r.claimed:
        ax.axvline(v, color="C2", ls=":", label=f"paper {v:.4g}")
    ax.set_xlabel(r.name)
    ax.set_yticks([0, 1])
    ax.set_title(f"critical {r.name} ({r.initial} initial conditions)")
    ax.legend(fontsize=6, loc="best")
    fig.tight_layout()
    return _save(fig, path)


def _fmt(v: float) -> str:
    return "–" if not math.isfinite(v) else f"{v:.4g}"


def trend_table(rows: Sequence[TrendRow]) -> str:
    out = ["| parameter | v̄: paper | v̄: model (rel. change) | A: paper | A: model (rel. change) |",
           "|---|---|---|---|---|"]
    out += [
        f"| {r.name} | {r.paper_speed} | {r.speed.text} ({_fmt(r.speed.relative_change)}) "
        f"{'✓' if r.speed_agrees else '✗'} | {r.paper_amplitude} | {r.amplitude.text} "
        f"({_fmt(r.amplitude.relative_change)}) {'✓' if r.amplitude_agrees else '✗'} |"
        for r in rows
    ]
    return "\n".join(out)


def calibration_table(points: Sequence[GridPoint], total: int) -> str:
    ms = sorted({g.mass_ratio for g in points})
    xs = sorted({g.ball_offset for g in points})
    by = {(g.mass_ratio, g.ball_offset): g for g in points}
    out = ["| M \\ L0 | " + " | ".join(f"{x:g}" for x in xs) + " |", "|---|" + "---|" * len(xs)]
    for m in ms:
        cells = []
        for x in xs:
            g = by.get((m, x))
            cells.append("–" if g is None else f"{g.score}/{total} ({_fmt(g.log_error)})")
        out.append(f"| {m:g} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def write_markdown(path: Path, sections: Sequence[tuple[str, str]], title: str) -> Path:
    if path.exists():
        raise FileExistsError(f"{path}: already exists; refusing to overwrite it")
    text = f"# {title}\n\n" + "\n\n".join(f"## {h}\n\n{body}" for h, body in sections) + "\n"
    path.write_text(text, encoding="utf-8")
    return path
