#!/usr/bin/env bash
# The Python package's tests: builds `python/` from source into a venv (target/py-venv, made
# once and reused) with pip, as a user installs it, then runs its pytest suite. Any missing
# piece (python3, venv, the build, a test dependency, a map, a fixture) fails the script;
# nothing is skipped. Extra arguments go to pytest.
#
# The first run builds the simulator, the runtime and PyO3 in release (several minutes on two
# cores); later runs reuse python/target and take seconds. PYTHON_TEST_BUILD_ONLY=1 stops
# after the install (CI builds it in the background while other stages run).
set -euo pipefail
cd "$(dirname "$0")/.."

PY=${PYTHON:-python3}
VENV=target/py-venv

command -v "$PY" >/dev/null || { echo "python-test: $PY not found (set PYTHON)" >&2; exit 1; }
command -v cargo >/dev/null || { echo "python-test: cargo not found: the package builds from source" >&2; exit 1; }
if [ ! -x "$VENV/bin/python" ]; then
  echo "python-test: creating $VENV"
  "$PY" -m venv "$VENV"
fi
# The build runs at low priority: it must not starve whatever else the machine is doing.
nice -n 5 "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check \
  ./python pytest gymnasium numpy mcap zstandard
if [ "${PYTHON_TEST_BUILD_ONLY:-0}" = 1 ]; then
  echo "python-test: installed into $VENV (PYTHON_TEST_BUILD_ONLY=1: no tests run)"
  exit 0
fi
exec "$VENV/bin/python" -m pytest python/tests -q -p no:cacheprovider "$@"
