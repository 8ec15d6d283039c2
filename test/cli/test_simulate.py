import json
import subprocess
import sys

import pytest

from lce_car_ros.cli.main import main


def run_cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_simulate_json_has_the_contract_fields(capsys):
    code, out, err = run_cli(capsys, "simulate", "--json", "--t-end", "200")
    assert code == 0, err
    data = json.loads(out)
    keys = ("pattern", "mean_speed", "amplitude", "period", "net_work", "method", "steps", "compute_s", "parameters")
    for key in keys:
        assert key in data
    assert data["pattern"] == "self-propulsion"
    assert data["method"] == "rk4" and data["steps"] == 200_000
    assert data["parameters"]["tube_count"] == 2


def test_simulate_reference_and_set(capsys):
    code, out, _ = run_cli(capsys, "simulate", "--json", "--method", "reference", "--t-end", "100",
                           "--set", "limit_temperature=0")
    assert code == 0
    data = json.loads(out)
    assert data["pattern"] == "static" and data["method"] == "reference"
    assert data["parameters"]["limit_temperature"] == 0.0


def test_csv_is_written_once_and_never_overwritten(capsys, tmp_path):
    target = tmp_path / "run.csv"
    code, _, _ = run_cli(capsys, "simulate", "--t-end", "5", "--csv", str(target))
    assert code == 0
    lines = target.read_text().splitlines()
    assert lines[0].startswith("t,theta,omega,speed,work_drive")
    assert len(lines) == 1 + 501
    before = target.read_bytes()
    code, _, err = run_cli(capsys, "simulate", "--t-end", "5", "--csv", str(target))
    assert code == 2 and "refusing to overwrite" in err
    assert target.read_bytes() == before


BAD = [
    (["simulate", "--set", "damping=nan"], "'damping'"),
    (["simulate", "--set", "damping=-1"], "[0, 100]"),
    (["simulate", "--set", "dampng=1"], "unknown parameter 'dampng'"),
    (["simulate", "--set", "tube_count=2.5"], "integer"),
    (["simulate", "--set", "gravity"], "NAME=VALUE"),
    (["simulate", "--method", "euler"], "method"),
    (["simulate", "--dt", "0"], "dt"),
    (["simulate", "--t-end", "inf"], "t_end"),
    (["simulate", "--dt", "abc"], "invalid float"),
    (["simulate", "--config", "/nonexistent.yaml"], "cannot read"),
    (["simulate", "--bogus"], "unrecognized"),
]


@pytest.mark.parametrize(("argv", "fragment"), BAD)
def test_bad_input_is_one_line_exit_2(capsys, argv, fragment):
    code, out, err = run_cli(capsys, *argv)
    assert code == 2
    assert out == ""
    assert len(err.strip().splitlines()) == 1, err
    assert fragment in err
    assert "Traceback" not in err


def test_broken_yaml_names_the_line(capsys, tmp_path):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("/**:\n  ros__parameters:\n    damping: 0.1\n    damping: 0.2\n")
    code, _, err = run_cli(capsys, "simulate", "--config", str(cfg))
    assert code == 2
    assert f"{cfg}:4:" in err and "duplicate key 'damping'" in err


def test_console_entry_point_runs_as_a_process():
    proc = subprocess.run(
        [sys.executable, "-m", "lce_car_ros.cli.main", "simulate", "--set", "gravity=-1"],
        capture_output=True, text=True, timeout=120, check=False,
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
