"""The paper's Figs. 2 and 3, the energy budget per cycle and the work loop, drawn from arrays.

One function set serves every source: a core :class:`~lce_car_ros.core.solvers.base.Trajectory`
(:func:`from_trajectory`) and a twin bag (:func:`lce_car_ros.analysis.plots.from_recorded`) both
become a :class:`FigureData`, and every ``plot_*`` function draws only from that.

* Fig. 2 (:func:`plot_fig2`): per run, (a/c) the speed v̄ = R̄ω̄ against t̄ over the last few
  cycles, with a strip under it for the whole run (its envelope, so 150 cycles do not render as a
  solid band), and (b/d) the phase trajectory ω̄ against θ (θ mod 2π/n for a rolling run: the
  transient grey, the last cycles in colour).
* Fig. 3 (:func:`plot_fig3`): (a) driving and (b) damping torque against θ mod 2π over the last
  revolution; (c) rope length, (d) speed and (e) rope tension against t̄ over the last cycles, each
  with a whole-run strip; (f) tension against θ mod 2π.
* :func:`plot_energy`: the work per cycle of the driving torque, the damping torque and the rolling
  resistance, and the change of kinetic energy, over the run and for the last cycle.
* :func:`plot_work_loop`: the driving torque and the resisting torque −M̄_damping against θ over the
  last cycle; the loop they close has the cycle's net work as its area (:func:`work_loop`).

Sign convention, everywhere (the paper's eq. 3): M̄_damping = −β̄ ω̄ Σ(x̄_i + L̄0)², negative while
the wheel rolls forward; the rolling-resistance torque is −2 ḡ δ̄ M̄ sgn(ω̄). All quantities are
dimensionless: time in τ, lengths in L_i, torques in m L_i²/τ², forces in m L_i/τ².

Every figure function takes its data and an output path, writes a PNG (matplotlib, Agg) and
returns the path; an existing file is never overwritten (:class:`LceCarError`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from lce_car_ros.core.errors import LceCarError
from lce_car_ros.core.metrics import summarize
from lce_car_ros.core.model import kinetic_energy
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers.base import (
    COL_OMEGA,
    COL_TEMPERATURE,
    COL_THETA,
    COL_WORK_DAMPING,
    COL_WORK_DRIVE,
    COL_WORK_ROLLING,
    EV_KIND,
    EV_STATE,
    EV_T,
    EventKind,
    Trajectory,
)

FloatArray = npt.NDArray[np.float64]

TWO_PI = 2.0 * math.pi
DEFAULT_CYCLES = 4  # cycles shown in the time-series windows
STOP_MARGIN = 1.25  # a run that stops is shown to this multiple of its stop time (if shorter than the run)
STRIP_BINS = 1500  # envelope bins of a whole-run strip

# Axis labels in the paper's symbols (mathtext), all dimensionless.
T_LABEL = r"time $\bar{t}$ (dimensionless, unit τ)"
THETA_LABEL = r"rotation angle $\theta$ [rad]"
OMEGA_LABEL = r"angular velocity $\bar{\omega}$ (dimensionless, 1/τ)"
SPEED_LABEL = r"speed $\bar{v} = \bar{R}\bar{\omega}$ (dimensionless, $L_i$/τ)"
LENGTH_LABEL = r"rope length $\bar{L} = L/L_i$ (dimensionless)"
TENSION_LABEL = r"tension $\bar{F}_l$ (dimensionless, $m L_i/τ^2$)"
TORQUE_UNIT = r"(dimensionless, $m L_i^2/τ^2$)"
DRIVE_SYMBOL = r"$\bar{M}_\mathrm{drive} = \bar{g}\sum_i\cos(\theta_0/2-\theta-\varphi_i)\,\bar{x}_i$"
DAMPING_SYMBOL = r"$\bar{M}_\mathrm{damping} = -\bar{\beta}\bar{\omega}\sum_i(\bar{x}_i+\bar{L}_0)^2$"
WORK_UNIT = r"work per cycle (dimensionless, $m L_i^2/τ^2$)"


@dataclass(frozen=True)
class FigureData:
    """What the figures draw, on one time grid: arrays of shape (N,), per-tube ones (N, n).

    ``boundaries`` holds the exact state at every cycle boundary (a forward zone entry, θ ≡ 0
    mod 2π/n), one row each in the sample layout of a Trajectory: t, θ, ω, W_drive, W_damping,
    W_rolling, T_1..T_n; shape (K, 6 + n).
    """

    parameters: Parameters
    label: str
    t: FloatArray
    theta: FloatArray
    omega: FloatArray
    temperature: FloatArray
    drive_torque: FloatArray
    damping_torque: FloatArray  # the paper's sign: −β ω Σ(x + L0)²
    rope_length: FloatArray
    tension: FloatArray
    boundaries: FloatArray

    def __post_init__(self) -> None:
        n = self.parameters.tube_count
        size = self.t.shape[0]
        if size < 2:
            raise LceCarError(f"{self.label}: {size} sample(s); allowed: at least 2 to draw a figure")
        for name in ("theta", "omega", "drive_torque", "damping_torque"):
            if getattr(self, name).shape != (size,):
                raise LceCarError(f"{self.label}: {name} has shape {getattr(self, name).shape}; allowed: ({size},)")
        for name in ("temperature", "rope_length", "tension"):
            if getattr(self, name).shape != (size, n):
                raise LceCarError(f"{self.label}: {name} has shape {getattr(self, name).shape}; "
                                  f"allowed: ({size}, {n})")
        if self.boundaries.ndim != 2 or self.boundaries.shape[1] != COL_TEMPERATURE + n:
            raise LceCarError(f"{self.label}: boundaries have shape {self.boundaries.shape}; "
                              f"allowed: (K, {COL_TEMPERATURE + n})")

    @property
    def speed(self) -> FloatArray:
        """v̄ = R̄ ω̄, shape (N,)."""
        out: FloatArray = self.parameters.wheel_radius * self.omega
        return out

    @property
    def cycles(self) -> int:
        """Whole cycles (2π/n) the run completed."""
        return max(0, int(self.boundaries.shape[0]) - 1)

    @property
    def rolling(self) -> bool:
        """Still rolling at the end: it completed a cycle, and the time since its last cycle
        boundary is at most twice that cycle's length."""
        b = self.boundaries
        if b.shape[0] < 2:
            return False
        last = float(b[-1, 0] - b[-2, 0])
        return float(self.t[-1] - b[-1, 0]) <= 2.0 * last


def drive_torque(theta: FloatArray, temperature: FloatArray, p: Parameters) -> FloatArray:
    """M̄_drive = ḡ Σ cos(θ0/2 − θ − φ_i) x̄_i for θ of shape (N,), T of shape (N, n); shape (N,)."""
    n = p.tube_count
    phases = TWO_PI * np.arange(n) / n
    x = p.displacement_gain * temperature
    out: FloatArray = p.gravity * np.sum(np.cos(0.5 * p.illumination_angle - theta[:, None] - phases) * x, axis=1)
    return out


def damping_torque(omega: FloatArray, temperature: FloatArray, p: Parameters) -> FloatArray:
    """M̄_damping = −β̄ ω̄ Σ(x̄_i + L̄0)² (the paper's sign), shape (N,)."""
    x = p.displacement_gain * temperature
    out: FloatArray = -p.damping * omega * np.sum((x + p.ball_offset) ** 2, axis=1)
    return out


def cycle_boundaries(trajectory: Trajectory) -> FloatArray:
    """The state at every forward zone entry of ``trajectory``, shape (K, 6 + n) (sample layout)."""
    ev = trajectory.events
    forward = ev[(ev[:, EV_KIND] == EventKind.ENTER) & (ev[:, EV_STATE + COL_OMEGA - 1] > 0)]
    out: FloatArray = np.column_stack([forward[:, EV_T], forward[:, EV_STATE:]])
    return out.reshape(-1, COL_TEMPERATURE + trajectory.parameters.tube_count)


def from_arrays(
    parameters: Parameters,
    label: str,
    t: FloatArray,
    theta: FloatArray,
    omega: FloatArray,
    temperature: FloatArray,
    boundaries: FloatArray,
    *,
    drive: FloatArray | None = None,
    damping: FloatArray | None = None,
    rope_length: FloatArray | None = None,
    tension: FloatArray | None = None,
) -> FigureData:
    """A :class:`FigureData`; quantities not given (or NaN) are derived from the model (eqs. 3–6)."""
    p = parameters
    t, theta, omega, temperature = (np.asarray(a, dtype=np.float64) for a in (t, theta, omega, temperature))
    size, n = t.shape[0] if t.ndim == 1 else -1, p.tube_count
    for name, a, shape in (("t", t, (size,)), ("theta", theta, (size,)), ("omega", omega, (size,)),
                           ("temperature", temperature, (size, n))):
        if a.shape != shape:
            raise LceCarError(f"{label}: {name} has shape {a.shape}; allowed: {shape} (one row per sample)")
    x = p.displacement_gain * temperature

    def pick(given: FloatArray | None, derived: FloatArray) -> FloatArray:
        if given is None:
            return derived
        out = np.array(given, dtype=np.float64)
        missing = ~np.isfinite(out)
        out[missing] = derived[missing]
        return out

    return FigureData(
        parameters=p,
        label=label,
        t=t,
        theta=theta,
        omega=omega,
        temperature=temperature,
        drive_torque=pick(drive, drive_torque(theta, temperature, p)),
        damping_torque=pick(damping, damping_torque(omega, temperature, p)),
        rope_length=pick(rope_length, 1.0 - x),
        tension=pick(tension, p.spring_stiffness * x),
        boundaries=np.asarray(boundaries, dtype=np.float64),
    )


def from_trajectory(trajectory: Trajectory, label: str | None = None) -> FigureData:
    """The figure data of a solved run (torques, rope length and tension from the model)."""
    s = trajectory.samples
    return from_arrays(
        trajectory.parameters,
        label or f"{trajectory.method}, T0 = {trajectory.parameters.limit_temperature:g}",
        s[:, 0], s[:, COL_THETA], s[:, COL_OMEGA], s[:, COL_TEMPERATURE:], cycle_boundaries(trajectory),
    )


# ------------------------------------------------------------------------------ energy
@dataclass(frozen=True)
class EnergyBudget:
    """Work per whole cycle, one entry per cycle (shape (K − 1,)); [m L_i²/τ²]."""

    end_time: FloatArray  # t̄ at each cycle's end
    drive: FloatArray  # ∫ M_drive dθ
    damping: FloatArray  # ∫ β ω² Σ(x + L0)² dt = −∫ M_damping dθ
    rolling: FloatArray  # ∫ 2gδM |dθ|
    kinetic_change: FloatArray  # ΔE over the cycle, E = 3/2 M R² ω²

    @property
    def residual(self) -> FloatArray:
        """drive − damping − rolling − ΔE per cycle: zero up to the solver's error."""
        out: FloatArray = self.drive - self.damping - self.rolling - self.kinetic_change
        return out

    @property
    def net(self) -> FloatArray:
        """drive − damping per cycle (the summary's net work)."""
        out: FloatArray = self.drive - self.damping
        return out


def energy_budget(data: FigureData) -> EnergyBudget:
    """The per-cycle budget from the exact boundary states; needs at least one whole cycle."""
    b = data.boundaries
    if b.shape[0] < 2:
        raise LceCarError(f"{data.label}: {data.cycles} whole cycle(s); allowed: a run with at least 1 whole cycle "
                          "(the energy budget is per cycle)")
    energy = np.asarray(kinetic_energy(b[:, COL_OMEGA], data.parameters))
    return EnergyBudget(
        end_time=b[1:, 0].copy(),
        drive=np.diff(b[:, COL_WORK_DRIVE]),
        damping=np.diff(b[:, COL_WORK_DAMPING]),
        rolling=np.diff(b[:, COL_WORK_ROLLING]),
        kinetic_change=np.diff(energy),
    )


@dataclass(frozen=True)
class WorkLoop:
    """One cycle, θ from one forward zone entry to the next (2π/n), shapes (m,).

    The loop runs forward along M̄_drive and back along the resisting torque −M̄_damping; its
    area, ∮ = ∫ (M̄_drive + M̄_damping) dθ (trapezoid rule over the samples and the exact
    end states), is the cycle's net work. ``drive_work`` and ``damping_work`` are the solver's
    own work integrals over the same cycle.
    """

    start_time: float
    end_time: float
    angle: FloatArray  # θ − θ_start [rad]
    drive_torque: FloatArray
    resisting_torque: FloatArray  # −M̄_damping ≥ 0 while rolling forward
    area: float
    drive_work: float
    damping_work: float
    rolling_work: float

    @property
    def net_work(self) -> float:
        """drive − damping over the cycle, from the solver's work integrals."""
        return self.drive_work - self.damping_work


def work_loop(data: FigureData, cycle: int = -1) -> WorkLoop:
    """The work loop of whole cycle ``cycle`` (default the last) of ``data``."""
    b = data.boundaries
    k = data.cycles
    if k < 1:
        raise LceCarError(f"{data.label}: no whole cycle; allowed: a run with at least 1 whole cycle for the work loop")
    if not -k <= cycle < k:
        raise LceCarError(f"cycle: got {cycle}; allowed: an index in [{-k}, {k - 1}] ({k} whole cycles)")
    i = cycle % k
    first, last = b[i], b[i + 1]
    inside = (data.t > first[0]) & (data.t < last[0])
    p = data.parameters
    ends = np.stack([first, last])
    ends_drive = drive_torque(ends[:, COL_THETA], ends[:, COL_TEMPERATURE:], p)
    ends_damping = damping_torque(ends[:, COL_OMEGA], ends[:, COL_TEMPERATURE:], p)
    theta = np.concatenate([[first[COL_THETA]], data.theta[inside], [last[COL_THETA]]])
    drive = np.concatenate([[ends_drive[0]], data.drive_torque[inside], [ends_drive[1]]])
    resisting = -np.concatenate([[ends_damping[0]], data.damping_torque[inside], [ends_damping[1]]])
    net = drive - resisting
    area = float(np.sum(0.5 * (net[1:] + net[:-1]) * np.diff(theta)))
    return WorkLoop(
        start_time=float(first[0]),
        end_time=float(last[0]),
        angle=theta - theta[0],
        drive_torque=drive,
        resisting_torque=resisting,
        area=area,
        drive_work=float(last[COL_WORK_DRIVE] - first[COL_WORK_DRIVE]),
        damping_work=float(last[COL_WORK_DAMPING] - first[COL_WORK_DAMPING]),
        rolling_work=float(last[COL_WORK_ROLLING] - first[COL_WORK_ROLLING]),
    )


# ------------------------------------------------------------------------------ drawing
def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend (imported on first use: drawing is optional)."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    return plt


def check_new(path: str | Path) -> Path:
    """``path`` as a Path; :class:`LceCarError` if it exists already."""
    target = Path(path)
    if target.exists():
        raise LceCarError(f"{target}: already exists; refusing to overwrite it")
    return target


def save_png(fig: Any, path: str | Path) -> Path:
    """Write ``fig`` to ``path`` as PNG and close it; never overwrites (checked again at the link)."""
    plt = pyplot()
    target = Path(path)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp.png")
    try:
        check_new(target)
        fig.savefig(tmp, dpi=110, format="png")
        os.link(tmp, target)  # atomic: fails if the file appeared meanwhile
    except FileExistsError:
        raise LceCarError(f"{target}: already exists; refusing to overwrite it") from None
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)
    return target


def window_start(data: FigureData, cycles: int = DEFAULT_CYCLES) -> float:
    """t̄ at which the last ``cycles`` whole cycles begin; the run's start if it has fewer or
    is no longer rolling (then the whole run is the window)."""
    return window(data, cycles)[0]


def window(data: FigureData, cycles: int = DEFAULT_CYCLES) -> tuple[float, float]:
    """(start, end) of the time-series window: the last ``cycles`` whole cycles of a rolling run
    (from the forward zone entry ``cycles`` before the last one to the last one, so exactly
    ``cycles`` cycles, no trailing part); for a run that stops (:func:`stop_time`), from its
    start to :data:`STOP_MARGIN` times its stop, so the decay is not a vertical line on the whole
    run's axis; otherwise the whole run."""
    if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 1:
        raise LceCarError(f"cycles: got {str(cycles)[:20]}; allowed: an integer >= 1")
    b = data.boundaries
    t0, t1 = float(data.t[0]), float(data.t[-1])
    if data.rolling and b.shape[0] > cycles:
        return float(b[-cycles - 1, 0]), float(b[-1, 0])
    stop = stop_time(data)
    if stop is not None and t0 + STOP_MARGIN * (stop - t0) < t1:
        return t0, t0 + STOP_MARGIN * (stop - t0)
    return t0, t1


def stop_time(data: FigureData) -> float | None:
    """t̄ from which the wheel is at rest to the end of the run (ω = 0 in every later sample),
    or None if it still moves at the end."""
    moving = np.flatnonzero(data.omega != 0.0)
    if moving.size == 0:
        return float(data.t[0])
    last = int(moving[-1])
    return None if last == data.t.shape[0] - 1 else float(data.t[last + 1])


def broken(x: FloatArray, y: FloatArray, period: float) -> tuple[FloatArray, FloatArray]:
    """(x mod period, y) with NaN inserted where x wraps, so a line plot does not jump back."""
    folded = np.mod(x, period)
    wraps = np.flatnonzero(np.abs(np.diff(folded)) > 0.5 * period) + 1
    return np.insert(folded, wraps, np.nan), np.insert(np.asarray(y, dtype=np.float64), wraps, np.nan)


def envelope(t: FloatArray, y: FloatArray, bins: int = STRIP_BINS) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(bin centre, min, max) of ``y`` over ``bins`` equal spans of ``t`` (empty bins dropped)."""
    edges = np.linspace(t[0], t[-1], bins + 1)
    which = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, bins - 1)
    lo = np.full(bins, np.inf)
    hi = np.full(bins, -np.inf)
    np.minimum.at(lo, which, y)
    np.maximum.at(hi, which, y)
    keep = np.isfinite(lo)
    centre = 0.5 * (edges[:-1] + edges[1:])
    return centre[keep], lo[keep], hi[keep]


def _strip(ax: Any, data: FigureData, ys: Sequence[FloatArray], span: tuple[float, float]) -> None:
    """The whole run as an envelope, the window shaded."""
    for j, y in enumerate(ys):
        c, lo, hi = envelope(data.t, y)
        ax.fill_between(c, lo, hi, color=f"C{j}", alpha=0.5, lw=0.3)
    ax.axvspan(span[0], span[1], color="0.5", alpha=0.25, lw=0)
    ax.set_xlim(float(data.t[0]), float(data.t[-1]))
    ax.set_xlabel(T_LABEL, fontsize=7)
    ax.tick_params(labelsize=6)
    ax.set_title("whole run (envelope; shaded: the window above)", fontsize=7)


def _time_panel(
    fig: Any, main_spec: Any, strip_spec: Any | None, data: FigureData, ys: Sequence[FloatArray],
    labels: Sequence[str], ylabel: str, title: str, span: tuple[float, float],
) -> list[Any]:
    ax = fig.add_subplot(main_spec)
    w = (data.t >= span[0]) & (data.t <= span[1])
    for j, (y, name) in enumerate(zip(ys, labels, strict=True)):
        ax.plot(data.t[w], y[w], lw=1.0, color=f"C{j}", label=name)
    ax.set(xlabel=T_LABEL, ylabel=ylabel, title=title)
    if len(ys) > 1:
        ax.legend(fontsize=7)
    axes = [ax]
    if strip_spec is not None:
        strip = fig.add_subplot(strip_spec)
        _strip(strip, data, ys, span)
        axes.append(strip)
    return axes


def _zoomed(data: FigureData, span: tuple[float, float]) -> bool:
    return span[0] > float(data.t[0]) or span[1] < float(data.t[-1])


def _span_text(data: FigureData, span: tuple[float, float], cycles: int) -> str:
    """What the time-series window shows, for the panel's title."""
    if not _zoomed(data, span):
        return "whole run"
    if span[0] > float(data.t[0]):
        return f"last {cycles} cycles"
    stop = stop_time(data)
    return f"to its stop (t̄ = {stop:.3g})"


def _tubes(data: FigureData, values: FloatArray) -> tuple[list[FloatArray], list[str]]:
    n = data.parameters.tube_count
    return [values[:, i] for i in range(n)], [f"tube {i + 1}" for i in range(n)]


def _angle_window(data: FigureData) -> npt.NDArray[np.bool_]:
    """Samples of the last revolution (n whole cycles), or of the steady half if there are fewer."""
    n = data.parameters.tube_count
    b = data.boundaries
    if data.rolling and data.cycles >= n:
        inside: npt.NDArray[np.bool_] = (data.t >= b[-n - 1, 0]) & (data.t <= b[-1, 0])
        return inside
    out: npt.NDArray[np.bool_] = data.t >= 0.5 * float(data.t[-1])
    return out


def draw_fig2(runs: Sequence[FigureData], cycles: int = DEFAULT_CYCLES) -> Any:
    """The Fig. 2 figure (not saved): per run, a time course and a phase trajectory."""
    if not runs:
        raise LceCarError("runs: got none; allowed: one or more runs (the paper: static, then rolling)")
    plt = pyplot()
    fig = plt.figure(figsize=(11, 4.4 * len(runs)))
    grid = fig.add_gridspec(2 * len(runs), 2, height_ratios=[3.2, 1.0] * len(runs), hspace=0.55, wspace=0.3)
    letters = "abcdefghijklmnop"
    for r, d in enumerate(runs):
        span = window(d, cycles)
        zoomed = _zoomed(d, span)
        a, b = letters[2 * r], letters[2 * r + 1]
        main_spec = grid[2 * r, 0] if zoomed else grid[2 * r: 2 * r + 2, 0]
        _time_panel(fig, main_spec, grid[2 * r + 1, 0] if zoomed else None, d, [d.speed], [""],
                    SPEED_LABEL, f"({a}) {d.label}: time course, {_span_text(d, span, cycles)}", span)
        ax = fig.add_subplot(grid[2 * r: 2 * r + 2, 1])
        n = d.parameters.tube_count
        if zoomed and span[0] > float(d.t[0]):
            cycle = TWO_PI / n
            steady = (d.t >= span[0]) & (d.t <= span[1])
            x, y = broken(d.theta[d.t < span[0]], d.omega[d.t < span[0]], cycle)
            ax.plot(x, y, lw=0.4, color="0.75", label="transient")
            x, y = broken(d.theta[steady], d.omega[steady], cycle)
            ax.plot(x, y, lw=1.2, color="C3", label=f"last {cycles} cycles")
            ax.set_xlabel(rf"$\theta$ mod 2π/n [rad] (n = {n})")
            ax.legend(fontsize=7)
        else:
            ax.plot(d.theta, d.omega, lw=1.0, color="C0")
            ax.set_xlabel(THETA_LABEL)
        ax.set(ylabel=OMEGA_LABEL, title=f"({b}) {d.label}: phase trajectory")
    return fig


def plot_fig2(runs: Sequence[FigureData], path: str | Path, cycles: int = DEFAULT_CYCLES) -> Path:
    """Fig. 2 (a–d): for each run (the paper: static T0 = 0, then rolling T0 = 1) its time course
    over the last ``cycles`` cycles with a whole-run strip, and its phase trajectory."""
    check_new(path)
    return save_png(draw_fig2(runs, cycles), path)


def draw_fig3(data: FigureData, cycles: int = DEFAULT_CYCLES) -> Any:
    """The Fig. 3 figure (not saved): panels (a)–(f) and their whole-run strips."""
    plt = pyplot()
    fig = plt.figure(figsize=(11, 13))
    grid = fig.add_gridspec(5, 2, height_ratios=[3.2, 3.2, 1.0, 3.2, 1.0], hspace=0.6, wspace=0.3)
    span_t = window(data, cycles)
    zoomed = _zoomed(data, span_t)
    span = _span_text(data, span_t, cycles)
    rev = _angle_window(data)

    for col, (y, symbol, letter) in enumerate(((data.drive_torque, DRIVE_SYMBOL, "a"),
                                               (data.damping_torque, DAMPING_SYMBOL, "b"))):
        ax = fig.add_subplot(grid[0, col])
        x, yy = broken(data.theta[rev], y[rev], TWO_PI)
        ax.plot(x, yy, lw=1.2, color=f"C{col}")
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set(xlabel=r"$\theta$ mod 2π [rad] (last revolution)", ylabel=f"torque {TORQUE_UNIT}")
        ax.set_title(f"({letter}) {'driving' if col == 0 else 'damping'} torque\n{symbol}", fontsize=9)

    rope, names = _tubes(data, data.rope_length)
    _time_panel(fig, grid[1, 0], grid[2, 0] if zoomed else None, data, rope, names, LENGTH_LABEL,
                f"(c) rope length, {span}", span_t)
    _time_panel(fig, grid[1, 1], grid[2, 1] if zoomed else None, data, [data.speed], [""], SPEED_LABEL,
                f"(d) self-propulsion speed, {span}", span_t)
    tension, names = _tubes(data, data.tension)
    _time_panel(fig, grid[3, 0], grid[4, 0] if zoomed else None, data, tension, names, TENSION_LABEL,
                f"(e) rope tension, {span}", span_t)
    ax = fig.add_subplot(grid[3:5, 1])
    for j, (y, name) in enumerate(zip(tension, names, strict=True)):
        x, yy = broken(data.theta[rev], y[rev], TWO_PI)
        ax.plot(x, yy, lw=1.2, color=f"C{j}", label=name)
    ax.set(xlabel=r"$\theta$ mod 2π [rad] (last revolution)", ylabel=TENSION_LABEL,
           title="(f) rope tension against the angle")
    ax.legend(fontsize=7)
    fig.suptitle(f"Fig. 3: {data.label}", fontsize=11)
    return fig


def plot_fig3(data: FigureData, path: str | Path, cycles: int = DEFAULT_CYCLES) -> Path:
    """Fig. 3 (a–f) of a rolling run: torques and tension against θ, rope length, speed and
    tension against t̄ over the last ``cycles`` cycles (with whole-run strips)."""
    check_new(path)
    return save_png(draw_fig3(data, cycles), path)


def draw_energy(data: FigureData) -> Any:
    """The energy-budget figure (not saved): (a) per cycle over the run, (b) the last cycle."""
    budget = energy_budget(data)
    p = data.parameters
    plt = pyplot()
    fig, (ax, bars) = plt.subplots(1, 2, figsize=(12, 5.4), gridspec_kw={"width_ratios": [2.2, 1]})
    t = budget.end_time
    ax.plot(t, budget.drive, ".-", ms=2, lw=0.8, label=r"driving torque $\int\bar{M}_\mathrm{drive}\,d\theta$")
    ax.plot(t, budget.damping, ".-", ms=2, lw=0.8, label=r"damping $-\int\bar{M}_\mathrm{damping}\,d\theta$")
    ax.plot(t, budget.rolling, ".-", ms=2, lw=0.8,
            label=r"rolling resistance $2\bar{g}\bar{\delta}\bar{M}\,|\Delta\theta|$")
    ax.plot(t, budget.kinetic_change, ".-", ms=2, lw=0.8,
            label=r"$\Delta E$, $E = \frac{3}{2}\bar{M}\bar{R}^2\bar{\omega}^2$")
    ax.axhline(2 * p.gravity * p.rolling_resistance * p.mass_ratio * TWO_PI / p.tube_count, color="k", ls=":",
               lw=0.8, label=r"$2\bar{g}\bar{\delta}\bar{M}\cdot 2\pi/n$ (net work on the limit cycle)")
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set(xlabel=r"end of the cycle, $\bar{t}$ (dimensionless, unit τ)", ylabel=WORK_UNIT,
           title=f"(a) energy budget per cycle (2π/n), {budget.drive.shape[0]} cycles")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3)
    names = ["drive", "−damping", "−rolling", "−ΔE", "residual"]
    values = [budget.drive[-1], -budget.damping[-1], -budget.rolling[-1], -budget.kinetic_change[-1],
              budget.residual[-1]]
    bars.bar(names, values, color=["C0", "C1", "C2", "C3", "0.4"])
    bars.axhline(0.0, color="k", lw=0.6)
    for k, v in enumerate(values):
        bars.annotate(f"{v:.4g}", (k, v), ha="center", va="bottom" if v >= 0 else "top", fontsize=7)
    bars.set(ylabel=f"{WORK_UNIT}, signed", title="(b) the last cycle\ndrive − damping − rolling − ΔE = residual")
    bars.title.set_fontsize(9)
    fig.suptitle(f"Energy: {data.label}", fontsize=11)
    fig.tight_layout()
    return fig


def plot_energy(data: FigureData, path: str | Path) -> Path:
    """The per-cycle energy budget (drive, damping, rolling resistance, ΔE) of a rolling run."""
    check_new(path)
    return save_png(draw_energy(data), path)


def draw_work_loop(data: FigureData, cycle: int = -1) -> Any:
    """The work-loop figure (not saved)."""
    loop = work_loop(data, cycle)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.6))
    x = loop.angle
    ax.plot(x, loop.drive_torque, color="C0", lw=1.4, label=r"driving torque $\bar{M}_\mathrm{drive}$")
    ax.plot(x, loop.resisting_torque, color="C1", lw=1.4,
            label=r"resisting torque $-\bar{M}_\mathrm{damping}"
                  r" = \bar{\beta}\bar{\omega}\sum_i(\bar{x}_i+\bar{L}_0)^2$")
    net = loop.drive_torque - loop.resisting_torque
    ax.fill_between(x, loop.resisting_torque, loop.drive_torque, where=net >= 0, color="C2", alpha=0.3,
                    label="positive net work")
    ax.fill_between(x, loop.resisting_torque, loop.drive_torque, where=net < 0, color="C3", alpha=0.3,
                    label="negative net work")
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set(xlabel=r"$\theta - \theta_\mathrm{start}$ [rad], one cycle of 2π/n", ylabel=f"torque {TORQUE_UNIT}",
           title=(f"work loop, t̄ = {loop.start_time:.6g} to {loop.end_time:.6g}: area {loop.area:.5g}\n"
                  f"(net work from the work integrals: {loop.net_work:.5g})"))
    ax.title.set_fontsize(9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def plot_work_loop(data: FigureData, path: str | Path, cycle: int = -1) -> Path:
    """Driving torque and −M̄_damping against θ over one cycle; the enclosed area is the net work."""
    check_new(path)
    return save_png(draw_work_loop(data, cycle), path)


def write_paper_figures(static: Trajectory, rolling: Trajectory, out: str | Path) -> list[Path]:
    """fig2.png (static, rolling), fig3.png, energy.png and work_loop.png of ``rolling`` in the
    existing directory ``out``; refuses (before drawing anything) if any of them exists."""
    directory = Path(out)
    if not directory.is_dir():
        raise LceCarError(f"{directory}: not a directory; allowed: an existing directory for the PNG files")
    names = ("fig2.png", "fig3.png", "energy.png", "work_loop.png")
    for name in names:
        check_new(directory / name)
    rolled, still = (from_trajectory(tr, f"{summarize(tr).pattern.value}, T0 = {tr.parameters.limit_temperature:g}")
                     for tr in (rolling, static))
    return [
        plot_fig2([still, rolled], directory / names[0]),
        plot_fig3(rolled, directory / names[1]),
        plot_energy(rolled, directory / names[2]),
        plot_work_loop(rolled, directory / names[3]),
    ]
