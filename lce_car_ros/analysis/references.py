"""Reference trajectories of the paper's named cases, made by the core's ``reference`` solver.

Files (``config/references/``, installed to ``share/lce_car_ros/config/references/``), two
per case, format version 1:

* ``<case>.json``: what the case is and its invariants: ``format``, ``version``, ``case``,
  ``description``, ``solver`` (``reference``, rtol = atol = 1e-12), ``t_end`` (τ),
  ``sample_dt`` and ``stretch_t_end`` (the dense first stretch), ``coarse_dt``, ``parameters``
  (every schema parameter), ``moving_at_end``, ``summary`` (pattern, v̄, A, period, work per
  cycle, energy residual over [0, t_end]) and ``arrays`` (the npz file's name);
* ``<case>.npz`` (numpy, compressed): ``stretch`` samples every ``sample_dt`` on
  [0, stretch_t_end], ``coarse`` samples every ``coarse_dt`` on [0, t_end] (columns as
  :class:`~lce_car_ros.core.solvers.base.Trajectory.samples`: t, θ, ω, W_drive, W_damping,
  W_rolling, T_1..T_n) and every ``event`` of the run (rows as ``Trajectory.events``).

Zone entries and exits carry the state at the event, so the invariants over any
[0, T], T a multiple of ``coarse_dt``, are recomputed exactly from the coarse samples and
the events (:meth:`Reference.truncated`). Regenerate with
``lce-car references --regenerate DIR``; a test checks that this reproduces the shipped files.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lce_car_ros.core.errors import LceCarError
from lce_car_ros.core.metrics import summarize
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers import RunSettings, get_solver
from lce_car_ros.core.solvers.base import COL_TEMPERATURE, EV_STATE, EV_T, Trajectory

FORMAT = "lce_car_ros reference trajectory"
VERSION = 1
T_END = 200.0  # τ: the default duration of `lce-car sim`
SAMPLE_DT = 0.05  # τ: the twin's default exchange step, so the stretch lines up with its samples
STRETCH_T_END = 20.0
COARSE_DT = 1.0
PI = math.pi


@dataclass(frozen=True)
class Case:
    name: str
    description: str
    changes: Mapping[str, float]

    def parameters(self) -> Parameters:
        return Parameters().replace(**self.changes)


# The paper's named cases: Fig. 2a/2c and one value per Fig. 6–14 from the curves the text
# names (the base case otherwise, section 3.1).
CASES: tuple[Case, ...] = (
    Case("fig2a_static", "Fig. 2a,b: static pattern, T0 = 0", {"limit_temperature": 0.0}),
    Case("fig2c_self_propulsion", "Fig. 2c,d: self-propulsion, the base case", {}),
    Case("fig6_gravity_5", "Fig. 6: g = 5", {"gravity": 5.0}),
    Case("fig7_limit_temperature_1.2", "Fig. 7: T0 = 1.2", {"limit_temperature": 1.2}),
    Case("fig8_thermal_contraction_0.2", "Fig. 8: α = 0.2", {"thermal_contraction": 0.2}),
    Case("fig9_wheel_radius_3", "Fig. 9: R = 3", {"wheel_radius": 3.0}),
    Case("fig10_damping_0.05", "Fig. 10: β = 0.05", {"damping": 0.05}),
    Case("fig11_rolling_resistance_0", "Fig. 11: δ = 0", {"rolling_resistance": 0.0}),
    Case("fig12_lce_stiffness_30", "Fig. 12: k_l = 30", {"lce_stiffness": 30.0}),
    Case("fig13_spring_stiffness_30", "Fig. 13: k_s = 30", {"spring_stiffness": 30.0}),
    Case("fig14_illumination_angle_pi", "Fig. 14: θ0 = π", {"illumination_angle": PI}),
)


def case(name: str) -> Case:
    for c in CASES:
        if c.name == name:
            return c
    raise LceCarError(f"reference case {name!r}: allowed: one of {', '.join(c.name for c in CASES)}")


@dataclass(frozen=True)
class Reference:
    """A loaded (or freshly computed) reference trajectory."""

    name: str
    description: str
    parameters: Parameters
    t_end: float
    sample_dt: float
    coarse_dt: float
    stretch: np.ndarray
    coarse: np.ndarray
    events: np.ndarray
    summary: dict[str, Any]
    source: str

    def truncated(self, t: float) -> Trajectory:
        """The run on [0, T], T = the largest multiple of ``coarse_dt`` ≤ min(t, t_end)."""
        upto = min(t, self.t_end)
        samples = self.coarse[self.coarse[:, 0] <= upto + 1e-9]
        if samples.shape[0] < 2:
            raise LceCarError(f"{self.source}: the run is shorter than {2 * self.coarse_dt:g} τ; nothing to compare")
        end = float(samples[-1, 0])
        events = self.events[self.events[:, 0] <= end + 1e-12]
        return Trajectory(self.parameters, "reference", samples, events,
                          moving_at_end=bool(samples[-1, 2] != 0.0), steps=0)


def compute(c: Case, t_end: float = T_END) -> Reference:
    p = c.parameters()
    trajectory = get_solver("reference").solve(p, RunSettings(t_end=t_end, sample_dt=SAMPLE_DT))
    s = trajectory.samples
    stretch = s[s[:, 0] <= STRETCH_T_END + 1e-9]
    step = round(COARSE_DT / SAMPLE_DT)
    coarse = s[::step]
    if coarse[-1, 0] < s[-1, 0] - 1e-9:
        coarse = np.vstack([coarse, s[-1]])
    return Reference(c.name, c.description, p, float(s[-1, 0]), SAMPLE_DT, COARSE_DT, stretch, coarse,
                     trajectory.events, summarize(trajectory).as_dict(), f"computed:{c.name}")


def save(ref: Reference, directory: Path) -> tuple[Path, Path]:
    """Write ``<case>.json`` and ``<case>.npz`` into ``directory``; refuse to overwrite."""
    json_path, npz_path = directory / f"{ref.name}.json", directory / f"{ref.name}.npz"
    for path in (json_path, npz_path):
        if path.exists():
            raise LceCarError(f"{path}: already exists; refusing to overwrite it (choose a new directory)")
    document = {
        "format": FORMAT, "version": VERSION, "case": ref.name, "description": ref.description,
        "solver": "reference", "rtol": 1e-12, "atol": 1e-12,
        "t_end": ref.t_end, "sample_dt": ref.sample_dt, "stretch_t_end": STRETCH_T_END, "coarse_dt": ref.coarse_dt,
        "parameters": ref.parameters.as_dict(),
        "moving_at_end": bool(ref.coarse[-1, 2] != 0.0),
        "summary": ref.summary, "arrays": npz_path.name,
        "regenerate": "lce-car references --regenerate DIR",
    }
    with open(npz_path, "xb") as fh:
        np.savez_compressed(fh, stretch=ref.stretch, coarse=ref.coarse, events=ref.events)
    with open(json_path, "x", encoding="utf-8") as fh:
        json.dump(document, fh, indent=2, sort_keys=False, allow_nan=False)
        fh.write("\n")
    return json_path, npz_path


MAX_T_END = 1e6  # τ: far beyond any case (200 τ); a reference claiming more is not one of ours
_GRID_SLACK = 1e-9  # τ: sample times are multiples of the step up to rounding


def load(path: str | Path) -> Reference:
    """Read a reference (the ``.json``; its ``.npz`` beside it); :class:`LceCarError` if unreadable,
    if its arrays lie outside its directory, or if its times or arrays are not a whole run on
    [0, t_end] (a cut array, absurd or non-finite times: see :func:`_check_arrays`)."""
    p = Path(path)
    try:
        document = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise LceCarError(f"{p}: no such reference file; allowed: a <case>.json of config/references") from None
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:  # RecursionError: nested too deep
        raise LceCarError(f"{p}: not a reference file ({type(exc).__name__}); allowed: a <case>.json") from None
    if not isinstance(document, dict) or document.get("format") != FORMAT or document.get("version") != VERSION:
        raise LceCarError(f"{p}: not a reference file of format {FORMAT!r} version {VERSION}")
    try:
        npz = _arrays_path(p, document["arrays"])
        times = {key: _time(p, key, document[key]) for key in ("t_end", "sample_dt", "coarse_dt")}
        arrays = np.load(npz)
        params = Parameters.from_mapping(document["parameters"])
        ref = Reference(
            str(document["case"]), str(document["description"]), params, times["t_end"],
            times["sample_dt"], times["coarse_dt"], arrays["stretch"], arrays["coarse"],
            arrays["events"], dict(document["summary"]), str(p),
        )
    except LceCarError:
        raise
    except Exception as exc:
        raise LceCarError(f"{p}: reference file is incomplete or corrupt ({type(exc).__name__}: {exc})") from None
    _check_arrays(ref, document.get("stretch_t_end"))
    return ref


def _arrays_path(p: Path, name: object) -> Path:
    """The npz file ``name`` names: a plain file name in the reference's own directory (no
    absolute path, no ``..``, no symbolic link leading out of it)."""
    allowed = "allowed: the bare name of an .npz file beside the .json"
    if not isinstance(name, str) or not name or Path(name).name != name or name in (".", ".."):
        raise LceCarError(f"{p}: arrays: got {name!r}; {allowed}")
    directory = p.parent.resolve()
    target = (p.parent / name).resolve()
    if target.parent != directory:
        raise LceCarError(f"{p}: arrays: {name!r} leads to {target}, outside {directory}; {allowed}")
    return target


def _time(p: Path, key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or not 0.0 < float(value) <= MAX_T_END:
        raise LceCarError(f"{p}: {key}: got {value!r}; allowed: a finite number of τ in (0, {MAX_T_END:g}]")
    return float(value)


def _check_arrays(ref: Reference, stretch_t_end: object) -> None:
    """The arrays are one whole run: 2-D and finite, ``coarse`` every ``coarse_dt`` from 0 to
    ``t_end`` (its last row at t_end), ``stretch`` every ``sample_dt`` from 0 to ``stretch_t_end``,
    events with the columns of the tube count, in time order within [0, t_end]."""
    where, n = ref.source, ref.parameters.tube_count
    columns = {"stretch": COL_TEMPERATURE + n, "coarse": COL_TEMPERATURE + n,
               "events": EV_STATE + COL_TEMPERATURE - 1 + n}
    for name, width in columns.items():
        a = getattr(ref, name)
        if a.ndim != 2 or a.shape[1] != width or a.dtype.kind != "f" or not np.all(np.isfinite(a)):
            raise LceCarError(f"{where}: {name}: shape {a.shape} of {a.dtype}; allowed: finite float rows of {width} "
                              f"columns ({n} tubes)")

    def on_grid(name: str, rows: np.ndarray, dt: float, end: float) -> None:
        expected = round(end / dt) + 1
        t = rows[:, 0]
        grid = np.arange(t.shape[0]) * dt
        ok = t.shape[0] == expected and bool(np.all(np.abs(t - grid) <= _GRID_SLACK * max(1.0, end)))
        if not ok:
            last = f"{float(t[-1]):g}" if t.size else "nothing"
            raise LceCarError(f"{where}: {name}: {t.shape[0]} rows to t = {last} τ; allowed: {expected} rows, one "
                              f"every {dt:g} τ from 0 to {end:g} τ (a cut or edited array is not a reference)")

    coarse = ref.coarse
    if coarse.shape[0] < 2 or abs(float(coarse[-1, 0]) - ref.t_end) > _GRID_SLACK * max(1.0, ref.t_end):
        last = f"{float(coarse[-1, 0]):g}" if coarse.size else "nothing"
        raise LceCarError(f"{where}: coarse: ends at t = {last} τ, t_end is {ref.t_end:g} τ; allowed: a coarse array "
                          "from 0 to t_end")
    on_grid("coarse", coarse[:-1], ref.coarse_dt, (coarse.shape[0] - 2) * ref.coarse_dt)
    if not ref.t_end - ref.coarse_dt - _GRID_SLACK * max(1.0, ref.t_end) <= float(coarse[-2, 0]) < ref.t_end:
        raise LceCarError(f"{where}: coarse: rows every {ref.coarse_dt:g} τ do not reach t_end {ref.t_end:g} τ")
    end = _time(Path(where), "stretch_t_end", stretch_t_end) if stretch_t_end is not None else STRETCH_T_END
    on_grid("stretch", ref.stretch, ref.sample_dt, min(end, ref.t_end))
    t = ref.events[:, EV_T]
    if t.size and (np.any(np.diff(t) < 0.0) or float(t[0]) < 0.0 or float(t[-1]) > ref.t_end + _GRID_SLACK):
        raise LceCarError(f"{where}: events: not in time order within [0, {ref.t_end:g}] τ")


def shipped_directory() -> Path:
    """``config/references`` of the source tree, else of the install prefix."""
    here = Path(__file__).resolve().parents[2] / "config" / "references"
    if here.is_dir():
        return here
    return Path(sys.prefix) / "share" / "lce_car_ros" / "config" / "references"


def regenerate(directory: str | Path) -> list[Path]:
    """Compute every case and write it into ``directory`` (created; files must not exist)."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for c in CASES:
        written.extend(save(compute(c), out))
    return written
