import pytest

from lce_car_ros.cli.main import main
from lce_car_ros.cli.sim import ros_args_last
from lce_car_ros.nodes._params import as_float_if_exact, ros_parameter


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["sim", "--duration", "5"], ["sim", "--duration", "5"]),
        (["sim", "--duration", "5", "--ros-args", "-p", "x:=1"],
         ["sim", "--duration", "5", "--ros-args", "-p", "x:=1"]),
        (["sim", "--ros-args", "-p", "x:=1", "--", "--duration", "5"],
         ["sim", "--duration", "5", "--ros-args", "-p", "x:=1"]),
        (["sim", "--ros-args", "--", "--no-record"], ["sim", "--no-record", "--ros-args"]),
    ],
)
def test_ros_args_block_moves_to_the_end(argv, expected):
    assert ros_args_last(argv) == expected


def test_exact_integers_become_floats_for_named_controls():
    out = as_float_if_exact([ros_parameter("rtf", 2), ros_parameter("paused", True), ros_parameter("damping", 1)],
                            {"rtf"})
    assert [p.value for p in out] == [2.0, True, 1.0]
    assert isinstance(out[0].value, float) and isinstance(out[2].value, float)
    assert isinstance(as_float_if_exact([ros_parameter("rtf", 2)])[0].value, int)  # not named: untouched


def test_usage_error_has_one_program_prefix(capsys):
    assert main(["simulate", "--bogus"]) == 2
    err = capsys.readouterr().err
    assert err.count("lce-car") == 2  # "lce-car: error: ... (see lce-car simulate --help)"
    assert err.startswith("lce-car: error: unrecognized arguments: --bogus")
