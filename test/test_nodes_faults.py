"""Faults: non-finite inputs, late and stale steps, and clean exits on SIGINT / SIGTERM.

Each node runs as its own process in a namespace of its own; an in-process probe plays
its neighbours (named like them, so the node's start handshake sees its readers),
publishes the faulty inputs and records what the node publishes.  In sim mode the
exchange is lockstep, so the tests step it message by message and compare exactly; the
stale-state tests are about wall time and run the controller on its wall timer.  The
controller's guard against a misbehaving law is tested in-process (the law is replaced).
"""

from __future__ import annotations

import itertools
import math
import signal
import time

import numpy as np
import pytest
from ros_helpers import (
    FIG3,
    START_S,
    DiagRows,
    NodeProcess,
    Probe,
    diag_rows,
    joint_state,
    unique_ns,
)

from hyst_vsc_ros import experiment, topics
from hyst_vsc_ros.core.control_step import STATUS_CODES
from hyst_vsc_ros.core.laws import SEGMENT_CODES
from hyst_vsc_ros.core.plants import integrate_zoh
from hyst_vsc_ros.io.yaml_config import load_params_file, node_params

pytestmark = pytest.mark.ros

NAN, INF = float("nan"), float("inf")


def _file_params(node: str) -> dict:
    return node_params(load_params_file(FIG3), node)


@pytest.fixture
def probe_ns(request):
    """A probe node in a fresh namespace, named after the neighbour it plays
    (``@pytest.mark.parametrize("probe_ns", ["actuator"], indirect=True)``)."""
    ns = unique_ns("flt")
    probe = Probe(ns, name=getattr(request, "param", "probe"))
    yield probe, ns
    probe.close()


def _row(u: float, t_state: float, v: float = 0.0):
    """An ``actuator/state`` row (as the actuator publishes it)."""
    from std_msgs.msg import Float64MultiArray

    return Float64MultiArray(data=[v, u, -1.0, 0.0, t_state])


def _ready(proc: NodeProcess, text: str) -> None:
    assert proc.wait_for_output(text, START_S), proc.output()


# ------------------------------------------------------------------ actuator
@pytest.mark.parametrize("probe_ns", ["plant"], indirect=True)
def test_actuator_ignores_non_finite_v_keeps_state_and_counts(probe_ns, tmp_path):
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64, Float64MultiArray

    probe, ns = probe_ns
    us = probe.subscribe(Float64, "u")
    states = probe.subscribe(Float64MultiArray, "actuator/state")
    v_pub = probe.publisher(Float64, "v")
    clock_pub = probe.publisher(Clock, "/clock")
    proc = NodeProcess("actuator", tmp_path, ns=ns)
    try:
        _ready(proc, "initial state")
        t_sim = Clock()
        t_sim.clock.nanosec = 5_000_000  # sim time 5 ms: the stamp of the rows below

        def announced() -> bool:  # the handshake: the initial state, once connected
            clock_pub.publish(t_sim)
            return bool(states)

        assert probe.spin_until(announced, 30.0), proc.output()
        # the actuator's reader has matched v_pub (its gate); v_pub's side as well, or
        # the first v goes to no reader (VOLATILE)
        assert probe.wait_subscribers(v_pub), proc.output()
        initial = dict(zip(topics.ACTUATOR_STATE_FIELDS, states[0][1].data, strict=True))
        assert math.isnan(initial["t_state"]) and len(states) == 1
        expected = experiment.make_actuator(_file_params("actuator"))  # same TRUE actuator
        assert (initial["v"], initial["u"]) == expected.state
        seq = [1.5, NAN, INF, -INF, 1.5, 0.2, NAN, 0.2]
        for k, v in enumerate(seq, 2):  # one row per input, after the initial one
            v_pub.publish(Float64(data=v))
            assert probe.spin_until(lambda k=k: len(states) >= k, 10.0), proc.output()
        finite = [v for v in seq if math.isfinite(v)]
        assert probe.spin_until(lambda: len(us) >= len(finite), 5.0)
        assert len(us) == len(finite) and len(states) == len(seq) + 1  # no u when rejected
        assert [m.data for _, m in us] == [expected.step(v) for v in finite]  # exactly
        rows = [dict(zip(topics.ACTUATOR_STATE_FIELDS, m.data, strict=True))
                for _, m in states[1:]]
        assert states[1][1].layout.dim[0].label == ",".join(topics.ACTUATOR_STATE_FIELDS)
        assert [r["rejected"] for r in rows] == [0, 1, 2, 3, 3, 3, 4, 4]
        assert all(r["t_state"] == 0.005 for r in rows)  # the sim time of each input
        # the rejected inputs left the state as it was
        assert rows[1]["v"] == rows[2]["v"] == rows[3]["v"] == 1.5
        assert rows[1]["u"] == rows[0]["u"] and rows[4]["u"] == rows[0]["u"]
        assert rows[6]["u"] == rows[5]["u"] == rows[7]["u"]
        assert "ignoring input" in proc.output()
    finally:
        assert proc.stop() == 0, proc.output()


@pytest.mark.parametrize("probe_ns", ["plant"], indirect=True)
def test_actuator_announces_again_to_a_reader_that_comes_before_the_first_v(probe_ns,
                                                                            tmp_path):
    """The announcement is VOLATILE: a reader of ``actuator/state`` that matches after it
    and before the first v (the plant of this run, when the first announcement went to
    another system's plant that was refused and left) gets it again; after the first v,
    a new reader gets no announcement."""
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64, Float64MultiArray

    probe, ns = probe_ns
    states = probe.subscribe(Float64MultiArray, "actuator/state")
    v_pub = probe.publisher(Float64, "v")
    clock_pub = probe.publisher(Clock, "/clock")
    proc = NodeProcess("actuator", tmp_path, ns=ns)
    late = Probe(ns, name="late_reader")
    try:
        _ready(proc, "initial state")

        def announced() -> bool:
            clock_pub.publish(Clock())
            return bool(states)

        assert probe.spin_until(announced, 30.0), proc.output()
        late_states = late.subscribe(Float64MultiArray, "actuator/state")

        def both() -> bool:
            late.spin_for(0.01)
            return bool(late_states)

        assert probe.spin_until(both, 30.0), proc.output()
        row = dict(zip(topics.ACTUATOR_STATE_FIELDS, late_states[0][1].data, strict=True))
        assert math.isnan(row["t_state"])  # the announcement, not an answer
        assert proc.wait_for_output("initial state published again", 10.0), proc.output()
        assert probe.wait_subscribers(v_pub), proc.output()  # both sides of the match
        v_pub.publish(Float64(data=0.5))
        assert probe.spin_until(lambda: not math.isnan(states[-1][1].data[-1]), 10.0), \
            proc.output()  # the answer to v
        # before it, the announcement and the one for the late reader (which this reader
        # gets too): no more, whatever the order in which the node saw the two matches
        assert [math.isnan(m.data[-1]) for _, m in states] == [True, True, False]
        third = Probe(ns, name="third_reader")
        try:
            third_states = third.subscribe(Float64MultiArray, "actuator/state")

            def answered() -> bool:  # a v per try until the new reader has a row
                v_pub.publish(Float64(data=0.5))
                probe.spin_for(0.01)
                third.spin_for(0.01)
                return bool(third_states)

            assert probe.spin_until(answered, 30.0), proc.output()
            assert all(not math.isnan(m.data[-1]) for _, m in third_states)  # answers only
            assert proc.output().count("published again") == 1
        finally:
            third.close()
    finally:
        late.close()
        assert proc.stop() == 0, proc.output()


@pytest.mark.parametrize("executor", ["events", "single"])
@pytest.mark.parametrize("probe_ns", ["plant"], indirect=True)
def test_actuator_stamps_each_answer_with_the_clock_sent_before_its_v(probe_ns, executor,
                                                                      tmp_path):
    """Sim mode: a v that arrives together with the /clock tick sent just before it is
    stamped with that tick, with either executor (the tick is handled first)."""
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64, Float64MultiArray

    probe, ns = probe_ns
    states = probe.subscribe(Float64MultiArray, "actuator/state")
    v_pub = probe.publisher(Float64, "v")
    clock_pub = probe.publisher(Clock, "/clock")
    proc = NodeProcess("actuator", tmp_path, ns=ns, env={"HYST_VSC_EXECUTOR": executor})
    try:
        _ready(proc, "initial state")
        assert probe.spin_until(lambda: (clock_pub.publish(Clock()), bool(states))[1],
                                30.0), proc.output()
        assert probe.wait_subscribers(v_pub), proc.output()  # both sides of the match
        for k in range(1, 31):
            tick = Clock()
            tick.clock.nanosec = k * 1_000_000
            clock_pub.publish(tick)  # the tick, then at once the v that answers it
            v_pub.publish(Float64(data=0.01 * k))
            assert probe.spin_until(lambda k=k: len(states) > k, 10.0), proc.output()
        rows = [dict(zip(topics.ACTUATOR_STATE_FIELDS, m.data, strict=True))
                for _, m in states[1:]]
        assert [round(r["t_state"] * 1e9) for r in rows] == [
            k * 1_000_000 for k in range(1, 31)]
    finally:
        assert proc.stop() == 0, proc.output()


# ------------------------------------------------------------------ plant
def _start_plant(probe, proc, state_pub, js, u0: float = 0.0) -> None:
    """Play the actuator's start announcement until the plant publishes x0."""
    def started() -> bool:
        state_pub.publish(_row(u0, NAN))
        return bool(js)

    assert probe.spin_until(started, 30.0), proc.output()


def _plant_states(probe, proc, js):
    """``state(k)``: the plant's k-th joint state as ((x1, x2), effort), stamped t_k."""
    def state(k: int):
        assert probe.spin_until(lambda: len(js) > k, 10.0), proc.output()
        m = js[k][1]
        assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == k * 1_000_000
        return (m.position[0], m.velocity[0]), m.effort[0]

    return state


def _sim_plant(probe_ns, tmp_path, step_timeout: float):
    """A sim plant at ``real_time_factor`` 0 whose ``actuator/state`` this probe writes:
    (probe, joint states, plant diagnostics, the row publisher, the process, its ZOH
    step, the state reader of :func:`_plant_states`)."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from hyst_vsc_ros.core.plants import make_zoh

    probe, ns = probe_ns
    js = probe.subscribe(JointState, "joint_states")
    pdiag = probe.subscribe(Float64MultiArray, "plant/diagnostics")
    state_pub = probe.publisher(Float64MultiArray, "actuator/state")
    proc = NodeProcess("plant", tmp_path, ns=ns, params={"step_timeout": step_timeout,
                                                         "real_time_factor": 0.0})
    p = _file_params("plant")
    advance = make_zoh(experiment.true_plant(p), 1e-3, p["integration_step"])
    return probe, js, pdiag, state_pub, proc, advance, _plant_states(probe, proc, js)


@pytest.mark.parametrize("probe_ns", ["controller"], indirect=True)
def test_sim_plant_steps_on_the_matching_answer_and_ignores_others(probe_ns, tmp_path):
    """Lockstep: state k+1 = the offline ZOH step from state k with the u whose row is
    stamped t_k; a row with another stamp is ignored, a non-finite u is not applied.
    ``step_timeout`` 60 s (as :func:`ros_helpers.lockstep_config`): this process answers
    each state, and a stall of it on a loaded machine must not be a late step."""
    probe, js, pdiag, state_pub, proc, advance, state = _sim_plant(probe_ns, tmp_path, 60.0)
    try:
        _ready(proc, "initial state")
        _start_plant(probe, proc, state_pub, js)
        x = tuple(experiment.initial_state(_file_params("plant")))
        assert state(0) == (x, 0.0) and len(js) == 1  # x0 at t = 0, waiting for its u
        script = [0.0] * 20 + [0.5] * 20
        for k, u in enumerate(script):
            state_pub.publish(_row(u, k * 1e-3))
            x = advance(x, u)
            assert state(k + 1) == (x, u)  # bit for bit
        k = len(script)
        state_pub.publish(_row(9.0, 999.0))  # an answer to another step: ignored
        state_pub.publish(_row(NAN, k * 1e-3))  # answered, but not finite: held u
        x = advance(x, 0.5)
        assert state(k + 1) == (x, 0.5)
        assert proc.wait_for_output("ignoring an answer to t = 999.000000 s"), proc.output()
        assert not pdiag and "late step" not in proc.output()
    finally:
        assert proc.stop() == 0, proc.output()


@pytest.mark.parametrize("probe_ns", ["controller"], indirect=True)
def test_sim_plant_goes_on_with_the_held_u_after_step_timeout(probe_ns, tmp_path):
    """No answer: after ``step_timeout`` wall seconds the plant goes on with the held u
    (a late step), and counts the late steps and the ignored answers in
    ``plant/diagnostics``.  Nothing is answered here, so how fast this process is does
    not matter: the ignored answer is counted at whichever step it arrives."""
    probe, js, pdiag, state_pub, proc, advance, state = _sim_plant(probe_ns, tmp_path, 0.3)
    try:
        _ready(proc, "initial state")
        _start_plant(probe, proc, state_pub, js, u0=0.25)
        state_pub.publish(_row(9.0, 999.0))  # an answer to no step: ignored
        x = tuple(experiment.initial_state(_file_params("plant")))
        assert state(0) == (x, 0.25)  # u0 from the announcement
        for k in range(3):  # each state after a late step, with the held u
            x = advance(x, 0.25)
            assert state(k + 1) == (x, 0.25)
        assert probe.spin_until(lambda: len(pdiag) >= 3 and pdiag[-1][1].data[2] == 1.0,
                                10.0), proc.output()
        rows = [dict(zip(topics.PLANT_DIAG_FIELDS, m.data, strict=True)) for _, m in pdiag]
        assert [r["t_state"] for r in rows] == [k * 1e-3 for k in range(len(rows))]
        assert [r["late_steps"] for r in rows] == [k + 1.0 for k in range(len(rows))]
        ignored = [r["ignored_answers"] for r in rows]
        assert set(ignored) <= {0.0, 1.0} and ignored == sorted(ignored)
        assert "late step at t = 0.000000 s" in proc.output()
    finally:
        assert proc.stop() == 0, proc.output()


@pytest.mark.parametrize("probe_ns", ["controller"], indirect=True)
def test_sim_clock_reaches_a_reader_that_matches_after_the_run_ended(probe_ns, tmp_path):
    """/clock is transient local: ``hyst-vsc bringup``'s watcher, matching only after a
    fast run has ended (nothing more is published), still gets its final time; it is no
    standing reader of /clock (it polls), so it costs the plant nothing per step."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from hyst_vsc_ros.commands.bringup import _Watcher

    probe, ns = probe_ns
    js = probe.subscribe(JointState, "joint_states")
    state_pub = probe.publisher(Float64MultiArray, "actuator/state")
    # exit_when_done false: the plant stays up after its run, as under hyst-vsc bringup
    proc = NodeProcess("plant", tmp_path, ns=ns, params={"experiment.duration": 0.005,
                                                         "real_time_factor": 0.0,
                                                         "step_timeout": 60.0,
                                                         "exit_when_done": "false"})
    try:
        _ready(proc, "initial state")
        _start_plant(probe, proc, state_pub, js)
        for k in range(6):  # states 0..5, t = 0 .. duration; each answered
            assert probe.spin_until(lambda k=k: len(js) > k, 10.0), proc.output()
            state_pub.publish(_row(0.0, k * 1e-3))
        assert proc.wait_for_output("run complete", 20.0), proc.output()
        assert len(js) == 6
        readers = probe.node.count_subscribers("/clock")  # the plant's own time source
        watcher = _Watcher(sim=True)  # a reader that matches only now
        try:
            end = time.monotonic() + 20.0
            while round(watcher.sim_time * 1e9) != 6_000_000 and time.monotonic() < end:
                watcher.spin(0.05)
            assert round(watcher.sim_time * 1e9) == 6_000_000  # /clock one step on
            watcher.spin(0.05)  # between polls it reads nothing

            def gone() -> bool:
                watcher.spin(0.01)
                return probe.node.count_subscribers("/clock") == readers

            assert probe.spin_until(gone, 10.0)
        finally:
            watcher.close()
    finally:
        assert proc.stop() == 0, proc.output()


@pytest.mark.parametrize("probe_ns", ["controller"], indirect=True)
def test_wall_plant_integrates_true_plant_and_ignores_non_finite_u(probe_ns, tmp_path):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray

    probe, ns = probe_ns
    js = probe.subscribe(JointState, "joint_states")
    u_pub = probe.publisher(Float64, "u")
    state_pub = probe.publisher(Float64MultiArray, "actuator/state")
    proc = NodeProcess("plant", tmp_path, ns=ns, params={"clock": "wall"})
    try:
        _ready(proc, "initial state")
        assert probe.wait_subscribers(u_pub)
        _start_plant(probe, proc, state_pub, js)  # u0 = 0 from the announcement
        assert probe.spin_until(lambda: len(js) > 150, 10.0), proc.output()
        u_pub.publish(Float64(data=NAN))
        u_pub.publish(Float64(data=INF))
        u_pub.publish(Float64(data=1.25))
        assert probe.spin_until(lambda: js[-1][1].effort[0] == 1.25, 5.0)
        msgs = [m for _, m in js]
        assert all(m.effort[0] in (0.0, 1.25) for m in msgs)  # non-finite u never applied
        assert msgs[0].name == [topics.JOINT_NAME]
        assert (msgs[0].position[0], msgs[0].velocity[0]) == (1.0, 0.0)  # x0 at t = 0
        # free motion with u = 0 follows the TRUE plant, not the nominal one
        p = _file_params("plant")
        t0 = msgs[0].header.stamp.sec + 1e-9 * msgs[0].header.stamp.nanosec
        k = 150
        tk = msgs[k].header.stamp.sec + 1e-9 * msgs[k].header.stamp.nanosec - t0
        x_ros = np.array([msgs[k].position[0], msgs[k].velocity[0]])
        x0 = experiment.initial_state(p)
        x_true = integrate_zoh(experiment.true_plant(p), x0, 0.0, tk, 1e-4)
        x_nom = integrate_zoh(experiment.plant_nominal(p), x0, 0.0, tk, 1e-4)
        assert 0.1 < tk < 1.0
        assert abs(x_ros[0] - x_true[0]) < 2e-3, (x_ros, x_true, tk)
        assert abs(x_ros[0] - x_nom[0]) > 4 * abs(x_ros[0] - x_true[0]), (x_ros, x_nom)
        stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in msgs]
        assert all(b >= a for a, b in itertools.pairwise(stamps))
        assert "ignoring non-finite u" in proc.output()
    finally:
        assert proc.stop() == 0, proc.output()


# ------------------------------------------------------------------ controller
@pytest.mark.parametrize("probe_ns", ["actuator"], indirect=True)
def test_sim_controller_answers_each_state_once_and_drops_bad_ones(probe_ns, tmp_path):
    """One v (and one diagnostics row) per joint state, equal to the control step run
    on the same states (a non-finite or out-of-bound one is held by it); a malformed
    message gets no answer and is counted in the next row."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray

    from hyst_vsc_ros.core.control_step import ControlStep
    from hyst_vsc_ros.params_spec import step_limits

    probe, ns = probe_ns
    vs = probe.subscribe(Float64, "v")
    diag = probe.subscribe(Float64MultiArray, "controller/diagnostics")
    js_pub = probe.publisher(JointState, "joint_states")
    proc = NodeProcess("controller", tmp_path, ns=ns)
    p = _file_params("controller")
    reference = ControlStep(experiment.make_law(p), p.get("initial.v", 0.0),
                            **step_limits(p))
    try:
        _ready(proc, "controller (nominal")
        assert probe.wait_subscribers(js_pub, timeout=30.0), proc.output()  # after its gate
        good = [(1.0, 0.0), (0.9, -0.4), (0.3, -0.5), (1e200, 1e200), (1e308, -1e308),
                (NAN, 0.0), (0.0, INF), (0.0, 0.0)]
        bad = [JointState(name=["link"], position=[1.0], velocity=[]),
               JointState(position=[1.0, 2.0, 3.0], velocity=[0.0, 0.0, 0.0])]
        for k, x in enumerate(good):
            for msg in bad:  # dropped: no answer
                js_pub.publish(msg)
            js_pub.publish(joint_state(*x, k * 1_000_000))
            assert probe.spin_until(lambda k=k: len(vs) > k, 10.0), proc.output()
            assert len(vs) == k + 1
            expected = reference.update(np.array(x), k * 1e-3)
            assert vs[k][1].data == expected.v  # bit for bit
        assert probe.spin_until(lambda: len(diag) == len(good), 10.0)
        rows = diag_rows(diag)
        assert [r["step"] for r in rows] == list(range(len(good)))
        assert [r["t_state"] for r in rows] == [k * 1e-3 for k in range(len(good))]
        assert all(math.isfinite(r["v"]) and r["stale"] == 0 for r in rows)
        assert [r["status"] == STATUS_CODES["rejected"] for r in rows] == [
            False, False, False, True, True, True, True, False]
        assert [r["rejected"] for r in rows] == [2, 4, 6, 9, 12, 15, 18, 20]
        assert "dropping joint state" in proc.output()
    finally:
        assert proc.stop() == 0, proc.output()


#: A wall-clock controller on a timer, at 200 Hz: the probe takes every ``v`` and every
#: diagnostics row (two messages a step) in Python; at 1 kHz that is more CPU a step than
#: the controller spends on it, so on a loaded machine the probe's lag grows without
#: bound and a wait for "the rows after X" times out while they sit unread in its reader.
#: What these tests check (stale after n periods, hold, recovery) is in periods.
_WALL_TIMER = {"clock": "wall", "control_trigger": "timer", "control_rate_hz": 200.0}


def _feed(probe, js_pub, x1: float, x2: float, seconds: float, done=None,
          timeout: float = 30.0) -> None:
    """Publish joint states (x1, x2) every ~2 ms for at least ``seconds`` of wall time and
    until ``done()`` holds.  A writer that sees the controller's reader matched does not
    mean the reader has matched the writer yet (a loaded machine: up to seconds), and
    samples sent before that are lost for it: so fresh states are fed until they are
    used, not for a fixed time."""
    clock = probe.node.get_clock()
    start = time.monotonic()
    k = 0
    while True:
        if time.monotonic() - start >= seconds and k % 25 == 0 and (done is None or done()):
            return
        assert time.monotonic() - start < timeout, "the controller never used the states"
        js_pub.publish(joint_state(x1, x2, clock.now().nanoseconds))
        probe.spin_for(0.002)
        k += 1


@pytest.mark.parametrize("probe_ns", ["actuator"], indirect=True)
def test_timer_controller_never_publishes_non_finite_v_and_detects_stale_states(
        probe_ns, tmp_path):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray

    probe, ns = probe_ns
    vs = probe.subscribe(Float64, "v")
    diag = probe.subscribe(Float64MultiArray, "controller/diagnostics")
    js_pub = probe.publisher(JointState, "joint_states")
    # stale_periods 20 at 200 Hz: 100 ms
    proc = NodeProcess("controller", tmp_path, ns=ns, params=_WALL_TIMER)
    clock = probe.node.get_clock()
    try:
        _ready(proc, "controller (nominal")
        assert probe.wait_subscribers(js_pub, timeout=30.0)
        # before any joint state: initial.v held, no state
        assert probe.spin_until(lambda: len(diag) > 20, 10.0)
        rows = diag_rows(diag)
        assert all(r["stale"] == 1 and r["v"] == 0.0 for r in rows)
        assert all(r["segment"] == SEGMENT_CODES["hold"] for r in rows)
        assert all(r["status"] == STATUS_CODES["no_state"] for r in rows)

        views: dict[int, DiagRows] = {}  # rows parsed once each, by start index

        def fresh_rows(start: int = 0) -> list[dict]:
            return [r for r in views.setdefault(start, DiagRows(diag, start))()
                    if r["stale"] == 0]

        _feed(probe, js_pub, 0.3, -0.5, 0.3, lambda: len(fresh_rows()) > 50)  # the law runs
        fresh = fresh_rows()
        assert len(fresh) > 50
        assert all(r["segment"] != SEGMENT_CODES["hold"] for r in fresh[-10:])
        # non-finite and malformed joint states are dropped: the state goes stale
        bad = JointState(name=["link"], position=[1.0], velocity=[])
        t_bad = clock.now().nanoseconds * 1e-9
        n_before = len(diag)
        rejected0 = fresh[-1]["rejected"]  # no state was dropped in the fresh phase
        since_bad = DiagRows(diag, n_before)

        def held(r: dict) -> bool:
            """A stale row computed after a bad state was dropped.  Not just any stale
            row received after ``n_before``: a probe that lags on a loaded machine still
            receives rows of the fresh phase then, which such a machine may have starved
            for more than 20 ms (stale, then fresh again)."""
            return r["status"] == STATUS_CODES["stale"] and r["rejected"] > rejected0

        for x in [(NAN, 0.0), (0.0, INF), (NAN, NAN)] * 40:
            js_pub.publish(joint_state(*x, clock.now().nanoseconds))
            js_pub.publish(bad)
            probe.spin_for(0.002)
        assert probe.spin_until(lambda: any(held(r) for r in since_bad()), 10.0)
        rows = diag_rows(diag)
        first = next(i for i, r in enumerate(rows) if i >= n_before and held(r))
        ok = [r for r in rows[:first] if r["status"] == STATUS_CODES["ok"]]
        v_hold = ok[-1]["v"]  # the last command of the law
        assert all(r["v"] == v_hold and r["stale"] == 1 for r in rows[first:])  # held
        used = [r["t_state"] for r in diag_rows(diag) if not math.isnan(r["t_state"])]
        assert used and max(used) < t_bad  # the bad states were never used
        # recovery with fresh states: the law runs on them again.  Every row received
        # from here on was computed after the held one (all stale until the new states);
        # a stale row between fresh ones is a probe starved for 20 ms, not checked here
        n = len(diag)
        t_rec = clock.now().nanoseconds * 1e-9
        _feed(probe, js_pub, 0.3, -0.5, 0.3, lambda: len(fresh_rows(n)) > 20)
        rec = fresh_rows(n)
        assert len(rec) > 20 and all(r["t_state"] >= t_rec for r in rec)
        assert all(r["segment"] != SEGMENT_CODES["hold"] for r in rec)
        # one v per step all along (the controller keeps stepping: wait for the count)
        assert probe.spin_until(lambda: len(vs) > 500, 30.0), len(vs)
        assert all(math.isfinite(m.data) for _, m in vs)
        out = proc.output()
        assert "state is stale" in out and "dropping joint state" in out
    finally:
        assert proc.stop() == 0, proc.output()


@pytest.mark.parametrize("probe_ns", ["actuator"], indirect=True)
def test_stale_detection_after_n_periods_and_live_stale_periods(probe_ns, tmp_path):
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray

    probe, ns = probe_ns
    probe.subscribe(Float64, "v")  # the actuator's reader: the controller waits for it
    diag = probe.subscribe(Float64MultiArray, "controller/diagnostics")
    js_pub = probe.publisher(JointState, "joint_states")
    proc = NodeProcess("controller", tmp_path, ns=ns,
                       params={"stale_periods": 50, **_WALL_TIMER})
    clock = probe.node.get_clock()

    def pause_until(done, deadline: float = 10.0) -> list[tuple[float, dict]]:
        """Feed 0.2 s, then no state until ``done(rows)`` (or the deadline), then feed
        0.1 s; (seconds into the pause it arrived, row) of the rows computed in the pause
        from the last state."""
        for _ in range(100):
            js_pub.publish(joint_state(0.1, 0.0, clock.now().nanoseconds))
            probe.spin_for(0.002)
        t_last = clock.now().nanoseconds * 1e-9
        js_pub.publish(joint_state(0.1, 0.0, clock.now().nanoseconds))
        t_pause = time.monotonic()
        pause = DiagRows(diag, len(diag))
        after: list[tuple[float, dict]] = []  # the rows from the last state on

        def rows() -> list[tuple[float, dict]]:
            k = len(pause.rows)
            new = pause()[k:]
            after.extend((t - t_pause, r) for t, r in zip(pause.times[k:], new, strict=True)
                         if r["t_state"] >= t_last)
            return after

        assert probe.spin_until(lambda: done(rows()), deadline), rows()[-3:]
        out = rows()
        for _ in range(50):
            js_pub.publish(joint_state(0.1, 0.0, clock.now().nanoseconds))
            probe.spin_for(0.002)
        return out

    try:
        _ready(proc, "controller (nominal")
        assert probe.wait_subscribers(js_pub, timeout=30.0)
        # fresh states until the controller has used one (its reader has matched ours)
        _feed(probe, js_pub, 0.1, 0.0, 0.0,
              lambda: any(r["stale"] == 0 for r in diag_rows(diag[-50:])))
        client = probe.param_client("controller", proc.output)
        # no state for longer than 50 periods: the rows turn stale and stay stale (the
        # exact limit, age > 50 periods, is test_control_step's)
        stale = [r["stale"] for _, r in pause_until(
            lambda rs: any(r["stale"] == 1 for _, r in rs) and rs[-1][1]["stale"] == 1)]
        first = stale.index(1)
        assert all(s == 1 for s in stale[first:])
        # a live, much larger limit (500 s): the same kind of pause stays fresh
        res = probe.call(client.set_parameters([Parameter("stale_periods", value=100000)]))
        assert res.results[0].successful
        # until a row 300 steps after the first one from the last state: that state is
        # then over 300 periods (1.5 s) old (the controller's own count, not the probe's
        # receive time, which a loaded machine delays)
        timed = pause_until(lambda rs: bool(rs) and rs[-1][1]["step"] - rs[0][1]["step"] > 300)
        assert all(r["stale"] == 0 for _, r in timed)  # well past 50 periods, not stale
    finally:
        assert proc.stop() == 0, proc.output()


class _BadLaw:
    """A law that misbehaves: NaN, inf, then an exception, then a good value."""

    def __init__(self) -> None:
        self.outputs = [NAN, INF, -INF, "raise", 2.5]
        self.k = 0

    def compute(self, x):
        from hyst_vsc_ros.core.laws import LawOutput

        what = self.outputs[min(self.k, len(self.outputs) - 1)]
        self.k += 1
        if what == "raise":
            raise ZeroDivisionError("bad law")
        return LawOutput(v=what, s=0.0, segment="s", theta=NAN, feasible=True, reason="",
                         v_r_max=NAN, v_l_min=NAN)


@pytest.mark.parametrize("probe_ns", ["actuator"], indirect=True)
def test_controller_guards_against_a_misbehaving_law(probe_ns):
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from hyst_vsc_ros.nodes.controller_node import ControllerNode

    probe, ns = probe_ns
    vs = probe.subscribe(Float64, "v")
    node = ControllerNode(namespace=ns, parameter_overrides=[
        Parameter("initial.v", value=0.75)])
    probe.executor.add_node(node)
    try:
        js_pub = probe.publisher(JointState, "joint_states")
        assert probe.wait_subscribers(js_pub, timeout=30.0)  # the controller's gate passed
        node.step.law = _BadLaw()
        for k in range(6):  # one v per state
            js_pub.publish(joint_state(0.1, 0.0, k * 1_000_000))
            assert probe.spin_until(lambda k=k: len(vs) > k, 10.0)
        values = [m.data for _, m in vs]
        assert values == [0.75, 0.75, 0.75, 0.75, 2.5, 2.5]  # initial.v held, then 2.5
    finally:
        probe.executor.remove_node(node)
        node.destroy_node()


# ------------------------------------------------------------------ exits
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.parametrize(("kind", "ready"), [("plant", "initial state"),
                                             ("actuator", "initial state"),
                                             ("controller", "controller (nominal")])
def test_node_exits_cleanly_on_signal(tmp_path, kind, ready, sig):
    proc = NodeProcess(kind, tmp_path, ns=unique_ns("sig"))
    _ready(proc, ready)
    rc = proc.stop(sig)
    out = proc.output()
    assert rc == 0, out
    assert "Traceback" not in out, out
