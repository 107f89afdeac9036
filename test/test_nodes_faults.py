"""Faults: non-finite inputs, stale joint states, and clean exits on SIGINT / SIGTERM.

Each node runs as its own process in a namespace of its own; an in-process probe
publishes the faulty inputs and records what the node publishes.  The controller's
guard against a misbehaving law is tested in-process (the law is replaced).
"""

from __future__ import annotations

import itertools
import math
import signal

import numpy as np
import pytest
from ros_helpers import (
    FIG3,
    NodeProcess,
    Probe,
    diag_rows,
    joint_state,
    unique_ns,
)

from hyst_vsc_ros import experiment, topics
from hyst_vsc_ros.core.laws import SEGMENT_CODES
from hyst_vsc_ros.core.plants import integrate_zoh
from hyst_vsc_ros.io.yaml_config import load_params_file, node_params

pytestmark = pytest.mark.ros

NAN, INF = float("nan"), float("inf")


def _file_params(node: str) -> dict:
    return node_params(load_params_file(FIG3), node)


@pytest.fixture
def probe_ns():
    ns = unique_ns("flt")
    probe = Probe(ns)
    yield probe, ns
    probe.close()


def _ready(proc: NodeProcess, text: str) -> None:
    assert proc.wait_for_output(text, 30.0), proc.output()


# ------------------------------------------------------------------ actuator
def test_actuator_ignores_non_finite_v_keeps_state_and_counts(probe_ns, tmp_path):
    from std_msgs.msg import Float64, Float64MultiArray

    probe, ns = probe_ns
    us = probe.subscribe(Float64, "u")
    states = probe.subscribe(Float64MultiArray, "actuator/state")
    v_pub = probe.publisher(Float64, "v")
    proc = NodeProcess("actuator", tmp_path, ns=ns)
    try:
        _ready(proc, "initial state")
        assert probe.wait_subscribers(v_pub)
        assert probe.wait_publishers(["u", "actuator/state"])  # our readers get sample 1
        probe.spin_for(0.2)  # discovery known ≠ matched: give the match a moment
        expected = experiment.make_actuator(_file_params("actuator"))  # same TRUE actuator
        seq = [1.5, NAN, INF, -INF, 1.5, 0.2, NAN, 0.2]
        for k, v in enumerate(seq, 1):
            v_pub.publish(Float64(data=v))
            assert probe.spin_until(lambda k=k: len(states) >= k, 10.0), proc.output()
        finite = [v for v in seq if math.isfinite(v)]
        assert probe.spin_until(lambda: len(us) >= len(finite), 5.0)
        probe.spin_for(0.2)
        assert len(us) == len(finite)  # no u for a rejected input
        assert [m.data for _, m in us] == pytest.approx([expected.step(v) for v in finite],
                                                        abs=1e-12)
        rows = [dict(zip(topics.ACTUATOR_STATE_FIELDS, m.data, strict=True)) for _, m in states]
        assert states[0][1].layout.dim[0].label == ",".join(topics.ACTUATOR_STATE_FIELDS)
        assert [r["rejected"] for r in rows] == [0, 1, 2, 3, 3, 3, 4, 4]
        # the rejected inputs left the state as it was
        assert rows[1]["v"] == rows[2]["v"] == rows[3]["v"] == 1.5
        assert rows[1]["u"] == rows[0]["u"] and rows[4]["u"] == rows[0]["u"]
        assert rows[6]["u"] == rows[5]["u"] == rows[7]["u"]
        assert "ignoring input" in proc.output()
    finally:
        assert proc.stop() == 0, proc.output()


# ------------------------------------------------------------------ plant
def test_plant_starts_at_first_u_integrates_true_plant_and_ignores_non_finite_u(
        probe_ns, tmp_path):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    probe, ns = probe_ns
    js = probe.subscribe(JointState, "joint_states")
    u_pub = probe.publisher(Float64, "u")
    proc = NodeProcess("plant", tmp_path, ns=ns)
    try:
        _ready(proc, "initial state")
        assert probe.wait_subscribers(u_pub)
        u_pub.publish(Float64(data=NAN))  # does not start the simulation
        probe.spin_for(0.3)
        assert js == []
        u_pub.publish(Float64(data=0.0))
        assert probe.spin_until(lambda: len(js) > 150, 10.0), proc.output()
        u_pub.publish(Float64(data=NAN))
        u_pub.publish(Float64(data=INF))
        n = len(js)
        probe.spin_for(0.1)
        assert all(m.effort[0] == 0.0 for _, m in js)  # non-finite u never applied
        u_pub.publish(Float64(data=1.25))
        assert probe.spin_until(lambda: js[-1][1].effort[0] == 1.25, 5.0)
        assert len(js) > n
        msgs = [m for _, m in js]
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
def test_controller_never_publishes_non_finite_v_and_detects_stale_states(probe_ns, tmp_path):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray

    probe, ns = probe_ns
    vs = probe.subscribe(Float64, "v")
    diag = probe.subscribe(Float64MultiArray, "controller/diagnostics")
    js_pub = probe.publisher(JointState, "joint_states")
    proc = NodeProcess("controller", tmp_path, ns=ns)  # stale_periods 20 at 1 kHz: 20 ms
    clock = probe.node.get_clock()
    try:
        _ready(proc, "controller (nominal")
        assert probe.wait_subscribers(js_pub)
        # before any joint state: initial.v held, stale
        assert probe.spin_until(lambda: len(diag) > 20, 10.0)
        rows = diag_rows(diag)
        assert all(r["stale"] == 1 and r["v"] == 0.0 for r in rows)
        assert all(r["segment"] == SEGMENT_CODES["hold"] for r in rows)

        def feed(x1, x2, seconds):
            end = probe.node.get_clock().now().nanoseconds + int(seconds * 1e9)
            while clock.now().nanoseconds < end:
                js_pub.publish(joint_state(x1, x2, clock.now().nanoseconds))
                probe.spin_for(0.002)

        feed(0.3, -0.5, 0.3)  # fresh: the law runs
        fresh = [r for r in diag_rows(diag) if r["stale"] == 0]
        assert len(fresh) > 50
        assert all(r["segment"] != SEGMENT_CODES["hold"] for r in fresh[-10:])
        # non-finite and malformed joint states are dropped: the state goes stale
        bad = JointState(name=["link"], position=[1.0], velocity=[])
        t_bad = clock.now().nanoseconds * 1e-9
        for x in [(NAN, 0.0), (0.0, INF), (NAN, NAN)] * 40:
            js_pub.publish(joint_state(*x, clock.now().nanoseconds))
            js_pub.publish(bad)
            probe.spin_for(0.002)
        probe.spin_for(0.1)
        rows = diag_rows(diag)
        first = next((i for i, r in enumerate(rows) if r["t_state"] > 0 and r["stale"] == 1),
                     None)
        assert first is not None, "no stale rows while fed only non-finite states"
        v_hold = rows[first - 1]["v"]  # the last command of the law
        assert rows[first - 1]["stale"] == 0
        assert all(r["v"] == v_hold and r["stale"] == 1 for r in rows[first:])  # held
        used = [r["t_state"] for r in diag_rows(diag) if not math.isnan(r["t_state"])]
        assert used and max(used) < t_bad  # the bad states were never used
        # recovery with fresh states
        n = len(diag)
        feed(0.3, -0.5, 0.3)
        rec = diag_rows(diag[n:])
        assert rec[-1]["stale"] == 0 and any(r["stale"] == 0 for r in rec[-20:])
        # fed states far from anything sensible: still only finite commands
        feed(1e200, 1e200, 0.1)
        feed(1e308, -1e308, 0.1)
        feed(0.3, -0.5, 0.1)
        probe.spin_for(0.1)
        assert len(vs) > 500
        assert all(math.isfinite(m.data) for _, m in vs)
        assert all(math.isfinite(r["v"]) for r in diag_rows(diag))
        out = proc.output()
        assert "joint state is stale" in out and "dropping joint state" in out
    finally:
        assert proc.stop() == 0, proc.output()


def test_stale_detection_after_n_periods_and_live_stale_periods(probe_ns, tmp_path):
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    probe, ns = probe_ns
    diag = probe.subscribe(Float64MultiArray, "controller/diagnostics")
    js_pub = probe.publisher(JointState, "joint_states")
    proc = NodeProcess("controller", tmp_path, ns=ns, params={"stale_periods": 50})
    clock = probe.node.get_clock()

    def gap_rows(gap: float) -> list[dict]:
        """Feed 0.2 s, pause ``gap`` s, feed 0.1 s; the rows computed in the pause."""
        for _ in range(100):
            js_pub.publish(joint_state(0.1, 0.0, clock.now().nanoseconds))
            probe.spin_for(0.002)
        t_last = clock.now().nanoseconds * 1e-9
        js_pub.publish(joint_state(0.1, 0.0, clock.now().nanoseconds))
        n = len(diag)
        probe.spin_for(gap)
        rows = diag_rows(diag[n:])
        for _ in range(50):
            js_pub.publish(joint_state(0.1, 0.0, clock.now().nanoseconds))
            probe.spin_for(0.002)
        return [r for r in rows if r["t_state"] >= t_last]

    try:
        _ready(proc, "controller (nominal")
        assert probe.wait_subscribers(js_pub)
        client = probe.param_client("controller")
        rows = gap_rows(0.3)  # 300 periods without a state, limit 50
        stale = [r["stale"] for r in rows]
        assert 1 in stale
        first = stale.index(1)
        assert 40 <= first <= 120, first  # ~50 periods of fresh holds, then stale
        assert all(s == 1 for s in stale[first:])
        # a live, larger limit: the same pause is no longer stale
        res = probe.call(client.set_parameters([Parameter("stale_periods", value=1000)]))
        assert res.results[0].successful
        rows = gap_rows(0.3)
        assert len(rows) > 100 and all(r["stale"] == 0 for r in rows)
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


def test_controller_guards_against_a_misbehaving_law(probe_ns):
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from hyst_vsc_ros.nodes.controller_node import ControllerNode

    probe, ns = probe_ns
    vs = probe.subscribe(Float64, "v")
    node = ControllerNode(namespace=ns, parameter_overrides=[
        Parameter("initial.v", value=0.75), Parameter("control_rate_hz", value=200.0)])
    probe.executor.add_node(node)
    try:
        js_pub = probe.publisher(JointState, "joint_states")
        node.law = _BadLaw()
        clock = probe.node.get_clock()
        while node.law.k < 8:
            js_pub.publish(joint_state(0.1, 0.0, clock.now().nanoseconds))
            probe.spin_for(0.003)
        probe.spin_for(0.05)
        values = [m.data for _, m in vs]
        assert all(math.isfinite(v) for v in values)
        assert 0.75 in values and values[-1] == 2.5  # held initial.v, then the good value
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
    rc = proc.stop(sig, timeout=10.0)
    out = proc.output()
    assert rc == 0, out
    assert "Traceback" not in out, out
