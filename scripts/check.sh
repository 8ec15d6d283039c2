#!/usr/bin/env bash
# The project's checks: lint, type-check, tests. Run through `make test`.
# DDS stays on loopback with a domain id of its own (conftest gives each ROS test its own).
set -uo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$(( ($$ % 90) + 5 ))}
export PYTHONHASHSEED=0
status=0

echo "== ruff"
"$VENV/bin/ruff" check lce_car_ros test benchmarks setup.py || status=1
echo "== mypy (strict on the core)"
"$VENV/bin/mypy" || status=1
echo "== pytest"
"$VENV/bin/python" -m pytest "$@"
rc=$?
if [ "$rc" -eq 5 ]; then
  echo "pytest collected no tests: that is a failure here" >&2
  rc=1
fi
[ "$rc" -ne 0 ] && status=1
exit "$status"
