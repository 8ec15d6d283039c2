"""Report pieces and the analysis commands: JSON, PNGs, one-line errors, nothing overwritten."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from lce_car_ros.analysis.calibration import GridPoint
from lce_car_ros.analysis.report import calibration_table, draw_sweep, plot_sweep, write_markdown
from lce_car_ros.analysis.sweeps import TREND_RANGES, Sweep
from lce_car_ros.analysis.thresholds import Claim, claims_table
from lce_car_ros.cli.main import main
from lce_car_ros.core.limit_cycle import Attractor
from lce_car_ros.core.metrics import Pattern

PNG = b"\x89PNG\r\n\x1a\n"
FAST = ["--t-end", "80", "--no-progress"]


def _summary(v: float) -> Attractor:
    return Attractor(Pattern.SELF_PROPULSION, True, "shooting", 1e-12, (0.9 + 0j,), v, 0.1 * v, 3.0, 1.0, 0.4, 0.6,
                     0.9 * v, 1.0, (v / 2.5, 0.1, 0.2), 20)


def _static() -> Attractor:
    return Attractor(Pattern.STATIC, True, "rest", 0.0, (), 0.0, 0.0, math.nan, 0.0, 0.0, 0.0, 0.0, 0.0, (), 1)


def test_sweep_panel_breaks_at_static_points_and_names_the_values_it_lacks() -> None:
    values = (0.05, 0.1, 0.15, 0.2, 0.25)
    s = Sweep("damping", values, (_summary(1.0), _summary(1.1), _static(), _summary(1.3), _static()))
    fig = draw_sweep(s, [], [(0.2, _static())])
    panel_a, speed, amplitude = fig.axes
    assert any("damping=0.2: static in this model (paper draws a cycle)" in t.get_text()
               for t in panel_a.get_legend().get_texts())
    for ax in (speed, amplitude):
        for line in ax.get_lines():
            xs = list(line.get_xdata())
            if line.get_label().startswith(("v̄", "A")):  # a rolling run: never through a static value
                assert not {0.15, 0.25} & set(xs)
        assert ax.get_ylim()[0] <= 0.0  # both axes from 0
    marks = [ln for ln in speed.get_lines() if ln.get_label().startswith("static")]
    assert len(marks) == 1 and list(marks[0].get_xdata()) == [0.15, 0.25] and marks[0].get_linestyle() == "None"
    runs = [ln for ln in speed.get_lines() if ln.get_linestyle() == "-"]
    assert sorted(tuple(ln.get_xdata()) for ln in runs) == [(0.05, 0.1), (0.2,)]  # broken at 0.15
    lo, hi = TREND_RANGES["damping"]
    spans = [p for p in speed.patches if p.get_label().startswith("Table 2 range")]
    assert len(spans) == 1
    span = spans[0]
    assert span.get_x() == pytest.approx(lo) and span.get_x() + span.get_width() == pytest.approx(hi)
    fg_close(fig)


def test_sweep_panel_shows_a_near_constant_amplitude_flat() -> None:
    # A changing by 6e-4 of itself (sweep_wheel_radius): drawn from 0, it is flat, and the legend says so
    s = Sweep("wheel_radius", (2.0, 2.5, 3.0), tuple(_summary(v) for v in (1.0, 1.0003, 1.0006)))
    fig = draw_sweep(s)
    _, amplitude = fig.axes
    lo, hi = amplitude.get_ylim()
    assert lo <= 0.0 and hi < 1.2 * 0.10006
    labels = [ln.get_label() for ln in amplitude.get_lines()]
    assert any(lab.startswith("A, rolling (spread 0.0006") for lab in labels)
    fg_close(fig)


def fg_close(fig: object) -> None:
    from lce_car_ros.analysis.report import _pyplot

    _pyplot().close(fig)


def test_tables_mark_each_claim() -> None:
    claims = [Claim("a", "paper says 1", "1.01", True, "1.0%", "±25%"), Claim("b", "paper says 2", "5", False)]
    text = claims_table(claims)
    assert "| `a` | paper says 1 | 1.01 | 1.0% | ±25% | agrees |" in text
    assert "| `b` | paper says 2 | 5 | – | – | **disagrees** |" in text
    grid = calibration_table([GridPoint(1.0, 3.0, tuple(claims)), GridPoint(2.0, 3.0, (claims[0],))], 2)
    assert "| 1 | 1/2" in grid and "| 2 | 1/2" in grid


def test_figures_and_report_are_never_overwritten(tmp_path: Path) -> None:
    s = Sweep("gravity", (1.0, 2.0, 3.0), tuple(_summary(v) for v in (1.0, 2.0, 3.0)))
    png = plot_sweep(s, tmp_path / "s.png")
    assert png.read_bytes().startswith(PNG)
    with pytest.raises(FileExistsError):
        plot_sweep(s, tmp_path / "s.png")
    md = write_markdown(tmp_path / "r.md", [("A", "body")], "T")
    assert md.read_text().startswith("# T\n\n## A\n\nbody")
    with pytest.raises(FileExistsError):
        write_markdown(tmp_path / "r.md", [], "T")


def test_sweep_command_json_and_plots(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    plots = tmp_path / "plots"
    assert main(["sweep", "T0", "0.5", "1.5", "3", *FAST, "--json", "--plots", str(plots)]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert [p["value"] for p in payload["points"]] == [0.5, 1.0, 1.5]
    assert all(p["pattern"] in ("static", "self-propulsion", "undetermined") for p in payload["points"])
    png = plots / "sweep_limit_temperature.png"
    before = png.read_bytes()
    assert before.startswith(PNG)
    assert main(["sweep", "T0", "0.5", "1.5", "3", *FAST, "--plots", str(plots)]) == 2
    assert "already exists" in capsys.readouterr().err
    assert png.read_bytes() == before


@pytest.mark.parametrize(
    "argv",
    [
        ["sweep", "T0", "1", "0.5", "3"],
        ["sweep", "T0", "0", "1", "0"],
        ["sweep", "warp", "0", "1", "3"],
        ["sweep", "T0", "0", "1", "3", "--set", "nope=1"],
        ["sweep", "T0", "0", "1", "3", "--t-end", "1e12", "--dt", "1e-6"],
        ["critical", "warp"],
        ["critical", "T0", "--range", "1", "0"],
        ["phase-diagram", "--t0-count", "100000", "--alpha-count", "100000"],
        ["phase-diagram", "--t0-count", "0"],
        ["calibrate", "--mass-ratios", "abc"],
        ["calibrate", "--mass-ratios", "-1"],
    ],
)
def test_bad_input_is_one_line_and_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("lce-car") and "\n" not in err and "Traceback" not in err


def test_critical_command(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["critical", "delta", "--initial", "rest", "--scan", "4", "--tolerance", "0.01", *FAST, "--json"]
    assert main(argv) == 0
    (r,) = json.loads(capsys.readouterr().out)["results"]
    assert r["initial"] == "rest" and r["claimed"] == [0.03]
    assert len(r["analytic_eq21_with_M"]) == 1 and len(r["critical"]) >= 1


def test_reproduce_refuses_an_existing_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "report.md").write_text("mine")
    assert main(["reproduce", "--out", str(tmp_path)]) == 2
    assert "refusing to overwrite" in capsys.readouterr().err
    assert (tmp_path / "report.md").read_text() == "mine"
