#!/usr/bin/env bash
# The paper's experiment (Fig. 3 config) as three ROS 2 nodes, recorded to MCAP, with plots;
# then the same file offline, and a comparison of the two runs.  The run is in sim mode
# (lockstep on the plant's /clock): the comparison shows no difference at all.
# Usage: bash scripts/demo.sh [PARAMS.yaml] [DURATION_S]
# PARAMS.yaml is taken relative to the directory the script is called from.
set -euo pipefail
if [[ $# -ge 1 ]]; then
    if [[ ! -f $1 ]]; then
        echo "demo.sh: error: $1: no such parameter file" >&2
        exit 2
    fi
    params=$(cd "$(dirname "$1")" && pwd)/$(basename "$1")
fi
duration=${2:-5}
# a run of the demo ends: DURATION_S is a number of seconds > 0 (within experiment.duration's
# range), checked before anything is installed or started
if ! [[ $duration =~ ^([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?$ ]] \
        || ! awk -v d="$duration" 'BEGIN { exit !(d > 0 && d <= 1e6) }'; then
    echo "demo.sh: error: DURATION_S must be a number of seconds > 0 and <= 1e6, got '$duration'" >&2
    exit 2
fi
if [[ $# -gt 2 ]]; then
    echo "demo.sh: error: expected [PARAMS.yaml] [DURATION_S], got $# arguments" >&2
    exit 2
fi
cd "$(dirname "$0")/.."
params=${params:-config/fig3.yaml}
bash scripts/setup_env.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$(( $$ % 90 + 5 ))}
export MPLBACKEND=Agg
out=runs/$(basename "$params" .yaml)-$(date +%Y%m%d-%H%M%S)
mkdir -p "$out"
# a failed step leaves what it wrote, but no empty run directory
trap 'status=$?; if [[ $status -ne 0 ]]; then find "$out" -depth -type d -empty -delete 2>/dev/null || true; rmdir runs 2>/dev/null || true; fi' EXIT
echo "[demo] ROS 2 run (clock sim): plant, actuator, controller + recorder ($duration s) -> $out/ros"
.venv/bin/hyst-vsc bringup "$params" --clock sim --duration "$duration" --record "$out/ros/log"
.venv/bin/hyst-vsc report "$out/ros/log" --out "$out/ros"
echo "[demo] offline run of the same file -> $out/offline"
.venv/bin/hyst-vsc simulate "$params" --duration "$duration" --out "$out/offline"
echo "[demo] comparison ROS vs offline -> $out/compare.png"
.venv/bin/hyst-vsc report "$out/ros/log" --compare "$out/offline/log" --out "$out"
echo
echo "[demo] done. Open:"
echo "  $out/ros/report.png        four panels of the ROS run (Fig. 3 layout)"
echo "  $out/offline/report.png    the same, offline"
echo "  $out/compare.png           both runs overlaid"
echo "  $out/ros/log/              the MCAP bag (ros2 bag info / Foxglove / rosbags)"
echo "Replay it:  .venv/bin/hyst-vsc play $out/ros/log --rate 1.0"
