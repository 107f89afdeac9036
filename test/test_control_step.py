"""The per-sample policy of core.control_step.ControlStep, without DDS."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hyst_vsc_ros import experiment
from hyst_vsc_ros.core.control_step import DIAG_FIELDS, STATUS_CODES, ControlStep, carry_over
from hyst_vsc_ros.core.laws import SEGMENT_CODES, LawOutput, SlidingModeLaw


class ScriptedLaw:
    """Returns the scripted commands in turn (a value, NaN, or an exception to raise)."""

    def __init__(self, script):
        self.script = list(script)
        self.calls = []
        self.reset_to = None
        self.last_v = math.nan

    def reset(self, v0=0.0):
        self.reset_to = v0

    def compute(self, x):
        self.calls.append(tuple(x))
        item = self.script.pop(0)
        if isinstance(item, Exception):
            raise item
        self.last_v = item
        return LawOutput(v=item, s=0.25, segment="s", theta=0.5, feasible=True, reason="",
                         v_r_max=1.0, v_l_min=-1.0, sigma=-1.0)


def _row(out):
    return dict(zip(DIAG_FIELDS, out.row(), strict=True))


def test_no_state_holds_v0_without_calling_the_law():
    law = ScriptedLaw([])
    step = ControlStep(law, v0=0.3)
    assert law.reset_to == 0.3
    out = step.update(None)
    assert (out.v, out.status, out.stale, law.calls) == (0.3, "no_state", True, [])
    row = _row(out)
    assert row["status"] == STATUS_CODES["no_state"] and row["stale"] == 1.0
    assert row["segment"] == SEGMENT_CODES["hold"] and row["step"] == 0
    assert math.isnan(row["t_state"]) and math.isnan(row["x1"])


def test_fresh_state_runs_the_law_and_becomes_the_safe_command():
    law = ScriptedLaw([1.5])
    step = ControlStep(law, v0=0.0)
    out = step.update((0.1, 0.2), t_state=0.004)
    assert (out.v, out.v_raw, out.status, out.stale) == (1.5, 1.5, "ok", False)
    assert step.v_safe == 1.5 and law.calls == [(0.1, 0.2)]
    row = _row(out)
    assert (row["t_state"], row["x1"], row["x2"], row["v"], row["s"]) == (0.004, 0.1, 0.2,
                                                                          1.5, 0.25)
    assert row["segment"] == SEGMENT_CODES["s"] and row["status"] == 0 and row["step"] == 0


@pytest.mark.parametrize("bad, status", [(math.nan, "nonfinite"), (math.inf, "nonfinite"),
                                         (RuntimeError("boom"), "law_failed")])
def test_a_bad_law_result_holds_the_last_safe_command(bad, status):
    law = ScriptedLaw([2.0, bad, 3.0])
    step = ControlStep(law, v0=0.0)
    assert step.update((0.0, 0.0)).v == 2.0
    held = step.update((0.0, 0.0))
    assert held.v == 2.0 and held.status == status and math.isfinite(held.v)
    assert ("boom" in held.message) == isinstance(bad, Exception)
    assert _row(held)["status"] == STATUS_CODES[status] and _row(held)["step"] == 1
    assert step.update((0.0, 0.0)).v == 3.0


def test_stale_state_is_held_and_the_limit_is_strict():
    law = ScriptedLaw([1.0, 4.0])
    step = ControlStep(law, v0=0.0, stale_limit=0.02)
    assert step.update((0.0, 0.0), age=0.0).v == 1.0
    assert step.update((0.0, 0.0), age=0.02).v == 4.0  # at the limit: still fresh
    out = step.update((0.0, 0.0), age=0.021)
    assert out.status == "stale" and out.v == 4.0 and len(law.calls) == 2


def test_retune_keeps_the_working_point_and_records_the_step():
    """retune == carry_over to a new law: same law state, effective from the next step."""
    p = experiment.defaults("controller")
    a, b = experiment.make_law(p), experiment.make_law(p)
    step_a = ControlStep(a, v0=0.0)
    x = np.array([0.8, -0.3])
    for _ in range(5):
        step_a.update(x)
        b.compute(x)
    p2 = {**p, "lambda": 5.0}
    event = step_a.retune(experiment.make_law(p2), {"lambda": 5.0})
    b2 = experiment.make_law(p2)
    carry_over(b2, b)
    assert event.step == 5 and step_a.retunes == [event]
    assert step_a.law.estimator is a.estimator  # same box: carried over, not rebuilt
    assert step_a.law.last_v == a.last_v
    assert step_a.update(x).v == b2.compute(x).v


def test_retune_with_a_new_box_restarts_the_estimator_at_the_last_command():
    p = experiment.defaults("controller")
    law = experiment.make_law(p)
    step = ControlStep(law, v0=0.0)
    step.update(np.array([0.8, -0.3]))
    new = experiment.make_law({**p, "rho.c_r": 0.2})
    step.retune(new)
    assert isinstance(step.law, SlidingModeLaw) and step.law.estimator is not law.estimator
    assert step.law.estimator.v == pytest.approx(law.last_v)


def test_retune_to_a_law_without_carry_state_resets_it_to_the_last_command():
    law = ScriptedLaw([2.5])
    step = ControlStep(law, v0=0.0)
    step.update((0.0, 0.0))
    other = ScriptedLaw([])
    step.retune(other)
    assert other.reset_to == 2.5


def test_bad_construction_is_rejected():
    with pytest.raises(ValueError):
        ControlStep(ScriptedLaw([]), v0=math.nan)
    with pytest.raises(ValueError):
        ControlStep(ScriptedLaw([]), stale_limit=0.0)


class TwoPhaseLaw(ScriptedLaw):
    """A scripted law with ``decide``/``commit``; every call goes into ``log`` in order."""

    def __init__(self, script, log, fail_commit=False):
        super().__init__(script)
        self.log = log
        self.fail_commit = fail_commit

    def decide(self, x):
        out = self.compute(x)
        self.log.append(("decide", out.v))
        return out

    def commit(self, out):
        self.log.append(("commit", out.v))
        if self.fail_commit:
            raise RuntimeError("estimator broke")


@pytest.mark.parametrize("x, age, script, status", [
    (None, 0.0, [], "no_state"),
    ((0.1, 0.2), 5.0, [], "stale"),
    ((0.1, 0.2), 0.0, [math.nan], "nonfinite"),
    ((0.1, 0.2), 0.0, [ZeroDivisionError("boom")], "law_failed"),
    ((0.1, 0.2), 0.0, [0.75], "ok"),
])
def test_send_gets_the_command_once_and_before_the_commit(x, age, script, status):
    log = []
    step = ControlStep(TwoPhaseLaw(script, log), v0=-0.5, stale_limit=1.0)
    out = step.update(x, 0.0, age, send=lambda v: log.append(("send", v)))
    assert out.status == status
    expected_v = 0.75 if status == "ok" else -0.5
    assert out.v == expected_v
    sends = [e for e in log if e[0] == "send"]
    assert sends == [("send", expected_v)]
    if status == "ok":  # decided, sent, then accounted for, in that order
        assert log == [("decide", 0.75), ("send", 0.75), ("commit", 0.75)]
    else:
        assert ("commit", 0.75) not in log and all(e[0] != "commit" for e in log)


def test_a_commit_that_fails_after_the_send_is_reported_with_the_sent_command():
    log = []
    step = ControlStep(TwoPhaseLaw([0.75, 0.5], log, fail_commit=True), v0=0.0)
    out = step.update((0.1, 0.2), send=lambda v: log.append(("send", v)))
    assert out.status == "law_failed" and out.v == 0.75 and ("send", 0.75) in log
    assert "after its command v=0.75 was sent" in out.message
    assert step.v_safe == 0.75  # it is what the actuator got


def test_sending_early_changes_nothing_in_the_sliding_mode_law():
    """Along a closed loop (fig. 3's file), a step that sends each v before the law's
    commit gives the same rows bit for bit, and its law the same estimator states, as
    one that does not; what was sent is the step's v."""
    from pathlib import Path

    from hyst_vsc_ros.core.plants import make_zoh
    from hyst_vsc_ros.io.yaml_config import load_params_file, node_params

    doc = load_params_file(Path(__file__).resolve().parents[1] / "config" / "fig3.yaml")
    pp, pc, pa = (node_params(doc, n) for n in ("plant", "controller", "actuator"))
    period = 1.0 / float(pp["plant_rate_hz"])
    advance = make_zoh(experiment.true_plant(pp), period, float(pp["integration_step"]))
    actuator = experiment.make_actuator(pa)
    early = ControlStep(experiment.make_law(pc), float(pc["initial.v"]))
    plain = ControlStep(experiment.make_law(pc), float(pc["initial.v"]))
    sent = []
    x = tuple(float(a) for a in experiment.initial_state(pp))
    segments = set()
    for k in range(1500):
        a = early.update(x, k * period, send=sent.append)
        b = plain.update(x, k * period)
        assert np.array(a.row()).tobytes() == np.array(b.row()).tobytes()  # NaNs too
        assert sent[-1] == a.v and len(sent) == k + 1
        assert early.law.estimator.hit_bounds() == plain.law.estimator.hit_bounds()
        segments.add(a.out.segment)
        x = advance(x, actuator.step(a.v))
    assert len(segments) > 1  # the loop moved through more than one branch of the law


def test_a_law_with_commit_but_no_decide_is_called_through_compute():
    class HalfLaw(ScriptedLaw):
        def commit(self, out):  # without decide: not a two-phase law
            raise AssertionError("commit of a one-phase law must not be called")

    step = ControlStep(HalfLaw([0.25]), v0=0.0)
    out = step.update((0.1, 0.2))
    assert out.status == "ok" and out.v == 0.25
