"""Pairing of commands and actuator states: any offset between the topics, or a loud failure.

The logs are an offline run of ``config/fig3.yaml`` rewritten as a recorder would have
written them when it matched the two publishers seconds apart: the first seconds of
one topic missing, the actuator's states logged a little after the commands.  The
expectation is the simulation itself: every paired u must be exactly the simulated u
of that control step, and a log whose u cannot be paired must not report any u.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from helpers import copy_layout
from matplotlib.image import imread

from hyst_vsc_ros.cli import main as cli
from hyst_vsc_ros.commands import report as report_cmd
from hyst_vsc_ros.core.hysteresis import ExtendedHysteresis, HysteresisParams
from hyst_vsc_ros.core.metrics import control_effort
from hyst_vsc_ros.io.bag import BagWriter, open_bag
from hyst_vsc_ros.io.pairing import pair_commands
from hyst_vsc_ros.io.runlog import load_run
from hyst_vsc_ros.offline import Run

FIG3 = Path(__file__).resolve().parent.parent / "config" / "fig3.yaml"
DURATION = 4.0
DIAG, STATE = "/controller/diagnostics", "/actuator/state"


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    """(offline log directory, its SimResult)."""
    out = tmp_path_factory.mktemp("pairing") / "run"
    assert cli(["simulate", str(FIG3), "--out", str(out), "--duration", str(DURATION),
                "--no-report"]) == 0
    return out / "log", Run.from_file(FIG3).simulate(DURATION)


def recorded(src: Path, dst: Path, *, diag_from: float = 0.0, state_from: float = 0.0,
             lag_ns: int = 300_000, drop_state=None, states_of: Path | None = None,
             late_steps: tuple[float, ...] = (), drop_rows=None) -> Path:
    """Copy ``src`` as a late-matching recorder would have logged it.

    ``diag_from`` / ``state_from``: seconds of the run before the recorder got the first
    diagnostics / actuator state; ``lag_ns``: how much later each state is logged than
    the command it answered; ``drop_state(k)``: lose state k; ``states_of``: take the
    actuator states from another log (a pairing that cannot be made); ``late_steps``:
    times of the states the plant got no answer for (its ``/plant/diagnostics`` rows);
    ``drop_rows(k)``: lose diagnostics row k (and nothing else).
    """
    reader = open_bag(src)
    other = list(open_bag(states_of).messages([STATE], raw=True)) if states_of else None
    k_state = k_diag = 0
    with BagWriter(dst) as bag:
        copy_layout(reader, bag)
        for item in reader.messages(raw=True):
            t = item.log_time_ns
            raw = bytes(item.message)
            if item.topic == DIAG:
                k, k_diag = k_diag, k_diag + 1
                if t < diag_from * 1e9 or (drop_rows is not None and drop_rows(k)):
                    continue
            if item.topic == STATE:
                k, k_state = k_state, k_state + 1
                if t < state_from * 1e9 or (drop_state is not None and drop_state(k)):
                    continue
                if other is not None:
                    raw = bytes(other[k].message)
                t += lag_ns
            bag.write(item.topic, raw, t, t)
        if late_steps:
            bag.add_topic("/plant/diagnostics", "std_msgs/msg/Float64MultiArray")
            for n, t_state in enumerate(late_steps, start=1):
                bag.write_msg("/plant/diagnostics", {"data": [t_state, float(n), 0.0]},
                              round(t_state * 1e9) + 1)
    return dst


def _red_pixels(png: Path) -> int:
    """Pixels of the banner's pure red (no other colour of the figures is (1, 0, 0))."""
    img = imread(png)[..., :3]
    return int(np.sum((img[..., 0] > 0.95) & (img[..., 1] < 0.05) & (img[..., 2] < 0.05)))


def _report(log: Path, out: Path, capsys) -> tuple[int, dict, str]:
    code = cli(["report", str(log), "--out", str(out)])
    err = capsys.readouterr().err
    return code, json.loads((out / "report.json").read_text()), err


# ---------------------------------------------------------------------- pair_commands
def _held_inputs(seed: int, runs: int, longest: int) -> tuple[np.ndarray, np.ndarray]:
    """A command sequence with held values (runs of equal v) and the TRUE actuator's u."""
    rng = np.random.default_rng(seed)
    v = np.repeat(rng.normal(scale=2.0, size=runs), rng.integers(1, longest, size=runs))
    act = ExtendedHysteresis(HysteresisParams.section5(), v0=float(v[0]))
    return v, act.run(v)


def test_any_offset_through_repeated_values_pairs_every_command():
    v, u = _held_inputs(1, 400, 30)
    offset = 2700
    t = np.arange(len(v)) * 1e-3
    cmds = slice(offset, offset + 3000)
    p = pair_commands(v[cmds], t[cmds], v, t + 3e-4)
    assert p.ok and p.method == "content" and p.paired.all()
    np.testing.assert_array_equal(v[p.index], v[cmds])
    # inside a run of equal commands any state of the run answers: u is the same
    np.testing.assert_array_equal(p.take(u), u[cmds])
    assert np.all(np.diff(p.index) > 0)


def test_a_lost_command_row_shifts_the_offset_and_every_other_row_pairs():
    v, u = _held_inputs(2, 300, 8)
    t = np.arange(len(v)) * 1e-3
    keep = np.ones(len(v), dtype=bool)
    keep[[40, 700, 701]] = False  # diagnostics the recorder lost
    p = pair_commands(v[keep], t[keep], v, t + 2e-4)
    assert p.ok and p.paired.all()
    np.testing.assert_array_equal(p.take(u), u[keep])


def test_commands_without_unique_values_are_placed_by_their_stamps():
    t = np.arange(50) * 1e-3
    p = pair_commands(np.zeros(40), t[10:], np.zeros(50), t + 2e-4)
    assert p.ok and p.method == "stamp"
    np.testing.assert_array_equal(p.index, np.arange(10, 50))


def test_a_rejected_command_pairs_with_the_state_that_counted_it():
    v = np.array([0.1, 0.2, np.nan, 0.3])
    t = np.arange(4) * 1e-3
    p = pair_commands(v, t, [0.1, 0.2, 0.2, 0.3], t, rejected=[0, 0, 1, 1])
    assert p.ok and list(p.index) == [0, 1, 2, 3]
    assert not pair_commands(v, t, [0.1, 0.2, 0.2, 0.3], t).ok  # no count: cannot know


def test_matching_values_logged_seconds_apart_are_not_an_answer():
    v = np.linspace(0, 1, 100)
    t = np.arange(100) * 1e-3
    p = pair_commands(v, t, v, t + 5.0)
    assert not p.ok and "lag" in p.reason


# ---------------------------------------------------------------------- report
@pytest.mark.slow
def test_actuator_recorded_seconds_before_the_controller(sim, tmp_path, capsys):
    log, res = sim
    late = recorded(log, tmp_path / "late_diag", diag_from=2.7)
    run = load_run(late)
    k0 = len(res.t) - len(run.t)
    assert k0 == 2700 and run.pairing["ok"] and run.paired.all()
    np.testing.assert_array_equal(run.u, res.u[k0:])
    code, summary, _ = _report(late, tmp_path / "r", capsys)
    assert code == 0 and summary["pairing"]["ok"]
    assert summary["metrics"]["control_effort"] == pytest.approx(
        control_effort(res.t[k0:], res.u[k0:]), rel=1e-12)
    # u is paired; the first 2.7 s of the 4 s run are not in the log: said, not hidden
    assert not summary["complete"]
    assert summary["completeness"]["missing_s"] == pytest.approx(2.7, abs=1e-6)
    assert _red_pixels(tmp_path / "r" / "report.png") > 0


def test_controller_recorded_seconds_before_the_actuator(sim, tmp_path, capsys):
    log, res = sim
    late = recorded(log, tmp_path / "late_state", state_from=3.0)
    run = load_run(late)
    assert run.pairing["ok"] and run.pairing["unpaired_outside"] == 3000
    assert np.isnan(run.u[:3000]).all() and not run.paired[:3000].any()
    np.testing.assert_array_equal(run.u[3000:], res.u[3000:])
    code, summary, err = _report(late, tmp_path / "r", capsys)
    assert code == 0 and "outside the actuator's recording" in err
    m = summary["metrics"]
    assert m["u_span_s"] == pytest.approx([3.0, DURATION])
    assert m["control_effort"] == pytest.approx(control_effort(res.t[3000:], res.u[3000:]),
                                                rel=1e-12)


def test_a_lost_state_inside_the_recording_fails_loudly(sim, tmp_path, capsys):
    log, _ = sim
    holed = recorded(log, tmp_path / "holed", diag_from=1.3, drop_state=lambda k: k == 2500)
    code, summary, err = _report(holed, tmp_path / "r", capsys)
    assert code == 1 and "cannot be paired" in err
    assert summary["pairing"]["ok"] is False and summary["pairing"]["unpaired_inside"] >= 1
    assert all(summary["metrics"][k] is None for k in report_cmd.U_METRICS)
    assert summary["metrics"]["final_error"] is not None  # x is still known
    assert _red_pixels(tmp_path / "r" / "report.png") > 500


@pytest.mark.slow
def test_states_of_another_run_cannot_be_paired(sim, tmp_path, capsys):
    log, _ = sim
    other = tmp_path / "seed7"
    assert cli(["simulate", str(FIG3), "--out", str(other), "--duration", str(DURATION),
                "--set", "seed=7", "--set", "initial.x1=0.5", "--no-report"]) == 0
    mixed = recorded(log, tmp_path / "mixed", diag_from=3.2, states_of=other / "log")
    run = load_run(mixed)
    assert not run.pairing["ok"] and np.isnan(run.u).all()
    code, summary, _ = _report(mixed, tmp_path / "r", capsys)
    assert code == 1 and summary["metrics"]["control_effort"] is None
    assert _red_pixels(tmp_path / "r" / "report.png") > 500
    code = cli(["report", str(mixed), "--compare", str(log), "--out", str(tmp_path / "c")])
    assert code == 1
    cmp_ = json.loads((tmp_path / "c" / "compare.json").read_text())
    assert cmp_["pairing"]["a"]["ok"] is False and cmp_["pairing"]["b"]["ok"] is True
    assert cmp_["metrics"]["control_effort"]["a"] is None
    assert _red_pixels(tmp_path / "c" / "compare.png") > 500


def test_recovered_log_is_named_on_stderr_and_in_the_title(sim, tmp_path, capsys,
                                                           monkeypatch):
    log, _ = sim
    cut = recorded(log, tmp_path / "cut")
    (cut / "metadata.yaml").unlink()
    mcap = next(cut.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    from hyst_vsc_ros.plotting import figures

    titles = []
    original = figures.four_panel
    monkeypatch.setattr(figures, "four_panel",
                        lambda *a, **kw: titles.append(kw["title"]) or original(*a, **kw))
    code, summary, err = _report(cut, tmp_path / "r", capsys)
    assert code == 0 and summary["recovered"] is True
    assert "recovered log" in err
    assert titles and titles[0].startswith("RECOVERED")


def test_late_steps_of_a_sim_run_are_named(sim, tmp_path):
    """A sim run whose plant went on with the held u is not the lockstep run of its
    file: the log says so, and the report prints it; a run without late steps is quiet."""
    src, _ = sim
    quiet = load_run(recorded(src, tmp_path / "on_time"))
    assert not any("late step" in w for w in quiet.warnings)
    late = load_run(recorded(src, tmp_path / "late", late_steps=(0.25, 1.5)))
    (warning,) = [w for w in late.warnings if "late step" in w]
    assert warning.startswith("2 late step(s), first at t = 0.250000 s")
    assert "not the lockstep run of its file" in warning
    summary = report_cmd.report(tmp_path / "late", tmp_path / "rep")
    assert warning in summary["warnings"]
    assert warning in json.loads((tmp_path / "rep" / "report.json").read_text())["warnings"]


def test_control_steps_missing_inside_a_log_are_named(sim, tmp_path):
    """Rows the recorder never got (two gaps: 50 and 10 steps) are counted from the
    rows' own step numbers, and the report says so; a log that merely starts late (the
    recorder matched after the first rows) has no gap inside."""
    src, _ = sim
    late_start = load_run(recorded(src, tmp_path / "late_start", diag_from=0.2))
    assert not any("missing from the log" in w for w in late_start.warnings)
    holes = load_run(recorded(src, tmp_path / "holes",
                              drop_rows=lambda k: 200 <= k < 250 or 700 <= k < 710))
    (warning,) = [w for w in holes.warnings if "missing from the log" in w]
    assert warning.startswith("60 control step(s) missing from the log in 2 gap(s), the "
                              "first after step 199 (t = 0.199000 s)")
    assert "not the whole run" in warning
    summary = report_cmd.report(tmp_path / "holes", tmp_path / "rep")
    assert warning in summary["warnings"]


def test_steps_at_which_the_controller_held_its_command_are_named(tmp_path, capsys):
    """A start beyond the controller's state_bound: every state is rejected and the
    command held, so v is flat and the plot looked like a quiet run; now the count and
    the reason are a warning, in the JSON and in the banner.  A normal run says nothing."""
    out = tmp_path / "held"
    assert cli(["simulate", str(FIG3), "--duration", "0.2", "--out", str(out), "--set",
                "initial.x1=2000", "--set", "state_bound=1000"]) == 0
    err = capsys.readouterr().err
    line = ("HELD: the controller held its last command at 201 of 201 steps (state rejected "
            "(beyond state_bound): 201); the law did not act there")
    assert f"warning: {line}" in err
    doc = json.loads((out / "report.json").read_text())
    assert line in doc["warnings"]
    assert _red_pixels(out / "report.png") > 500
    quiet = tmp_path / "quiet"
    assert cli(["simulate", str(FIG3), "--duration", "0.2", "--out", str(quiet)]) == 0
    assert "HELD" not in capsys.readouterr().err
    assert _red_pixels(quiet / "report.png") == 0
