"""launch/twin.launch.py, read with ``ast`` (``launch`` is not installable here): what it names exists."""

from __future__ import annotations

import ast
import os
from glob import glob
from pathlib import Path

import pytest
import yaml

from lce_car_ros.core.schema import Node, Parameters
from test.conftest import REPO

LAUNCH = REPO / "launch" / "twin.launch.py"
PACKAGE = "lce_car_ros"


@pytest.fixture(scope="module")
def tree() -> ast.Module:
    return ast.parse(LAUNCH.read_text(encoding="utf-8"))


def _constants(module: ast.Module) -> dict[str, object]:
    """Module-level ``NAME = <literal>`` assignments."""
    out: dict[str, object] = {}
    for node in module.body:
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
            try:
                out[node.targets[0].id] = ast.literal_eval(node.value)
            except ValueError:
                continue
    return out


def _value(node: ast.expr, constants: dict[str, object]) -> object:
    if isinstance(node, ast.Name) and node.id in constants:
        return constants[node.id]
    return ast.literal_eval(node)


def _calls(module: ast.Module, name: str) -> list[ast.Call]:
    return [n for n in ast.walk(module) if isinstance(n, ast.Call)
            and (getattr(n.func, "id", None) == name or getattr(n.func, "attr", None) == name)]


def _setup_assignment(name: str) -> object:
    tree = ast.parse((REPO / "setup.py").read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == name for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError(f"{name} not found in setup.py")


def _setup_data_files() -> dict[str, list[str]]:
    """setup.py's ``data_files`` as computed in the repository: {install directory: [source files]}."""
    tree = ast.parse((REPO / "setup.py").read_text(encoding="utf-8"))
    statements = [n for n in tree.body
                  if (isinstance(n, ast.Assign) and getattr(n.targets[0], "id", None) in ("PACKAGE", "data_files"))
                  or (isinstance(n, ast.AugAssign) and getattr(n.target, "id", None) == "data_files")]
    namespace: dict[str, object] = {"glob": glob, "os": os, "sorted": sorted}
    here = Path.cwd()
    os.chdir(REPO)
    try:
        exec(compile(ast.Module(body=statements, type_ignores=[]), "setup.py", "exec"), namespace)
    finally:
        os.chdir(here)
    out: dict[str, list[str]] = {}
    for directory, files in namespace["data_files"]:  # type: ignore[attr-defined]
        out.setdefault(directory, []).extend(files)
    return out


def _started(module: ast.Module) -> dict[str, dict[str, ast.expr]]:
    """{executable: the keyword arguments of its ``Node(...)``}: the twin's nodes are made in one
    comprehension over ``TWIN_NODES`` (``executable=name, name=name``), the recorder by a call of its own."""
    constants = _constants(module)
    out: dict[str, dict[str, ast.expr]] = {}
    for call in _calls(module, "Node"):
        kwargs = {k.arg: k.value for k in call.keywords if k.arg is not None}
        executable = kwargs["executable"]
        if isinstance(executable, ast.Name) and executable.id not in constants:
            comprehension = next(c for c in ast.walk(module) if isinstance(c, ast.ListComp) and c.elt is call)
            (generator,) = comprehension.generators
            assert isinstance(generator.target, ast.Name) and generator.target.id == executable.id
            names = _value(generator.iter, constants)
            assert isinstance(names, tuple)
            assert isinstance(kwargs["name"], ast.Name) and kwargs["name"].id == executable.id  # name = executable
            for name in names:
                out[str(name)] = kwargs
        else:
            name = _value(executable, constants)
            assert _value(kwargs["name"], constants) == name
            out[str(name)] = kwargs
    return out


def test_starts_the_three_nodes_and_the_recorder_by_their_installed_executables(tree: ast.Module) -> None:
    constants = _constants(tree)
    executables = _setup_assignment("NODE_EXECUTABLES")
    assert isinstance(executables, dict)
    started = _started(tree)
    for executable, kwargs in started.items():
        assert _value(kwargs["package"], constants) == PACKAGE
        assert executable in executables, f"{executable} is no executable of setup.py"
    assert sorted(started) == sorted([*(n.value for n in Node), "recorder"])


def _config_name(expr: ast.expr, variables: dict[str, str]) -> str:
    """The launch argument a ``LaunchConfiguration`` variable (or a ``ParameterValue`` of one) names."""
    if isinstance(expr, ast.Call) and getattr(expr.func, "id", None) == "ParameterValue":
        assert any(k.arg == "value_type" and getattr(k.value, "id", None) == "str" for k in expr.keywords)
        expr = expr.args[0]
    assert isinstance(expr, ast.Name), ast.dump(expr)
    return variables[expr.id]


def test_every_node_gets_the_namespace_and_the_twin_the_params_file(tree: ast.Module) -> None:
    declared = {ast.literal_eval(c.args[0]): {k.arg: k.value for k in c.keywords}
                for c in _calls(tree, "DeclareLaunchArgument")}
    assert set(declared) == {"params_file", "namespace", "record", "bag", "respawn"}
    assert ast.literal_eval(declared["respawn"]["default_value"]) == "true"
    default = declared["params_file"]["default_value"]
    assert isinstance(default, ast.Name) and default.id == "default_params"
    assert ast.literal_eval(declared["namespace"]["default_value"]) == ""
    assert ast.literal_eval(declared["record"]["default_value"]) == "false"
    assert ast.literal_eval(declared["bag"]["default_value"]) == ""
    # variable = LaunchConfiguration("argument"), one per declared argument
    variables: dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Call) \
                and getattr(node.value.func, "id", None) == "LaunchConfiguration":
            variables[node.targets[0].id] = ast.literal_eval(node.value.args[0])  # type: ignore[attr-defined]
    assert sorted(variables.values()) == sorted(declared)
    started = _started(tree)
    for executable, kwargs in started.items():
        assert _config_name(kwargs["namespace"], variables) == "namespace", executable
        params = kwargs["parameters"]
        assert isinstance(params, ast.List) and len(params.elts) == 1
        if executable == "recorder":
            (item,) = params.elts
            assert isinstance(item, ast.Dict) and [ast.literal_eval(k) for k in item.keys if k] == ["bag"]
            assert _config_name(item.values[0], variables) == "bag"
            condition = kwargs["condition"]
            assert isinstance(condition, ast.Call) and getattr(condition.func, "id", None) == "IfCondition"
            assert _config_name(condition.args[0], variables) == "record"
            assert "respawn" not in kwargs
        else:
            assert _config_name(params.elts[0], variables) == "params_file", executable
            assert "condition" not in kwargs
            # a twin node that died rejoins from a snapshot (issue 20 item 9), as sim --processes respawns it
            assert _config_name(kwargs["respawn"], variables) == "respawn", executable
            constants = _constants(tree)
            assert _value(kwargs["respawn_max_retries"], constants) == 3
            assert float(_value(kwargs["respawn_delay"], constants)) > 0


def test_the_default_params_file_is_installed_and_holds_only_known_parameters(tree: ast.Module) -> None:
    constants = _constants(tree)
    (join,) = [c for c in _calls(tree, "join") if getattr(c.args[0], "func", None) is not None]
    share = join.args[0]
    assert isinstance(share, ast.Call) and getattr(share.func, "id", None) == "get_package_share_directory"
    assert _value(share.args[0], constants) == PACKAGE
    relative = "/".join(str(_value(a, constants)) for a in join.args[1:])
    assert relative == "config/default.yaml"
    installed = _setup_data_files()
    assert relative in installed[f"share/{PACKAGE}/config"]
    sections = yaml.safe_load((REPO / relative).read_text(encoding="utf-8"))
    assert set(sections) == {"/**"}
    names = set(sections["/**"]["ros__parameters"])
    assert names and names <= set(Parameters.SPECS), names - set(Parameters.SPECS)


def test_the_launch_file_is_installed_where_ros2_launch_looks() -> None:
    assert "launch/twin.launch.py" in _setup_data_files()[f"share/{PACKAGE}/launch"]


# ---------------------------------------------------------------------------------------------
# The executables under the arguments launch_ros builds. `launch` is not installable here, so
# each node is started as launch_ros 0.26 starts it for `Node(name=NAME, namespace=NS,
# parameters=[FILE])`: `EXE --ros-args -r __node:=NAME [-r __ns:=/NS] --params-file FILE`
# (a dict of parameters becomes a temporary file keyed by the node's full name).

def launch_arguments(name: str, namespace: str, params_file: Path) -> list[str]:
    out = ["--ros-args", "-r", f"__node:={name}"]
    if namespace:
        out += ["-r", f"__ns:={namespace}"]
    return [*out, "--params-file", str(params_file)]


def _executable(name: str) -> list[str]:
    import sys

    target = _setup_assignment("NODE_EXECUTABLES")[name]  # type: ignore[index]
    module, function = str(target).split(":")
    return [sys.executable, "-c", f"import sys; from {module} import {function}; sys.exit({function}())"]


CONTROL_SERVICES = frozenset((
    "get_simulator_features", "get_simulation_state", "set_simulation_state", "reset_simulation",
    "step_simulation", "simulate_steps/_action/send_goal", "simulate_steps/_action/cancel_goal",
    "simulate_steps/_action/get_result", "get_entities", "get_entity_info", "get_entity_state",
    "set_entity_state", "get_entities_states"))


def _graph(node: object, namespace: str, seconds: float) -> tuple[list[tuple[str, str]], set[str]]:
    import time

    want = {"light_source", "lce_engine", "vehicle_odometry", "sim_control", "recorder"}
    end = time.monotonic() + seconds
    while True:
        names = [(n, ns) for n, ns in node.get_node_names_and_namespaces()  # type: ignore[attr-defined]
                 if ns == (namespace or "/") and n != "launch_probe"]
        services = {s for s, _ in node.get_service_names_and_types()}  # type: ignore[attr-defined]
        control = {s.removeprefix(f"{namespace}/sim_control/") for s in services
                   if s.startswith(f"{namespace}/sim_control/")}
        if ({n for n, _ in names} >= want and control >= CONTROL_SERVICES) or time.monotonic() > end:
            time.sleep(1.0)  # a second copy of a name would come with the first
            names = [(n, ns) for n, ns in node.get_node_names_and_namespaces()  # type: ignore[attr-defined]
                     if ns == (namespace or "/") and n != "launch_probe"]
            return names, {s for s, _ in node.get_service_names_and_types()}  # type: ignore[attr-defined]
        time.sleep(0.2)


@pytest.mark.ros
@pytest.mark.parametrize("namespace", ["", "/car1"], ids=["no-namespace", "namespace"])
def test_under_launch_ros_arguments_names_are_unique_and_the_services_sit_under_sim_control(
        ros_domain: int, tmp_path: Path, namespace: str) -> None:
    import signal
    import subprocess

    import rclpy
    from rcl_interfaces.srv import GetParameters
    from rclpy.executors import SingleThreadedExecutor

    pytest.importorskip("simulation_interfaces")
    from simulation_interfaces.msg import Result, SimulationState
    from simulation_interfaces.srv import GetSimulationState

    bag = tmp_path / "bag"
    recorder_params = tmp_path / "recorder.yaml"
    recorder_params.write_text(yaml.safe_dump({f"{namespace}/recorder": {"ros__parameters": {"bag": str(bag)}}}))
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    procs = []
    for name in ("light_source", "lce_engine", "vehicle_odometry", "recorder"):
        params = recorder_params if name == "recorder" else REPO / "config" / "default.yaml"
        procs.append(subprocess.Popen([*_executable(name), *launch_arguments(name, namespace, params)], env=env,
                                      stdout=subprocess.DEVNULL, stderr=(tmp_path / f"{name}.err").open("w")))
    context = rclpy.context.Context()
    rclpy.init(context=context)
    probe = rclpy.create_node("launch_probe", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    try:
        names, services = _graph(probe, namespace, 90.0)
        assert sorted(names) == sorted((n, namespace or "/") for n in (
            "light_source", "lce_engine", "vehicle_odometry", "sim_control", "recorder")), names
        control = {s for s in services if "simulat" in s or "entit" in s}
        assert control == {f"{namespace}/sim_control/{s}" for s in CONTROL_SERVICES}, control
        client = probe.create_client(GetSimulationState, f"{namespace}/sim_control/get_simulation_state")
        assert client.wait_for_service(timeout_sec=30.0)
        future = client.call_async(GetSimulationState.Request())
        executor.spin_until_future_complete(future, timeout_sec=30.0)
        answer = future.result()
        assert answer is not None and answer.result.result == Result.RESULT_OK
        assert answer.state.state in (SimulationState.STATE_PLAYING, SimulationState.STATE_PAUSED)
        # `ros2 param get /vehicle_odometry paused`: always the one node that has it
        params = probe.create_client(GetParameters, f"{namespace}/vehicle_odometry/get_parameters")
        assert params.wait_for_service(timeout_sec=30.0)
        for _ in range(10):
            future = params.call_async(GetParameters.Request(names=["paused"]))
            executor.spin_until_future_complete(future, timeout_sec=30.0)
            got = future.result()
            assert got is not None and [v.type for v in got.values] == [1]  # PARAMETER_BOOL
    finally:
        executor.shutdown()
        probe.destroy_node()
        rclpy.try_shutdown(context=context)
        for proc in procs:
            proc.send_signal(signal.SIGINT)
        codes = []
        for proc in procs:
            try:
                codes.append(proc.wait(timeout=60))
            except subprocess.TimeoutExpired:
                proc.kill()
                codes.append(proc.wait())
    errors = {p.name: p.read_text()[-1500:] for p in tmp_path.glob("*.err")}
    assert codes == [0, 0, 0, 0], errors
    assert not any("already registered" in text for text in errors.values()), errors
    assert (bag / "metadata.yaml").is_file(), errors
