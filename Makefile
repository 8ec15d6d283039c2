# The two commands of the README are `make run` and `make test`; both build what they need.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
DEPS_STAMP := $(VENV)/.deps-installed
# DDS stays on loopback (README.md; lce_car_ros/nodes/_dds.py sets the same default for every entry point).
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export AMENT_PREFIX_PATH := $(abspath $(VENV))$(if $(AMENT_PREFIX_PATH),:$(AMENT_PREFIX_PATH))

.PHONY: run test install lint typecheck bench clean

$(DEPS_STAMP): requirements.lock
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check --no-input -r requirements.lock
	touch $@

# The ROS interface packages under interfaces/ (tf2_msgs, simulation_interfaces), built with the
# system's cmake and compiler into $(VENV); a stamp per package skips an unchanged one
# (docs/development.md, "ROS interfaces").
# A plain (non-editable) install: it alone puts the ament index marker and the node
# executables under $(VENV)/lib/lce_car_ros, where `ros2 run` looks.
install: $(DEPS_STAMP)
	$(PY) scripts/build_interfaces.py
	$(PY) -m pip install --quiet --disable-pip-version-check --no-input --no-deps --no-build-isolation --force-reinstall .
	$(PY) scripts/build_kernels.py

run: install
	$(VENV)/bin/lce-car sim

test: install
	bash scripts/check.sh

bench: install
	$(PY) benchmarks/bench_rk4.py

clean:
	rm -rf build *.egg-info $(VENV)
