"""Live parameters of the controller node through the standard rcl_interfaces services.

The controller runs as its own process (``python -m hyst_vsc_ros.nodes.controller_node
--ros-args --params-file config/fig3.yaml ...``); the test talks to it with rclpy's
``AsyncParameterClient`` (the SetParameters / SetParametersAtomically / GetParameters /
DescribeParameters services that ``ros2 param`` calls) and feeds it a constant joint
state x = (0.005, 0): there s = x2 + λ (x1 - x_ref) lies inside the boundary layer, the
law's command is a fixed point and every effect of a parameter is exactly predictable.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import LogLines
from ros_helpers import (
    FIG3,
    DiagRows,
    NodeProcess,
    Probe,
    diag_rows,
    joint_state,
    unique_ns,
)

from hyst_vsc_ros import experiment
from hyst_vsc_ros.core.control_step import carry_over
from hyst_vsc_ros.io.yaml_config import load_params_file, node_params

pytestmark = pytest.mark.ros

X = (0.005, 0.0)


class Harness:
    """A controller process, a probe feeding it X, its diagnostics, a parameter client."""

    def __init__(self, log_dir, params: dict) -> None:
        self.ns = unique_ns("par")
        self.proc = NodeProcess("controller", log_dir, ns=self.ns, params=params)
        self.probe = Probe(self.ns, name="actuator")  # the controller waits for its reader
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64, Float64MultiArray

        self.probe.subscribe(Float64, "v")
        self.diag = self.probe.subscribe(Float64MultiArray, "controller/diagnostics")
        self._parsed: list[dict] = []

        pub = self.probe.publisher(JointState, "joint_states")
        clock = self.probe.node.get_clock()
        self.probe.node.create_timer(
            0.005, lambda: pub.publish(joint_state(*X, stamp_ns=clock.now().nanoseconds)))
        self.client = self.probe.param_client("controller", self.proc.output)
        parsed = DiagRows(self.diag)  # each row parsed once: the check runs per message
        ok = self.probe.spin_until(lambda: any(r["stale"] == 0 for r in parsed()), 30.0)
        assert ok, self.proc.output()

    # ------------------------------------------------------------------ services
    def now(self) -> float:
        """Probe clock [s]: the stamp of the joint states published from now on exceed it."""
        return self.probe.node.get_clock().now().nanoseconds * 1e-9

    def set(self, *params, atomic: bool = False):
        """Set parameters; (results, probe clock when the response had arrived)."""
        from rclpy.parameter import Parameter

        prms = [Parameter(n, value=v) for n, v in params]
        fut = (self.client.set_parameters_atomically(prms) if atomic
               else self.client.set_parameters(prms))
        res = self.probe.call(fut)
        return (res.result if atomic else res.results), self.now()

    def get(self, name: str):
        from rclpy.parameter import parameter_value_to_python

        value = self.probe.call(self.client.get_parameters([name])).values[0]
        return value.type, parameter_value_to_python(value)

    def fresh_rows(self, since: float, n: int = 20, timeout: float = 10.0) -> list[dict]:
        """At least ``n`` non-stale diagnostics rows computed from joint states stamped
        after ``since`` (probe clock): every one of them was computed after that instant."""
        def rows() -> list[dict]:
            # parse only the messages that arrived since the last look (the list grows by
            # ~1000 rows a second for the whole module), then walk back from the newest
            # row: fresh rows have non-decreasing t_state
            self._parsed.extend(diag_rows(self.diag[len(self._parsed):]))
            out = []
            for r in reversed(self._parsed):
                if r["stale"] == 0 and r["t_state"] <= since:
                    break
                if r["stale"] == 0:
                    out.append(r)
            return out[::-1]

        assert self.probe.spin_until(lambda: len(rows()) >= n, timeout), self.proc.output()
        return rows()

    def close(self) -> int | None:
        rc = self.proc.stop()
        self.probe.close()
        return rc


@pytest.fixture(scope="module")
def ctl(tmp_path_factory):
    # -p lambda:=6 is an INTEGER override of a double: accepted as 6.0 at start-up
    h = Harness(tmp_path_factory.mktemp("params"), {"lambda": 6, "stale_periods": 1000})
    yield h
    assert h.close() == 0, h.proc.output()


def _file_params(**changes) -> dict:
    p = node_params(load_params_file(FIG3), "controller")
    p.update(changes)
    return p


def _fixed_point(law, n: int = 50) -> float:
    for _ in range(n):
        v = law.compute(np.array(X)).v
    return float(v)


# ------------------------------------------------------------------------ tests
def test_descriptors_carry_meaning_ranges_and_liveness(ctl):
    names = ["lambda", "hysteresis.m_r", "law", "stale_periods", "rho.m_s"]
    descs = ctl.probe.call(ctl.client.describe_parameters(names)).descriptors
    d = dict(zip(names, descs, strict=True))
    assert "sliding surface" in d["lambda"].description
    assert not d["lambda"].read_only
    assert d["lambda"].floating_point_range[0].from_value == pytest.approx(1e-6)
    assert d["hysteresis.m_r"].read_only
    assert "u = m_r (v - c_r)" in d["hysteresis.m_r"].description
    assert "theorem, lemma, smc, pd" in d["law"].additional_constraints
    assert d["stale_periods"].integer_range[0].from_value == 1
    assert "m̂_s - rho > 0" in d["rho.m_s"].description


def test_integer_override_and_integer_set_of_a_double_are_doubles(ctl):
    from rcl_interfaces.msg import ParameterType

    assert ctl.get("lambda") == (ParameterType.PARAMETER_DOUBLE, 6.0)  # from -p lambda:=6
    rows = ctl.fresh_rows(ctl.now(), 5)
    assert rows[-1]["s"] == pytest.approx(6.0 * X[0], abs=1e-12)
    (res,), t = ctl.set(("lambda", 7))  # what `ros2 param set /controller lambda 7` sends
    assert res.successful, res.reason
    assert ctl.get("lambda") == (ParameterType.PARAMETER_DOUBLE, 7.0)
    rows = ctl.fresh_rows(t, 10)  # every step after the response uses λ = 7
    assert all(r["s"] == pytest.approx(7.0 * X[0], abs=1e-12) for r in rows)


def test_x_ref_takes_effect_at_the_next_step(ctl):
    (res,), t = ctl.set(("x_ref", 0.002))
    assert res.successful, res.reason
    rows = ctl.fresh_rows(t, 10)
    lam = ctl.get("lambda")[1]
    expected = lam * (X[0] - 0.002)
    assert all(r["s"] == pytest.approx(expected, abs=1e-12) for r in rows)
    (res,), _ = ctl.set(("x_ref", 0.0))
    assert res.successful


NAN = float("nan")


@pytest.mark.parametrize(("name", "value", "why"), [
    ("rho.m_s", -0.1, "out of range"),                    # negative bound (descriptor range)
    ("rho.m_s", 1.5, "need m̂_s - rho_ms > 0"),            # m̂_s - rho <= 0 (experiment.check)
    ("rho.m_b", 0.6, "need m̂_b - rho_mb >= 0"),
    ("rho.m_r", 4.5, "need min m_r > max(m_t, m_b)"),    # a box whose loops lose corners
    ("rho.c_r", NAN, "value: nan"),                        # NaN is out of every range
    ("lambda", NAN, "value: nan"),
    ("hysteresis.m_r", -3.0, "read-only"),                 # nominal geometry: fixed at start
    ("hysteresis.c_r", 10.0, "read-only"),
    ("lambda", "fast", "Wrong parameter type"),            # a string that is no number
    ("lambda", "nan", "value: nan"),                       # a number typed as text: NaN
    ("epsilon", True, "Wrong parameter type"),
    ("law", "bang-bang", "law must be one of theorem, lemma, smc, pd"),
    ("theta_fraction", 1.0, "theta_fraction must be <= 0.999999999"),  # within rclpy's edge
    ("stale_periods", 0, "out of range"),
])
def test_invalid_values_are_rejected_with_the_reason_and_change_nothing(ctl, name, value, why):
    before = ctl.get(name)
    (res,), t = ctl.set((name, value))
    assert not res.successful
    assert why in res.reason, res.reason
    assert ctl.get(name) == before or (isinstance(before[1], float) and math.isnan(before[1]))
    assert ctl.proc.running
    assert ctl.fresh_rows(t, 3)  # still controlling


def test_theta_fraction_descriptor_shows_the_bound_it_enforces(ctl):
    (d,) = ctl.probe.call(ctl.client.describe_parameters(["theta_fraction"])).descriptors
    hi = experiment.SPECS["theta_fraction"].hi
    assert d.floating_point_range[0].to_value == hi
    assert "<= 0.999999999" in d.additional_constraints, d.additional_constraints
    (res,), _ = ctl.set(("theta_fraction", 1.0))  # inside rclpy's edge tolerance
    assert not res.successful and "theta_fraction must be <= 0.999999999" in res.reason


def test_numbers_typed_as_text_are_accepted_for_doubles(ctl):
    """``ros2 param set /controller epsilon 1e-3`` sends the STRING '1e-3' (YAML 1.1)."""
    from rcl_interfaces.msg import ParameterType

    (res,), t = ctl.set(("x_ref", "2e-3"))
    assert res.successful, res.reason
    assert ctl.get("x_ref") == (ParameterType.PARAMETER_DOUBLE, 0.002)
    lam = ctl.get("lambda")[1]
    rows = ctl.fresh_rows(t, 10)
    assert all(r["s"] == pytest.approx(lam * (X[0] - 0.002), abs=1e-12) for r in rows)
    (res,), _ = ctl.set(("x_ref", " 0 "))
    assert res.successful, res.reason
    assert ctl.get("x_ref") == (ParameterType.PARAMETER_DOUBLE, 0.0)


def test_reloading_unchanged_values_changes_logs_and_rebuilds_nothing(ctl):
    """What ``ros2 param load`` of an unchanged dump sends: each live value, one by one."""
    from rclpy.parameter import parameter_value_to_python

    live = sorted(experiment.DYNAMIC & set(experiment.NODE_PARAMS["controller"]))
    got = ctl.probe.call(ctl.client.get_parameters(live)).values
    current = [(n, parameter_value_to_python(v)) for n, v in zip(live, got, strict=True)]
    before = ctl.proc.output().count("parameters changed")
    results, _ = ctl.set(*current)
    assert all(r.successful for r in results), [r.reason for r in results]
    # one real change afterwards: its log line proves the node has logged everything before
    (res,), _ = ctl.set(("x_ref", 0.001))
    assert res.successful
    assert ctl.proc.wait_for_output("parameters changed: x_ref=0.001")
    assert ctl.proc.output().count("parameters changed") == before + 1
    (res,), _ = ctl.set(("x_ref", 0.0))
    assert res.successful


def test_one_live_change_builds_the_law_once_and_applies_that_law(monkeypatch):
    """The on-set check builds the law; post-set hands that very object to the node."""
    from rclpy.parameter import Parameter
    from ros_helpers import ensure_rclpy

    from hyst_vsc_ros.nodes.controller_node import ControllerNode

    ensure_rclpy()
    node = ControllerNode(namespace=unique_ns("once"))
    try:
        built = []
        real = experiment.make_law
        monkeypatch.setattr(experiment, "make_law",
                            lambda p: built.append(real(p)) or built[-1])
        old = node.step.law
        assert node.set_parameters([Parameter("lambda", value=5.0)])[0].successful
        assert len(built) == 1 and node.step.law is built[0] is node.params.built
        assert node.step.law is not old and node.step.law.surface.lam == 5.0
        # no-op: nothing built, nothing applied
        assert node.set_parameters([Parameter("lambda", value=5.0)])[0].successful
        assert len(built) == 1 and node.step.law is built[0]
        # a rejected change builds (to check) but applies nothing
        res = node.set_parameters([Parameter("rho.m_s", value=1.5)])[0]
        assert not res.successful and node.step.law is built[0]
    finally:
        node.destroy_node()


def test_atomic_batch_with_one_bad_value_changes_nothing(ctl):
    lam = ctl.get("lambda")[1]
    res, t = ctl.set(("lambda", 3.0), ("rho.m_s", 1.5), atomic=True)
    assert not res.successful
    assert "rho_ms" in res.reason, res.reason
    assert ctl.get("lambda")[1] == lam
    assert ctl.get("rho.m_s")[1] == pytest.approx(0.15)
    rows = ctl.fresh_rows(t, 10)
    assert all(r["s"] == pytest.approx(lam * X[0], abs=1e-12) for r in rows)
    # a valid batch is applied as a whole
    res, t = ctl.set(("lambda", 3.0), ("x_ref", 0.001), atomic=True)
    assert res.successful, res.reason
    rows = ctl.fresh_rows(t, 10)
    assert all(r["s"] == pytest.approx(3.0 * (X[0] - 0.001), abs=1e-12) for r in rows)
    res, _ = ctl.set(("lambda", lam), ("x_ref", 0.0), atomic=True)
    assert res.successful


def test_non_atomic_request_sets_each_parameter_on_its_own(ctl):
    """SetParameters (ros2 param set/load) is per parameter, in order, as in ROS 2."""
    results, _ = ctl.set(("epsilon", 0.06), ("rho.m_s", 1.5))
    assert [r.successful for r in results] == [True, False]
    assert ctl.get("epsilon")[1] == 0.06
    (res,), _ = ctl.set(("epsilon", 0.05))
    assert res.successful


def test_rho_change_is_effective_at_the_next_step_like_carry_over(tmp_path):
    """Changing a bound rebuilds the law (carry_over of the old one) from the next step.

    The expected commands come from the same builders offline: the fixed point of the
    law at X before the change, and of the law built from p with the new rho.alpha3.
    """
    h = Harness(tmp_path, {"stale_periods": 1000})
    try:
        p0 = _file_params(stale_periods=1000)
        law = experiment.make_law(p0)
        v0 = _fixed_point(law)
        p1 = dict(p0, **{"rho.alpha3": 30.0})
        law1 = experiment.make_law(p1)
        carry_over(law1, law)
        v1 = _fixed_point(law1)
        assert abs(v1 - v0) > 1e-3  # the change is visible at all
        rows = h.fresh_rows(h.now(), 20)
        assert rows[-1]["v"] == pytest.approx(v0, abs=1e-9)
        (res,), t = h.set(("rho.alpha3", 30.0))
        assert res.successful, res.reason
        rows = h.fresh_rows(t, 20)  # every step after the response: the new law
        assert all(r["v"] == pytest.approx(v1, abs=1e-9) for r in rows)
    finally:
        assert h.close() == 0


def test_start_up_with_a_geometry_that_is_no_loop_fails_with_the_reason(tmp_path):
    text = FIG3.read_text().replace("c_r: 1.0", "c_r: -3.0")
    assert text != FIG3.read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    proc = NodeProcess("controller", tmp_path, ns=unique_ns("bad"), params_file=bad)
    try:
        proc.popen.wait(timeout=30)
    finally:
        proc.stop()
    out = proc.output()
    assert proc.popen.returncode == 2, out
    assert "invalid parameters" in out and "hysteresis loop" in out, out
    assert "Traceback" not in out


def test_plant_and_actuator_parameters_are_fixed_at_start_up(tmp_path):
    """Their TRUE parameters are drawn once: a later rho.* change would change nothing."""
    from rclpy.parameter import Parameter

    ns = unique_ns("ro")
    proc = NodeProcess("actuator", tmp_path, ns=ns)
    probe = Probe(ns)
    try:
        client = probe.param_client("actuator", proc.output)
        desc = probe.call(client.describe_parameters(["rho.m_r", "seed"])).descriptors
        assert all(d.read_only for d in desc)
        res = probe.call(client.set_parameters([Parameter("rho.m_r", value=0.1)])).results[0]
        assert not res.successful and "read-only" in res.reason
    finally:
        probe.close()
        assert proc.stop() == 0, proc.output()


def test_period_stats_counts_rate_jitter_and_missed_periods():
    from hyst_vsc_ros.nodes.timing import PeriodStats

    st = PeriodStats(1e-3)
    t = 0
    for k in range(1000):
        t += 3_000_000 if k == 500 else 1_000_000  # one gap of 3 periods
        st.tick(t)
    s = st.summary()
    assert s["steps"] == 999 and s["missed_periods"] == 2
    assert s["period_ms_p50"] == pytest.approx(1.0, abs=0.02)
    assert s["period_ms_max"] == pytest.approx(3.0)
    assert s["rate_hz"] == pytest.approx(999 / 1.001, rel=1e-3)


def test_a_wall_timer_much_faster_than_the_plant_is_warned_about(monkeypatch):
    """A 1 kHz timer on a 10 Hz plant steps the law ``stale_periods`` times on each state,
    then holds v on it as stale (such a run of config/fig3.yaml diverged within 1 s):
    the controller warns at its start, and again when a live ``stale_periods`` makes
    the combination so; a plant period within the stale limit, or an event-driven
    controller, is not warned about."""
    from rclpy.parameter import Parameter
    from ros_helpers import ensure_rclpy

    from hyst_vsc_ros.nodes.controller_node import ControllerNode, sampling_warning

    base = {"clock": "wall", "control_trigger": "timer", "control_rate_hz": 1000.0,
            "plant_rate_hz": 10.0, "stale_periods": 20}
    text = sampling_warning(base)
    assert text.startswith("control_rate_hz = 1000 is 100 times plant_rate_hz = 10: a "
                           "joint state comes every 100 ms; the timer steps the law 20 "
                           "times on it"), text
    assert sampling_warning({**base, "plant_rate_hz": 50.0}) == ""  # 20 ms = the limit
    assert sampling_warning({**base, "plant_rate_hz": 49.0}) != ""
    assert sampling_warning({**base, "stale_periods": 100}) == ""
    assert sampling_warning({**base, "control_trigger": "event"}) == ""
    assert sampling_warning({**base, "clock": "sim"}) == ""

    ensure_rclpy()
    log = LogLines()
    monkeypatch.setattr(ControllerNode, "get_logger", lambda self: log)
    node = ControllerNode(namespace=unique_ns("rate"), parameter_overrides=[
        Parameter(k, value=v) for k, v in base.items() if k != "stale_periods"])
    try:
        warned = [t for sev, t in log.lines if sev == "warn"]
        assert warned == [text], log.lines
        assert node.set_parameters([Parameter("stale_periods", value=100)])[0].successful
        assert [t for sev, t in log.lines if sev == "warn"] == [text]  # fine now
        assert node.set_parameters([Parameter("stale_periods", value=20)])[0].successful
        assert [t for sev, t in log.lines if sev == "warn"] == [text, text]
    finally:
        node.destroy_node()
