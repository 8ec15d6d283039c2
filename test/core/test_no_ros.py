import pkgutil
import subprocess
import sys

import lce_car_ros.core


def test_the_core_imports_no_ros():
    modules = [m.name for m in pkgutil.walk_packages(lce_car_ros.core.__path__, "lce_car_ros.core.")]
    assert "lce_car_ros.core.solvers.rk4" in modules
    code = (
        "import importlib, sys\n"
        f"for m in {modules!r}: importlib.import_module(m)\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
        "{'rclpy', 'rosidl_runtime_py', 'std_msgs', 'sensor_msgs', 'rcl_interfaces', 'matplotlib'})\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300)
    assert out.stdout.strip() == ""
