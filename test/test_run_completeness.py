"""A cut-short or degraded run says so: ``report``, ``report --compare`` and ``resim``
compare the span of a log's control steps with its planned duration and read the
recorder's ``hyst_vsc_ros.run_end`` record; they warn on stderr, in the JSON and in a
red banner of the PNG.  The logs are offline runs written here for a known span (2 s of
a 5 s file) or with a run-end record saying how the run ended.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from hyst_vsc_ros.commands import report, resim
from hyst_vsc_ros.io.runlog import RUN_END_RECORD, run_completeness, write_sim_log
from hyst_vsc_ros.offline import Run

REPO = Path(__file__).resolve().parents[1]
FIG3 = REPO / "config" / "fig3.yaml"  # experiment.duration: 5.0


def _red_pixels(png: Path) -> int:
    """Pixels of the banner's pure red (no other colour of the figures is (1, 0, 0))."""
    img = imread(png)[..., :3]
    return int(np.sum((img[..., 0] > 0.95) & (img[..., 1] < 0.05) & (img[..., 2] < 0.05)))


def _run_end(reason: str, planned: str = "5.0", degraded: list[str] | None = None,
             detail: str = "") -> dict:
    return {RUN_END_RECORD: {"reason": reason, "detail": detail,
                             "planned_duration_s": planned,
                             "degraded": json.dumps(degraded or [])}}


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> dict[str, Path]:
    """Offline logs of config/fig3.yaml (5 s planned): whole, 2 s of it, and with
    run-end records."""
    w = tmp_path_factory.mktemp("complete")
    run = Run.from_file(FIG3)
    whole, short = run.simulate(), run.simulate(2.0)
    cfg = run.effective_config()
    out = {
        "whole": write_sim_log(whole, w / "whole", cfg),
        "short": write_sim_log(short, w / "short", cfg),
        "interrupted": write_sim_log(short, w / "interrupted", cfg, metadata=_run_end(
            "interrupted", detail="Ctrl-C at t = 2.0 s")),
        "degraded": write_sim_log(whole, w / "degraded", cfg, metadata=_run_end(
            "completed", degraded=["wall mode: 2.3 % missed periods (> 1 %)"])),
        "open": write_sim_log(short, w / "open", cfg, metadata=_run_end(
            "interrupted", planned="0", detail="Ctrl-C")),
        "killed_whole": write_sim_log(whole, w / "killed", cfg, metadata=_run_end(
            "node_failed", detail="controller exited with -9")),
    }
    return out


def _report(log: Path, out: Path, capsys, *extra: str) -> tuple[int, dict, str]:
    code = report.main([str(log), "--out", str(out), *extra])
    err = capsys.readouterr().err
    name = "compare.json" if "--compare" in extra else "report.json"
    return code, json.loads((out / name).read_text()), err


def test_a_whole_run_is_complete_and_has_no_banner(logs, tmp_path, capsys):
    code, doc, err = _report(logs["whole"], tmp_path, capsys)
    assert code == 0 and doc["complete"] is True
    c = doc["completeness"]
    assert c["planned_duration_s"] == 5.0 and c["span_s"] == pytest.approx(5.0)
    assert c["missing_s"] == pytest.approx(0.0, abs=1e-9)
    assert "INCOMPLETE" not in err and _red_pixels(tmp_path / "report.png") == 0


def test_2_s_of_a_5_s_run_is_reported_incomplete_with_what_is_missing(logs, tmp_path,
                                                                       capsys):
    code, doc, err = _report(logs["short"], tmp_path, capsys)
    assert code == 0  # the data that exists is true; it is not the whole run
    assert doc["complete"] is False
    c = doc["completeness"]
    assert c["span_s"] == pytest.approx(2.0) and c["missing_s"] == pytest.approx(3.0)
    assert c["missing_fraction"] == pytest.approx(0.6)
    assert c["stop_reason"] is None  # an offline log has no run-end record
    line = next(x for x in err.splitlines() if "INCOMPLETE" in x)
    assert "2 s of the 5 s planned" in line and "3 s (60 %) missing" in line
    assert _red_pixels(tmp_path / "report.png") > 0


def test_an_interrupted_run_names_the_reason(logs, tmp_path, capsys):
    code, doc, err = _report(logs["interrupted"], tmp_path, capsys)
    c = doc["completeness"]
    assert code == 0 and not doc["complete"]
    assert c["stop_reason"] == "interrupted" and c["stop_detail"] == "Ctrl-C at t = 2.0 s"
    assert "the run ended: interrupted (Ctrl-C at t = 2.0 s)" in err
    assert "3 s (60 %) missing" in err
    assert _red_pixels(tmp_path / "report.png") > 0


def test_a_failed_node_makes_a_run_incomplete_even_at_full_span(logs, tmp_path, capsys):
    _, doc, err = _report(logs["killed_whole"], tmp_path, capsys)
    assert not doc["complete"] and doc["completeness"]["missing_s"] == pytest.approx(0.0)
    assert "node_failed (controller exited with -9)" in err


def test_an_open_ended_run_is_judged_by_its_stop_reason_only(logs):
    from hyst_vsc_ros.io.bag import open_bag

    reader = open_bag(logs["open"])
    c = run_completeness({}, reader.metadata(), np.linspace(0, 2, 2001))
    assert c["planned_duration_s"] is None and c["missing_s"] is None
    assert c["stop_reason"] == "interrupted" and not c["complete"]
    # without a record, an open-ended configuration has nothing to miss
    cfg = {"params": {"plant": {"experiment.duration": 1e6}}}
    assert run_completeness(cfg, {}, np.linspace(0, 2, 2001))["complete"]


def test_an_unknown_stop_reason_leaves_the_judgement_to_the_span(logs):
    """A recorder started by hand writes reason 'unknown': a whole span is complete, a
    short one is incomplete and says that the reason is unknown."""
    run_end = _run_end("unknown", detail="no bring-up reported how the run ended")
    whole = run_completeness({}, run_end, np.linspace(0, 5, 5001))
    assert whole["complete"] and whole["warnings"] == []
    short = run_completeness({}, run_end, np.linspace(0, 2, 2001))
    assert not short["complete"]
    assert "the run ended: unknown (no bring-up reported" in short["warnings"][0]
    # the top of experiment.duration's range is an open-ended run, also in the record
    assert run_completeness({}, _run_end("completed", planned="1000000.0"),
                            np.linspace(0, 2, 2001))["complete"]


def test_the_degraded_list_is_shown(logs, tmp_path, capsys):
    code, doc, err = _report(logs["degraded"], tmp_path, capsys)
    assert code == 0 and doc["complete"]
    assert doc["completeness"]["degraded"] == ["wall mode: 2.3 % missed periods (> 1 %)"]
    assert "DEGRADED run: wall mode: 2.3 % missed periods (> 1 %)" in err
    assert _red_pixels(tmp_path / "report.png") > 0


def test_compare_warns_for_the_incomplete_side(logs, tmp_path, capsys):
    code, doc, err = _report(logs["whole"], tmp_path, capsys, "--compare",
                             str(logs["short"]))
    assert code == 0 and doc["complete"] == {"a": True, "b": False}
    assert doc["completeness"]["b"]["missing_s"] == pytest.approx(3.0)
    assert any(x.startswith("warning: B: INCOMPLETE") for x in err.splitlines())
    assert not any(x.startswith("warning: A: INCOMPLETE") for x in err.splitlines())
    assert _red_pixels(tmp_path / "compare.png") > 0


@pytest.mark.parametrize("mode", ["--actuator", "--controller"])
def test_resim_of_a_cut_short_log_says_so(logs, tmp_path, capsys, mode):
    code = resim.main([str(logs["interrupted"]), mode, "--out", str(tmp_path), "--plot"])
    err = capsys.readouterr().err
    assert code == 0, err  # what exists is reproduced exactly
    doc = json.loads((tmp_path / "resim.json").read_text())[mode[2:]]
    assert doc["completeness"]["complete"] is False
    assert doc["completeness"]["missing_s"] == pytest.approx(3.0)
    assert "INCOMPLETE run" in err and "interrupted" in err
    assert _red_pixels(tmp_path / f"resim_{mode[2:]}.png") > 0


# ---------------------------------------------------------------------- a real run
@pytest.mark.ros
@pytest.mark.slow
def test_a_recording_stopped_by_ctrl_c_is_reported_incomplete(tmp_path, capsys):
    """bringup --record of the 5 s file, SIGINT (Ctrl-C) once the sim clock passed 1 s:
    the log holds the part before the stop, and report says how much is missing."""
    import signal
    import subprocess

    from ros_helpers import DOMAIN_ID, PY, ROOT, Probe, lockstep_config, ros_env, stderr_at_exit
    from rosgraph_msgs.msg import Clock

    bag = tmp_path / "bag"
    proc = subprocess.Popen([PY, "-m", "hyst_vsc_ros.cli", "bringup",
                             str(lockstep_config(tmp_path)), "--record", str(bag),
                             "--log-dir", str(tmp_path / "logs"),
                             "--domain-id", str(DOMAIN_ID)],
                            env=ros_env(), cwd=ROOT, stderr=subprocess.PIPE, text=True)
    probe = Probe("/", name="cut_short_probe", fresh=True)
    try:
        clock = probe.subscribe(Clock, "/clock")
        assert probe.spin_until(lambda: clock and clock[-1][1].clock.sec >= 1, 120), \
            "the run never reached t = 1 s"
        proc.send_signal(signal.SIGINT)
        stopped_at = clock[-1][1].clock.sec + clock[-1][1].clock.nanosec * 1e-9
    finally:
        probe.close()
        err = stderr_at_exit(proc, 120)
    code, doc, out = _report(bag, tmp_path / "r", capsys)
    assert code == 0, out + err
    c = doc["completeness"]
    assert not doc["complete"] and c["planned_duration_s"] == 5.0
    assert stopped_at - 0.5 < c["span_s"] < 4.9, (c, stopped_at)  # stopped, not finished
    assert c["missing_s"] == pytest.approx(5.0 - c["span_s"])
    if c["stop_reason"] is not None:  # the recorder's run-end record, where it writes one
        assert c["stop_reason"] == "interrupted", c
    assert "INCOMPLETE run" in out and _red_pixels(tmp_path / "r" / "report.png") > 0
