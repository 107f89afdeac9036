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

# Whether the arguments select tests: -k, -m, --deselect, --lf, or a path / node id
# that exists.  Only then may collecting nothing pass (pytest's exit 5).
selects() {
  local arg skip=0
  for arg in "$@"; do
    if [ "$skip" -eq 1 ]; then skip=0; continue; fi
    case "$arg" in
      -k|-m|--deselect|--lf|--last-failed|--sw|--stepwise|-k?*|-m?*|--deselect=*) return 0 ;;
      # options that take a value: the next argument is that value, not a path
      -p|-c|-o|-W|-r|--override-ini|--rootdir|--basetemp|--ignore|--ignore-glob|\
      --confcutdir|--junitxml|--durations|--maxfail|--tb|--log-level|--import-mode|\
      --color|--capture) skip=1 ;;
      -*) ;;
      *) [ -e "${arg%%::*}" ] && return 0 ;;
    esac
  done
  return 1
}

echo "[test] ruff"
.venv/bin/ruff check .
echo "[test] pytest"
set +e
.venv/bin/python -m pytest "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
  # exit 5: no test collected.  For a selection that is an answer (nothing matched it);
  # otherwise the suite collected nothing, which must not pass as a green run
  if selects "$@"; then
    echo "[test] pytest collected no tests (exit 5): nothing matched the selection $*"
    exit 0
  fi
  echo "[test] error: pytest collected no tests (exit 5) and no selection was given" \
       "(arguments: ${*:-none})" >&2
fi
exit "$rc"
