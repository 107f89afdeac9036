#!/usr/bin/env bash
# Install everything (first run) and run the linters and the whole test suite.
# Extra arguments go to pytest, e.g. `bash scripts/test.sh -k hysteresis`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_env.sh test
# DDS discovery stays on loopback; every run gets its own domain: the environment's
# ROS_DOMAIN_ID if set, else test/conftest.py claims one no process here uses.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export MPLBACKEND=Agg
echo "[test] ruff"
.venv/bin/ruff check .
echo "[test] pytest"
set +e
.venv/bin/python -m pytest "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
  # exit 5: no test collected.  With a selection (-k, -m, a path) that is an answer;
  # without one the whole suite collected nothing, which must not pass as a green run
  if [ "$#" -gt 0 ]; then
    echo "[test] pytest collected no tests (exit 5): nothing matched the selection $*"
    exit 0
  fi
  echo "[test] error: pytest collected no tests from the whole suite (exit 5)" >&2
fi
exit "$rc"
