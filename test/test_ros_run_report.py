"""The README's main job end to end: bring-up with recording, then report and compare.

``hyst-vsc bringup config/fig3.yaml --record`` (sim mode, the default) leaves a log
that starts at x0 and ends at t = experiment.duration, step for step the offline run of
the same file: its report gives exactly the offline metrics and the comparison of the
two logs shows no difference at all.  The file is run with ``step_timeout`` raised
(:func:`ros_helpers.lockstep_config`): the lockstep must not hang on wall time.
"""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest
from ros_helpers import DOMAIN_ID, FIG3, PY, ROOT, lockstep_config, ros_env

from hyst_vsc_ros.io.runlog import load_run

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def _cli(*args: str, timeout: float = 180) -> subprocess.CompletedProcess:
    return subprocess.run([PY, "-m", "hyst_vsc_ros.cli", *args], env=ros_env(), cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


def test_recorded_ros_run_reports_exactly_like_the_offline_run(tmp_path):
    ros_log = tmp_path / "ros" / "log"
    done = _cli("bringup", str(lockstep_config(tmp_path)), "--duration", "2",
                "--real-time-factor", "0",
                "--record", str(ros_log), "--domain-id", str(DOMAIN_ID),
                "--log-dir", str(tmp_path / "logs"))
    assert done.returncode == 0, done.stderr[-3000:]
    run = load_run(ros_log)
    off = _cli("simulate", str(FIG3), "--duration", "2", "--out", str(tmp_path / "off"))
    assert off.returncode == 0, off.stderr
    off_run = load_run(tmp_path / "off" / "log")
    assert run.kind == "ros" and off_run.kind == "offline"
    assert run.true_hysteresis() == off_run.true_hysteresis()
    assert len(run.t) == len(off_run.t) == 2001  # t = 0 .. 2 s, every step
    for name in ("t", "x", "v", "u", "s"):
        assert np.array_equal(getattr(run, name), getattr(off_run, name)), name
    rep = _cli("report", str(ros_log), "--out", str(tmp_path / "ros"))
    assert rep.returncode == 0, rep.stderr
    ros_m = json.loads((tmp_path / "ros" / "report.json").read_text())["metrics"]
    off_m = json.loads((tmp_path / "off" / "report.json").read_text())["metrics"]
    assert (tmp_path / "ros" / "report.png").stat().st_size > 10_000
    assert ros_m == off_m
    cmp_ = _cli("report", str(ros_log), "--compare", str(tmp_path / "off" / "log"),
                "--out", str(tmp_path))
    assert cmp_.returncode == 0, cmp_.stderr
    summary = json.loads((tmp_path / "compare.json").read_text())
    assert summary["max_abs_diff_x1"] == 0.0
