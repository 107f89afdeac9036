#!/usr/bin/env bash
# Create (or update) the project virtualenv .venv and install one set of dependencies:
#   bash scripts/setup_env.sh          the runtime set (requirements.txt): the nodes, every
#                                      hyst-vsc command, scripts/demo.sh
#   bash scripts/setup_env.sh test     the runtime set + the test set (requirements-dev.txt)
# Idempotent: a set already installed from the same files is not installed again.
set -euo pipefail
cd "$(dirname "$0")/.."
set_name=${1:-runtime}
case "$set_name" in
  runtime) req=requirements.txt;
           what="the runtime set (ROS 2 Jazzy wheels, numpy, matplotlib, mcap, rosbags; about 135 packages, about 420 MB installed)" ;;
  test)    req=requirements-dev.txt;
           what="the test set on top of the runtime set (pytest, hypothesis, ruff, colcon, numba, dask, build, twine; about 90 more packages, about 350 MB more)" ;;
  *) echo "[setup] unknown set '$set_name' (runtime or test)" >&2; exit 2 ;;
esac
PY=${PYTHON:-}
if [ -z "$PY" ]; then
  # the ROS 2 Jazzy wheels exist for CPython 3.11 and 3.12
  for cand in python3.11 python3.12 python3; do
    if "$cand" -c 'import sys; sys.exit(sys.version_info[:2] not in ((3, 11), (3, 12)))' \
        >/dev/null 2>&1; then PY=$cand; break; fi
  done
  if [ -z "$PY" ]; then echo "[setup] need Python 3.11 or 3.12 (set PYTHON=...)" >&2; exit 1; fi
fi
if [ ! -x .venv/bin/python ]; then
  echo "[setup] creating .venv with $($PY --version)"
  "$PY" -m venv .venv
fi
stamp=.venv/.hyst_vsc_ros-installed-$set_name
want=$(cat requirements.txt "$req" setup.py | sha256sum | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "[setup] installing $what into .venv (first time only; pip's progress follows)"
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install --progress-bar on -r "$req"
  .venv/bin/python -m pip install -q --no-deps -e .
  echo "$want" > "$stamp"
  echo "[setup] done: .venv has $set_name set"
fi
