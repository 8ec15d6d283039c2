#!/usr/bin/env bash
# The project's checks: lint, type-check, tests. Run through `make test`.
# DDS stays on loopback with a domain id of its own (conftest gives each ROS test its own).
set -uo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$(( ($$ % 90) + 5 ))}
export PYTHONHASHSEED=0
# numba's on-disk cache is invalidated only by a change of the function's own file, not of a
# jitted function it calls from another module (e.g. model.hermite_stop from solvers/rk4.py):
# a stale entry then failed at run time here ("NRT_adapt_ndarray_to_python: 'descr' is NULL").
# One cache directory per content of the core's sources avoids that and is reused while they
# are unchanged.
core_hash=$(find lce_car_ros/core -name '*.py' -print0 | sort -z | xargs -0 cat | sha256sum | cut -c1-16)
export NUMBA_CACHE_DIR=${NUMBA_CACHE_DIR:-.cache/numba/$core_hash}
status=0

echo "== ruff"
"$VENV/bin/ruff" check lce_car_ros test benchmarks setup.py || status=1
echo "== mypy (strict on the core)"
"$VENV/bin/mypy" || status=1
echo "== docs (scripts/check_docs.py: links, sections, options, README's commands)"
"$VENV/bin/python" scripts/check_docs.py --venv "$VENV" || status=1
echo "== pytest"
"$VENV/bin/python" -m pytest "$@"
rc=$?
if [ "$rc" -eq 5 ]; then
  echo "pytest collected no tests: that is a failure here" >&2
  rc=1
fi
[ "$rc" -ne 0 ] && status=1
exit "$status"
