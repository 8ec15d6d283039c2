"""DDS start failures are one line on stderr and exit 2, and stdout stays sim's own (issue 20,
item 7): before, ``ROS_DOMAIN_ID=233`` made Fast DDS exit the process with status 1 and its
"Calculated port number is too high" on stdout (``--json`` output was not JSON), and a bad
profiles file printed parser errors on stdout and ran on with Fast DDS's defaults."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from test.faults.helpers import child_env

pytestmark = pytest.mark.ros


def _sim(tmp_path: Path, env: dict[str, str], *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "lce_car_ros.cli.main", "sim", "--duration", "0.5", "--json", *args],
                          cwd=tmp_path, env=child_env(env), capture_output=True, text=True, timeout=120, check=False)


@pytest.mark.parametrize(("variable", "value", "words"), [
    ("ROS_DOMAIN_ID", "233", "ROS_DOMAIN_ID: got '233'; allowed: an integer from 0 to 232"),
    ("ROS_DOMAIN_ID", "99999", "ROS_DOMAIN_ID: got '99999'"),
    ("ROS_DOMAIN_ID", "one", "ROS_DOMAIN_ID: got 'one'"),
    ("FASTRTPS_DEFAULT_PROFILES_FILE", "BROKEN", "not well-formed XML"),
    ("FASTRTPS_DEFAULT_PROFILES_FILE", "MISSING", "No such file or directory"),
])
def test_a_start_dds_cannot_make_is_one_line_and_exit_2(tmp_path: Path, variable: str, value: str,
                                                        words: str) -> None:
    broken = tmp_path / "broken.xml"
    broken.write_text("<profiles><participant")
    value = {"BROKEN": str(broken), "MISSING": str(tmp_path / "missing.xml")}.get(value, value)
    done = _sim(tmp_path, {variable: value}, "--bag", "b")
    assert done.returncode == 2, (done.returncode, done.stdout[-500:], done.stderr[-500:])
    assert done.stdout == ""
    assert done.stderr.count("\n") == 1 and done.stderr.startswith("lce-car sim: error: ") and words in done.stderr, \
        done.stderr
    if variable != "ROS_DOMAIN_ID":
        assert value in done.stderr
    assert not (tmp_path / "b").exists()  # nothing started, nothing written


def test_fast_dds_log_lines_do_not_reach_stdout(tmp_path: Path) -> None:
    """A well-formed profile with an element Fast DDS rejects: its XMLPARSER errors go to stderr."""
    odd = tmp_path / "odd.xml"
    odd.write_text('<?xml version="1.0"?><dds><profiles><participant profile_name="p" is_default_profile="true">'
                   "<rtps><bogus>1</bogus></rtps></participant></profiles></dds>")
    done = _sim(tmp_path, {"FASTRTPS_DEFAULT_PROFILES_FILE": str(odd)}, "--no-record")
    assert done.returncode == 0, done.stderr[-2000:]
    summary = json.loads(done.stdout)  # nothing but the JSON summary
    assert summary["exchanges"] == 10
    assert "XMLPARSER" in done.stderr  # Fast DDS did complain, on stderr
