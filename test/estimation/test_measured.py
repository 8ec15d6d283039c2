"""Measured input: CSV and bag loading, and one line with exit 2 for each bad input."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from lce_car_ros.bag.writer import BagWriter, TopicSpec
from lce_car_ros.cli.main import main
from lce_car_ros.estimation.measured import MeasurementError, load, load_csv, write_csv


def _csv(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


Row = tuple[float, list[str], list[float]]


def _joint_state_bag(path: Path, rows: list[Row], topic: str = "/joint_states") -> Path:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    with BagWriter(path) as writer:
        writer.add_topic(TopicSpec(topic, "sensor_msgs/msg/JointState"))
        for t, names, positions in rows:
            msg = JointState()
            msg.header.stamp.sec = int(t)
            msg.header.stamp.nanosec = round((t - int(t)) * 1e9)
            msg.name = names
            msg.position = positions
            writer.write(topic, serialize_message(msg), int(t * 1e9))
    return path


def test_csv_start_time_is_removed(tmp_path: Path) -> None:
    path = _csv(tmp_path / "a.csv", "t_s,theta_rad\n100.0,5.0\n100.5,5.25\n101.0,5.5\n")
    data = load_csv(path)
    assert data.start_s == 100.0
    assert data.t_s.tolist() == [0.0, 0.5, 1.0]
    assert data.theta_rad.tolist() == [5.0, 5.25, 5.5]


def test_write_csv_round_trips(tmp_path: Path) -> None:
    t = np.linspace(3.0, 4.0, 11)
    theta = np.sin(t) * 0.1 + t
    write_csv(tmp_path / "r.csv", t, theta)
    data = load(tmp_path / "r.csv")
    assert np.array_equal(data.theta_rad, theta)
    assert np.allclose(data.t_s, t - 3.0, rtol=0, atol=1e-15)


BAD_CSV = {
    "nan": ("t_s,theta_rad\n0,1\n0.1,nan\n0.2,1.2\n", "theta_rad = nan"),
    "time_not_increasing": ("t_s,theta_rad\n0,1\n0.1,1.1\n0.1,1.2\n", "strictly increasing"),
    "single_sample": ("t_s,theta_rad\n0,1\n", "a single sample"),
    "no_samples": ("t_s,theta_rad\n", "no samples"),
    "wrong_columns": ("time,angle\n0,1\n0.1,1.1\n", "header"),
    "three_columns": ("t_s,theta_rad\n0,1,2\n0.1,1.1,2\n", "columns"),
    "not_a_number": ("t_s,theta_rad\n0,1\n0.1,abc\n", "'abc'"),
    "wrapped_angle": ("t_s,theta_rad\n0,6.2\n0.1,0.05\n0.2,0.1\n", "jumps"),
    "huge_angle": ("t_s,theta_rad\n0,1e12\n0.1,1e12\n", "|θ|"),
    "infinite_time": ("t_s,theta_rad\n0,1\ninf,1.1\n", "t_s = inf"),
}


@pytest.mark.parametrize("case", sorted(BAD_CSV))
def test_bad_csv_is_one_line_and_exit_2(case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text, expected = BAD_CSV[case]
    path = _csv(tmp_path / f"{case}.csv", text)
    with pytest.raises(MeasurementError, match=None):
        load(path)
    code = main(["fit", str(path), "--free", "damping"])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1, err
    assert expected in err
    assert "Traceback" not in err


def test_missing_file_and_bad_free(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fit", str(tmp_path / "none.csv"), "--free", "damping"]) == 2
    assert "no such file" in capsys.readouterr().err
    path = _csv(tmp_path / "ok.csv", "t_s,theta_rad\n0,1\n0.1,1.1\n0.2,1.2\n")
    assert main(["fit", str(path), "--free", "no_such_group"]) == 2
    assert "no_such_group" in capsys.readouterr().err
    assert main(["fit", str(path), "--free", "tube_count"]) == 2
    assert "cannot be fitted" in capsys.readouterr().err


def test_bag_joint_states(tmp_path: Path) -> None:
    rows = [(10.0 + 0.01 * k, ["rear_wheel", "wheel"], [0.0, 0.1 * k]) for k in range(5)]
    data = load(_joint_state_bag(tmp_path / "bag", rows))
    assert np.allclose(data.t_s, 0.01 * np.arange(5), atol=1e-9)
    assert data.theta_rad.tolist() == [0.1 * k for k in range(5)]
    assert math.isclose(data.start_s, 10.0)


def test_bad_bag_topic_and_joint(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rows = [(0.01 * k, ["wheel"], [0.1 * k]) for k in range(5)]
    bag = _joint_state_bag(tmp_path / "bag", rows)
    assert main(["fit", str(bag), "--free", "damping", "--topic", "/car/joint_states"]) == 2
    err = capsys.readouterr().err
    assert "no topic '/car/joint_states'" in err and "/joint_states" in err and len(err.strip().splitlines()) == 1
    assert main(["fit", str(bag), "--free", "damping", "--joint", "front"]) == 2
    err = capsys.readouterr().err
    assert "no joint 'front'" in err and "wheel" in err and len(err.strip().splitlines()) == 1


def test_bag_stamps_must_increase(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rows = [(0.0, ["wheel"], [0.0]), (0.02, ["wheel"], [0.1]), (0.01, ["wheel"], [0.2])]
    bag = _joint_state_bag(tmp_path / "bag", rows)
    assert main(["fit", str(bag), "--free", "damping"]) == 2
    assert "strictly increasing" in capsys.readouterr().err
