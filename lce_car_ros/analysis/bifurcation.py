"""Bifurcation diagrams of :mod:`lce_car_ros.core.continuation` branches (matplotlib, Agg).

v̄ (top) and A (bottom) against the parameter: the stable rolling branch solid, the unstable
part dashed, the static branch (v̄ = 0, A = 0) thick grey where stiction holds a settled
wheel, folds and touch points marked, the bistable range shaded.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from lce_car_ros.analysis.collapse import CollapseRow
from lce_car_ros.analysis.report import _pyplot, _save
from lce_car_ros.core.continuation import BifurcationKind, Branch
from lce_car_ros.core.schema import spec

MARKERS = {BifurcationKind.FOLD: "s", BifurcationKind.TOUCH: "v", BifurcationKind.FLIP: "D",
           BifurcationKind.TORUS: "o", BifurcationKind.LOST: "X"}


def axis_label(name: str) -> str:
    s = spec(name)
    return f"{s.symbol} ({s.unit})" if s.unit not in ("1", "") else s.symbol


def _runs(flags: list[bool]) -> list[tuple[int, int, bool]]:
    """Maximal index runs [i, j] of equal flags, overlapping by one point so the lines join."""
    out: list[tuple[int, int, bool]] = []
    start = 0
    for k in range(1, len(flags) + 1):
        if k == len(flags) or flags[k] != flags[start]:
            out.append((start, min(k, len(flags) - 1), flags[start]))
            start = k
    return out


def _range_end(branch: Branch) -> float | None:
    """The range's end past which the branch went on, stable, where the static state also holds
    all the way (the continuation keeps only the points inside the range, so its last drawn point
    can lie a step short of the end); None otherwise."""
    if not branch.points or not branch.end_reason.startswith("reached the end of the range"):
        return None
    last = branch.points[-1]
    end = branch.stop if abs(branch.stop - last.value) <= abs(branch.start - last.value) else branch.start
    return end if last.stable else None


def _cluster(values: Sequence[float], span: float) -> tuple[float, float] | None:
    """The zoom window around bifurcations that lie too close to be told apart on the full axis
    (within 3 % of it), or None."""
    if len(values) < 2 or span <= 0:
        return None
    lo, hi = min(values), max(values)
    if hi - lo > 0.03 * span:
        return None
    pad = max(hi - lo, 1e-9 * max(1.0, abs(hi)))
    return lo - 1.5 * pad, hi + 1.5 * pad


def _inset_box(k: int, count: int) -> tuple[float, float, float, float]:
    """Where the k-th of ``count`` zoom insets goes (axes fraction): one at the lower right, two side by side."""
    if count == 1:
        return (0.5, 0.1, 0.46, 0.5)
    width = 0.8 / count
    return (0.1 + k * (width + 0.02), 0.1, width - 0.02, 0.42)


def _zoom(ax: Any, branches: Sequence[Branch], key: str, window: tuple[float, float],
          box: tuple[float, float, float, float]) -> None:
    """An inset on ``ax``: the branches and their bifurcations over ``window``, with their values listed."""
    inset = ax.inset_axes(box)
    ys_in: list[float] = []
    lines = []
    for branch in branches:
        values = np.array([pt.value for pt in branch.points])
        ys = np.array([getattr(pt, key) for pt in branch.points])
        keep = (values >= window[0]) & (values <= window[1])
        for i, j, is_stable in _runs([pt.stable for pt in branch.points]):
            inset.plot(values[i: j + 1], ys[i: j + 1], "-" if is_stable else "--", color="C0", lw=1.2)
        ys_in += [float(y) for y in ys[keep]]
        order = np.argsort(values)
        for b in branch.bifurcations:
            if not window[0] <= b.value <= window[1]:
                continue
            y = b.mean_speed if key == "mean_speed" else float(np.interp(b.value, values[order], ys[order]))
            ys_in.append(y)
            inset.plot([b.value], [y], MARKERS[b.kind], color="C3", ms=7, mfc="none", mew=1.4)
            lines.append((b.value, f"{b.kind.value} {b.value:.6g}"))
    inset.set_xlim(*window)
    if ys_in:
        lo, hi = min(ys_in), max(ys_in)
        pad = max(hi - lo, 1e-6 * max(1.0, abs(hi)))
        inset.set_ylim(lo - 0.3 * pad, hi + 1.2 * pad)
    inset.text(0.03, 0.96, "\n".join(t for _, t in sorted(lines)), transform=inset.transAxes, va="top",
               fontsize=7, color="C3")
    inset.tick_params(labelsize=6)
    inset.ticklabel_format(axis="x", useOffset=False)
    inset.set_title("zoom: the bifurcations (open markers)", fontsize=7)
    ax.indicate_inset_zoom(inset, edgecolor="0.4")


def draw_branches(branches: Sequence[Branch], lo: float | None = None, hi: float | None = None) -> object:
    """One diagram of the branches of one parameter (e.g. followed down and up from the base value).

    Each branch's end is marked (▶, with the continuation's reason); where it went on past the
    range's end (its last point inside the range a step short of it) the line's end says so and
    the bistable shading runs to the range's end if the static state holds there. Bifurcations
    closer than 3 % of the axis get a labelled zoom inset.
    """
    plt = _pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(9.5, 7), sharex=True)
    name = branches[0].name
    ends = [v for b in branches for v in (b.start, b.stop)]
    x_lo = min(ends) if lo is None else lo
    x_hi = max(ends) if hi is None else hi
    window = _cluster([b.value for br in branches for b in br.bifurcations], x_hi - x_lo)
    # bifurcations apart from each other overall but close within each branch (θ0: one pair at each end)
    windows = [window] if window is not None else [
        w for br in branches if (w := _cluster([b.value for b in br.bifurcations], x_hi - x_lo)) is not None]
    for ax, key, label in ((axes[0], "mean_speed", "v̄ (L_i/τ)"), (axes[1], "amplitude", "A (L_i)")):
        for branch in branches:
            values = np.array([pt.value for pt in branch.points])
            ys = np.array([getattr(pt, key) for pt in branch.points])
            for i, j, is_stable in _runs([pt.stable for pt in branch.points]):
                ax.plot(values[i : j + 1], ys[i : j + 1], "-" if is_stable else "--", color="C0", lw=1.6,
                        label=("rolling, stable" if is_stable else "rolling, unstable"))
            sv = np.array(branch.static.values)
            held = np.array(branch.static.holding) > 0
            ax.plot(np.where(held, sv, np.nan), np.zeros_like(sv), "-", color="0.55", lw=4, alpha=0.6,
                    label="static (stiction holds)")
            order = np.argsort(values)
            for b in branch.bifurcations:
                y = b.mean_speed if key == "mean_speed" else float(np.interp(b.value, values[order], ys[order]))
                ax.plot([b.value], [y], MARKERS[b.kind], color="C3", ms=7, label=b.kind.value)
            beyond = _range_end(branch)
            if branch.points:
                last = branch.points[-1]
                ax.plot([last.value], [getattr(last, key)], ">", color="k", ms=6, mfc="none",
                        label="branch end (last point in range)")
                if key == "mean_speed" and beyond is not None:
                    ax.annotate(f"branch end {last.value:.4g}: stable, goes on past {beyond:g}",
                                (last.value, getattr(last, key)), xytext=(-8, -14), textcoords="offset points",
                                fontsize=7, ha="right")
            rng = branch.bistable_range
            if rng is not None:
                top = rng[1]
                if beyond is not None and all(h > 0 for v, h in zip(branch.static.values, branch.static.holding,
                                                                     strict=True)
                                              if min(rng[1], beyond) <= v <= max(rng[1], beyond)):
                    rng = (min(rng[0], beyond), max(top, beyond))
                ax.axvspan(rng[0], rng[1], color="C2", alpha=0.08, label="bistable")
        if key == "mean_speed":
            for k, w in enumerate(sorted(windows)):
                _zoom(ax, branches, key, w, _inset_box(k, len(windows)))
        ax.set_ylabel(label)
        handles, labels = ax.get_legend_handles_labels()
        unique = dict(zip(labels, handles, strict=True))
        ax.legend(unique.values(), unique.keys(), fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    found = [b.critical for b in branches if b.critical is not None]
    title = f"{axis_label(name)}: critical " + (
        ", ".join(f"{c.kind.value} at {c.value:.5g}" for c in found) if found else "none in range")
    axes[0].set_title(title)
    axes[1].set_xlabel(axis_label(name))
    axes[1].set_xlim(x_lo, x_hi)
    fig.tight_layout()
    return fig


def draw_branch(branch: Branch) -> object:
    return draw_branches([branch])


def plot_branch(branch: Branch, path: str | Path) -> Path:
    """Write the bifurcation diagram of ``branch`` to a new PNG at ``path``."""
    return _save(draw_branches([branch]), Path(path))


def plot_branches(branches: Sequence[Branch], path: str | Path) -> Path:
    """Write one diagram of several branches of one parameter to a new PNG at ``path``."""
    return _save(draw_branches(branches), Path(path))


def plot_collapse(rows: Sequence[CollapseRow], path: str | Path) -> Path:
    """The four critical values and the paper's four claims, on the x_max axis."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for k, r in enumerate(rows):
        ax.plot([r.x_critical], [k], "o", color="C0", ms=8, label="this model's critical value" if k == 0 else None)
        ax.plot([r.x_claimed], [k], "x", color="C3", ms=9, mew=2, label="the paper's claim" if k == 0 else None)
    xs = [r.x_critical for r in rows if np.isfinite(r.x_critical)]
    if xs:
        ax.axvline(float(np.mean(xs)), color="C0", alpha=0.3)
    ax.set_yticks(range(len(rows)), [axis_label(r.name) for r in rows])
    ax.set_xlabel("x_max = k_l α T0 / (k_s + k_l)  (L_i)")
    ax.set_title("One threshold: the four critical values collapse; the four claims do not")
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    return _save(fig, Path(path))
