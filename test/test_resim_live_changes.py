"""``resim --controller`` on logs with live parameter changes: exactly the changes the
controller applied, or a loud refusal.

The logs are written here the way a controller run writes them: the closed loop of
``config/fig3.yaml`` stepped with the core pieces (true plant, true actuator,
:class:`ControlStep`), the changes applied as the node applies them (a set to the value
a parameter already has is published in ``/parameter_events`` but changes nothing; an
invalid set is rejected and not published; an accepted one retunes the law from the
next step on and the diagnostics rows count it).  The expectation is that closed loop:
its v must come back at difference 0.  A real recorded run (bring-up, recorder, live
sets through rclpy) is the last test.
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest
from helpers import copy_layout

from hyst_vsc_ros import experiment, topics
from hyst_vsc_ros.commands import resim
from hyst_vsc_ros.core.control_step import DIAG_FIELDS, ControlStep
from hyst_vsc_ros.core.plants import make_zoh
from hyst_vsc_ros.io.bag import BagWriter
from hyst_vsc_ros.io.runlog import CONFIG_RECORD, diag_layout
from hyst_vsc_ros.offline import Run

REPO = Path(__file__).resolve().parents[1]
FIG3 = REPO / "config" / "fig3.yaml"
EVENTS = "rcl_interfaces/msg/ParameterEvent"
_TYPE = {bool: (1, "bool_value"), int: (2, "integer_value"), float: (3, "double_value"),
         str: (4, "string_value")}


def _value(value):
    kind, attr = _TYPE[type(value)]
    out = {"type": kind, "bool_value": False, "integer_value": 0, "double_value": 0.0,
           "string_value": "", "byte_array_value": [], "bool_array_value": [],
           "integer_array_value": [], "double_array_value": [], "string_array_value": []}
    out[attr] = value
    return out


def _event(node: str, changes: dict, t_ns: int) -> dict:
    return {"stamp": {"sec": t_ns // 1_000_000_000, "nanosec": t_ns % 1_000_000_000},
            "node": node, "new_parameters": [], "deleted_parameters": [],
            "changed_parameters": [{"name": k, "value": _value(v)} for k, v in changes.items()]}


def controller_log(path: Path, sets: dict[int, list[dict]], steps: int,
                   drop_event: int | None = None) -> dict:
    """Write the log of a controller run with the live ``sets`` (step → requests made
    before that step) and return what the controller did: ``v`` per step, ``retunes``
    (steps), ``noops`` and ``rejected`` counts.

    A request is applied as the node applies it: rejected (not published) when the
    candidate parameters fail ``experiment.check``; published; a retune when a value
    changes and the change is not ``stale_periods`` alone.
    """
    run = Run.from_file(FIG3)
    objs = run.build()
    actuator = objs["actuator"]
    p = dict(run.params["controller"])
    step = ControlStep(objs["law"], float(actuator.state[0]))
    advance = make_zoh(objs["plant"], run.control_period, run.dt)
    x = tuple(float(a) for a in objs["x0"])
    did = {"v": [], "retunes": [], "noops": 0, "rejected": 0, "published": 0}
    period_ns = round(run.control_period * 1e9)
    with BagWriter(path) as bag:
        bag.add_topic("/controller/diagnostics", topics.TYPES[topics.CONTROLLER_DIAGNOSTICS])
        bag.add_topic("/parameter_events", EVENTS)
        bag.add_metadata(CONFIG_RECORD, {"kind": "ros", "config": json.dumps(
            run.effective_config(), default=str)})
        for k in range(steps):
            t_ns = k * period_ns
            for request in sets.get(k, []):
                try:
                    experiment.check({**p, **request}, "controller")
                except experiment.ConfigError:
                    did["rejected"] += 1  # the node answers with the reason; no event
                    continue
                if did["published"] != drop_event:
                    bag.write_msg("/parameter_events", _event("/controller", request,
                                                              t_ns - period_ns // 2),
                                  t_ns - period_ns // 2)
                did["published"] += 1
                changed = {n: v for n, v in request.items() if p[n] != v}
                if not changed:
                    did["noops"] += 1
                    continue
                p.update(changed)
                if set(changed) != {"stale_periods"}:
                    step.retune(experiment.make_law(p), changed)
                    did["retunes"].append(k)
            out = step.update(np.array(x))
            bag.write_msg("/controller/diagnostics",
                          {"layout": diag_layout(DIAG_FIELDS), "data": out.row()}, t_ns)
            u = actuator.step(out.v)
            did["v"].append(out.v)
            x = advance(x, u)
    did["v"] = np.array(did["v"])
    return did


def _resim(log: Path, out: Path, capsys, *extra: str) -> tuple[int, dict, str]:
    code = resim.main([str(log), "--controller", "--out", str(out), *extra])
    err = capsys.readouterr().err
    doc = json.loads((out / "resim.json").read_text()) if (out / "resim.json").exists() else {}
    return code, doc.get("controller", {}), err


def test_a_no_op_set_then_a_real_change_reproduces_exactly(tmp_path, capsys):
    steps = 1001
    did = controller_log(tmp_path / "log", {300: [{"law": "theorem"}],
                                            600: [{"lambda": 5.0}]}, steps)
    assert did["retunes"] == [600] and did["noops"] == 1
    plain = Run.from_file(FIG3).simulate(duration=1.0)  # no change at all
    assert np.array_equal(plain.v[:600], did["v"][:600])
    assert np.abs(plain.v[600:] - did["v"][600:]).max() > 1e-3  # the change matters

    code, result, err = _resim(tmp_path / "log", tmp_path / "out", capsys)
    assert code == 0, err
    v = result["comparisons"]["v"]
    assert v["steps"] == steps and v["differing_steps"] == 0 and v["max_abs_diff"] == 0
    assert result["comparisons"]["retunes"]["differing_steps"] == 0
    assert result["live_changes"] == {"retunes": 1, "other": 0, "no-op": 1, "edited": 0}
    assert "1 no-op set(s)" in err


def test_a_burst_of_200_mixed_live_changes_reproduces_exactly(tmp_path, capsys):
    rng = np.random.default_rng(16)
    steps, current = 2001, {"lambda": 7.0, "epsilon": 0.05, "x_ref": 0.0, "law": "theorem",
                            "stale_periods": 20}
    sets: dict[int, list[dict]] = {}
    kinds = {"valid": 0, "invalid": 0, "noop": 0}
    for k in sorted(rng.integers(50, steps - 50, 200)):
        kind = rng.choice(["valid", "invalid", "noop"])
        name = str(rng.choice(list(current)))
        if kind == "noop":
            request = {name: current[name]}
        elif kind == "invalid":
            request = {"lambda": -1.0} if name != "epsilon" else {"epsilon": -0.1}
        else:
            request = {"lambda": float(rng.uniform(3, 9)), "epsilon": float(rng.uniform(0, .1)),
                       "x_ref": float(rng.uniform(-.2, .2)), "law": str(rng.choice(
                           ["theorem", "lemma"])), "stale_periods": int(rng.integers(5, 40))
                       }[name]
            request = {name: request}
            if rng.random() < 0.2:  # an atomic set: one real change with a no-op
                other = next(n for n in current if n != name)
                request[other] = current[other]
        kinds[kind] += 1
        sets.setdefault(int(k), []).append(request)
        if kind == "valid":
            current.update(request)
    assert sum(kinds.values()) == 200 and min(kinds.values()) > 40
    did = controller_log(tmp_path / "log", sets, steps)
    assert did["rejected"] == kinds["invalid"] and did["noops"] >= kinds["noop"]

    code, result, err = _resim(tmp_path / "log", tmp_path / "out", capsys)
    assert code == 0, err
    assert result["comparisons"]["v"]["differing_steps"] == 0
    assert result["comparisons"]["retunes"]["differing_steps"] == 0
    assert result["live_changes"]["retunes"] == len(did["retunes"])
    assert result["live_changes"]["no-op"] == did["noops"]


def test_a_retune_missing_from_the_events_is_not_reproduced_and_says_so(tmp_path, capsys):
    did = controller_log(tmp_path / "log", {200: [{"lambda": 5.0}], 400: [{"x_ref": 0.1}]},
                         601, drop_event=0)  # the recorder lost the lambda event
    assert did["retunes"] == [200, 400]
    code, result, err = _resim(tmp_path / "log", tmp_path / "out", capsys)
    assert code == 1, err
    assert "the recorded run is not reproduced" in err
    assert "retunes counted differ" in err and "controller counted 2 retune(s)" in err
    assert result["comparisons"]["retunes"]["differing_steps"] > 0


@pytest.mark.parametrize("tolerance", ["nan", "inf", "-1", "-inf", "x"])
def test_a_tolerance_must_be_finite_and_non_negative(tmp_path, capsys, tolerance):
    with pytest.raises(SystemExit) as done:
        resim.main([str(tmp_path / "log"), "--controller", "--check",
                    "--tolerance", tolerance])
    assert done.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--tolerance" in err


def test_an_edit_that_changes_v_fails_only_beyond_the_tolerance(tmp_path, capsys):
    controller_log(tmp_path / "log", {}, 301)
    code, result, _ = _resim(tmp_path / "log", tmp_path / "a", capsys, "--set", "lambda=6")
    assert code == 0  # a what-if: the difference is the answer, not a failure
    worst = result["comparisons"]["v"]["max_abs_diff"]
    assert worst > 0
    code, *_ = _resim(tmp_path / "log", tmp_path / "b", capsys, "--set", "lambda=6",
                      "--check", "--tolerance", repr(worst * 1.01))
    assert code == 0
    code, _, err = _resim(tmp_path / "log", tmp_path / "c", capsys, "--set", "lambda=6",
                          "--check", "--tolerance", repr(worst * 0.99))
    assert code == 1 and "check failed" in err


# ---------------------------------------------------------------------- a real run
@pytest.mark.ros
@pytest.mark.slow
def test_a_recorded_run_with_live_changes_reproduces_exactly(tmp_path, capsys):
    from rclpy.parameter import Parameter
    from ros_helpers import DOMAIN_ID, PY, ROOT, Probe, lockstep_config, ros_env, stderr_at_exit
    from rosgraph_msgs.msg import Clock

    bag, logs = tmp_path / "bag", tmp_path / "logs"
    # open-ended, stopped by Ctrl-C once every change was answered: in a run of fixed
    # length the 202 round trips had to fit in its simulated seconds, which a loaded
    # machine (slower service calls, not a slower plant) need not do
    proc = subprocess.Popen([PY, "-m", "hyst_vsc_ros.cli", "bringup",
                             str(lockstep_config(tmp_path)), "--duration", "0",
                             "--record", str(bag), "--log-dir", str(logs),
                             "--domain-id", str(DOMAIN_ID)],
                            env=ros_env(), cwd=ROOT, stderr=subprocess.PIPE, text=True)
    rng = np.random.default_rng(20)
    answers: list[tuple[str, bool]] = []
    probe = Probe("/", name="resim_live_probe", fresh=True)
    try:
        clock = probe.subscribe(Clock, "/clock")
        log = logs / "controller.log"
        client = probe.param_client("controller",
                                    lambda: log.read_text() if log.exists() else "")
        assert probe.spin_until(lambda: clock and clock[-1][1].clock.sec >= 1, 120)
        requests = [("noop", Parameter("law", value="theorem")),
                    ("valid", Parameter("lambda", value=5.0))]
        for _ in range(200):
            kind = str(rng.choice(["valid", "invalid", "noop"]))
            if kind == "valid":
                requests.append((kind, Parameter("x_ref", value=float(rng.uniform(-.2, .2)))))
            elif kind == "invalid":
                requests.append((kind, Parameter("lambda", value=-1.0)))
            else:
                requests.append((kind, Parameter("law", value="theorem")))
        for kind, prm in requests:
            result = probe.call(client.set_parameters([prm]), timeout=30)
            answers.append((kind, result.results[0].successful))
            if proc.poll() is not None:
                break
    finally:
        probe.close()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    err = stderr_at_exit(proc, 120)
    assert proc.returncode == 0, err
    assert len(answers) == len(requests), f"bringup ended before every change was made: {err}"
    assert all(ok == (kind != "invalid") for kind, ok in answers), answers
    text = (logs / "controller.log").read_text()
    retuned = re.findall(r"retuned at step (\d+)", text)
    assert "lambda=5.0" in text and len(retuned) >= 2

    code = resim.main([str(bag), "--controller", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 0, err
    result = json.loads((tmp_path / "out" / "resim.json").read_text())["controller"]
    assert result["comparisons"]["v"]["differing_steps"] == 0, result["comparisons"]
    assert result["comparisons"]["retunes"]["differing_steps"] == 0
    assert result["live_changes"]["retunes"] == len(retuned)
    assert result["live_changes"]["no-op"] >= sum(k == "noop" for k, _ in answers)


def test_a_log_that_misses_the_first_steps_names_the_reason(tmp_path, capsys):
    """The first 100 diagnostics rows removed (a recording that started late) and 10 in
    the middle (rows the recorder lost): the
    warning says that the law is re-simulated from its initial state; whether v then
    differs is what the exit code says."""
    from hyst_vsc_ros.io.bag import open_bag

    full = tmp_path / "full"
    controller_log(full, {}, 601)
    reader = open_bag(full)
    late = tmp_path / "late"
    with BagWriter(late) as bag:
        copy_layout(reader, bag)
        for k, item in enumerate(reader.messages(["/controller/diagnostics"], raw=True)):
            if k >= 100 and not 300 <= k < 310:  # late, and 10 rows lost on the way
                bag.write(item.topic, bytes(item.message), item.log_time_ns,
                          item.publish_time_ns)
    code, result, err = _resim(late, tmp_path / "out", capsys)
    assert "the log starts at the controller's step 100" in err
    assert "10 control step(s) missing from the log in 1 gap(s) (the first after step 299)" \
        in err
    differs = result["comparisons"]["v"]["differing_steps"] > 0
    assert code == (1 if differs else 0)
    assert ("the recorded run is not reproduced" in err) == differs
