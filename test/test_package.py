"""The ament_python layout: what colcon, `ros2 run` and the ament index expect."""

from __future__ import annotations

import ast
import configparser
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

PACKAGE = "lce_car_ros"


def _setup_dict(repo: Path, name: str) -> dict[str, str]:
    tree = ast.parse((repo / "setup.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == name for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError(f"{name} not found in setup.py")


def test_package_xml_is_format_3_ament_python(repo):
    root = ET.parse(repo / "package.xml").getroot()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == PACKAGE
    assert root.find("export/build_type").text == "ament_python"
    deps = {e.text for e in root.findall("exec_depend")}
    for needed in ("rclpy", "std_msgs", "sensor_msgs", "geometry_msgs", "nav_msgs", "rosgraph_msgs",
                   "diagnostic_msgs", "python3-numpy", "python3-scipy"):
        assert needed in deps
    for tag in ("version", "description", "maintainer", "license"):
        assert (root.findtext(tag) or "").strip()


def test_setup_cfg_puts_scripts_under_lib_package(repo):
    cfg = configparser.ConfigParser()
    cfg.read(repo / "setup.cfg")
    assert cfg["develop"]["script_dir"] == f"$base/lib/{PACKAGE}"
    assert cfg["install"]["install_scripts"] == f"$base/lib/{PACKAGE}"
    assert (repo / "resource" / PACKAGE).is_file()


def test_colcon_build_path_declares_every_executable_as_console_script(repo, tmp_path):
    # colcon runs setup.py egg_info/develop/install: every node is a console script there.
    work = tmp_path / "src"
    shutil.copytree(repo, work, ignore=shutil.ignore_patterns(".venv", ".git", "build", "runs", "*.egg-info"))
    subprocess.run([sys.executable, "setup.py", "-q", "egg_info", "--egg-base", str(tmp_path)],
                   cwd=work, check=True, capture_output=True)
    entry_points = (tmp_path / f"{PACKAGE}.egg-info" / "entry_points.txt").read_text()
    for name, target in {**_setup_dict(repo, "NODE_EXECUTABLES"), **_setup_dict(repo, "CLI")}.items():
        assert f"{name} = {target}" in entry_points


def test_installed_prefix_is_what_ros2_run_expects(repo, monkeypatch):
    """Needs `make install` (a plain pip install) into this interpreter's prefix first."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix, get_package_share_directory

    monkeypatch.setenv("AMENT_PREFIX_PATH", sys.prefix)
    try:
        prefix = Path(get_package_prefix(PACKAGE))
    except PackageNotFoundError:
        pytest.fail(f"{PACKAGE} is not in the ament index of {sys.prefix}: run `make install`")
    assert prefix == Path(sys.prefix)
    share = Path(get_package_share_directory(PACKAGE))
    assert (share / "package.xml").read_text() == (repo / "package.xml").read_text()
    assert (share / "config" / "default.yaml").read_text() == (repo / "config" / "default.yaml").read_text()
    lib = prefix / "lib" / PACKAGE
    for name in _setup_dict(repo, "NODE_EXECUTABLES"):
        exe = lib / name
        assert exe.is_file(), exe
        assert os.access(exe, os.X_OK), f"{exe} lost its exec bit"


def test_installed_launcher_runs_with_the_prefix_python(repo, tmp_path):
    # The launcher must find this prefix's Python even when PATH has none.
    exe = Path(sys.prefix) / "lib" / PACKAGE / "sim"
    if not exe.exists():
        pytest.fail("run `make install` first")
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    proc = subprocess.run([str(exe), "--help"], env=env, capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "usage" in proc.stdout.lower()


def test_every_ros_interface_package_the_code_imports_is_an_exec_depend(repo):
    """rosdep installs what package.xml names: each `X.msg`/`X.srv`/`X.action` import of the
    package (tf2_msgs, visualization_msgs, simulation_interfaces, ... ) is an exec_depend."""
    imported = set()
    for path in (repo / PACKAGE).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = [node.module] if isinstance(node, ast.ImportFrom) and node.module else \
                [a.name for a in node.names] if isinstance(node, ast.Import) else []
            for name in names:
                parts = name.split(".")
                if len(parts) >= 2 and parts[1] in ("msg", "srv", "action"):
                    imported.add(parts[0])
    deps = {e.text for e in ET.parse(repo / "package.xml").getroot().findall("exec_depend")}
    assert {"tf2_msgs", "visualization_msgs", "simulation_interfaces"} <= imported
    assert imported <= deps, sorted(imported - deps)
