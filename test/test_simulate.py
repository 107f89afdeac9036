"""The offline closed loop, the baselines, the Monte Carlo driver and the figures."""

from __future__ import annotations

import io
import math
import os

import numpy as np
import pytest
from reference import expm

from hyst_vsc_ros.core.baseline import ClassicSMC, PDController
from hyst_vsc_ros.core.hysteresis import ExtendedHysteresis, HysteresisParams, classify
from hyst_vsc_ros.core.laws import LawOutput, SlidingSurface
from hyst_vsc_ros.core.plants import MassSpringDamper, OneLinkRobot
from hyst_vsc_ros.core.simulate import SimResult, simulate
from hyst_vsc_ros.core.uncertainty import UncertaintyBox
from hyst_vsc_ros.progress import ProgressBar
from hyst_vsc_ros.studies.montecarlo import default_draws, monte_carlo

NAN = float("nan")


# ------------------------------------------------------------------ helpers
def dead_zone(v: float, m_s: float, m_i: float, c_l: float, c_r: float) -> float:
    if v > c_r:
        return m_s * (v - c_r)
    if v < c_l:
        return m_i * (v - c_l)
    return 0.0


class SpyActuator(ExtendedHysteresis):
    """Records every input and fails the test if a non-finite one arrives."""

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.inputs: list[float] = []

    def step(self, v: float) -> float:
        assert math.isfinite(v), f"non-finite command {v} reached the actuator"
        self.inputs.append(v)
        return super().step(v)


class ScriptedController:
    """PD law that returns given non-finite values at given steps; records reset()."""

    def __init__(self, bad: dict[int, float], kp=5.0, kd=1.0):
        self.bad, self.kp, self.kd = bad, kp, kd
        self.k = 0
        self.reset_with: list[float] = []

    def reset(self, v0: float = 0.0) -> None:
        self.reset_with.append(v0)
        self.k = 0

    def compute(self, x):
        v = self.bad.get(self.k, -self.kp * x[0] - self.kd * x[1])
        self.k += 1
        return LawOutput(v=v, s=x[1] + 2 * x[0], segment="pd", theta=NAN, feasible=True,
                         reason="", v_r_max=NAN, v_l_min=NAN)


def identity_actuator() -> ExtendedHysteresis:
    """A dead zone of zero width and unit slopes: u = v."""
    return ExtendedHysteresis(HysteresisParams.dead_zone(m_s=1.0, m_i=1.0, c_l=0.0, c_r=0.0))


# ------------------------------------------------------------------ closed loop
def test_pd_with_dead_zone_matches_independent_loop():
    m_s, m_i, c_l, c_r = 2.0, 1.5, -0.4, 0.3
    params = HysteresisParams.dead_zone(m_s=m_s, m_i=m_i, c_l=c_l, c_r=c_r)
    plant = MassSpringDamper(k=4.0, c=0.6, m=1.3)
    kp, kd, x_ref = 20.0, 5.0, 1.0
    T, duration = 1e-3, 3.0
    res = simulate(plant, ExtendedHysteresis(params), PDController(kp, kd, x_ref=x_ref),
                   [1.5, 0.0], duration, control_period=T, dt=1e-4)
    # independent loop: exact ZOH discretisation of the linear plant
    aug = np.zeros((3, 3))
    aug[:2, :2], aug[:2, 2] = plant.A(), plant.B()
    e = expm(aug * T)
    ad, bd = e[:2, :2], e[:2, 2]
    x = np.array([1.5, 0.0])
    xs, vs, us = [], [], []
    for _ in range(round(duration / T) + 1):
        v = -kp * (x[0] - x_ref) - kd * x[1]
        u = dead_zone(v, m_s, m_i, c_l, c_r)
        xs.append(x)
        vs.append(v)
        us.append(u)
        x = ad @ x + bd * u
    np.testing.assert_allclose(res.x, np.array(xs), rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.v, vs, atol=1e-8)
    np.testing.assert_allclose(res.u, us, atol=1e-8)
    # the loop really used both the dead band and both slopes
    assert np.any(res.u == 0.0) and np.any(res.u > 0) and np.any(res.u < 0)
    assert set(res.segment) == {"pd"} and res.feasible.all() and not res.nonfinite_v.any()


def test_time_grid_and_shapes():
    plant = MassSpringDamper(k=1.0, c=1.0)
    res = simulate(plant, identity_actuator(), PDController(1.0, 1.0), [0.2, -0.1], 0.5,
                   control_period=0.01, dt=0.004)
    assert len(res) == 51
    np.testing.assert_allclose(res.t, np.arange(51) * 0.01, atol=1e-15)
    assert res.t[-1] == pytest.approx(0.5)
    assert res.x.shape == (51, 2)
    np.testing.assert_array_equal(res.x[0], [0.2, -0.1])
    np.testing.assert_array_equal(res.u, res.v)  # identity actuator
    assert res.state_names == ("position", "velocity")
    assert res.control_period == 0.01 and res.dt == 0.004 and not res.diverged
    assert res.wall_time > 0


def test_nonfinite_commands_never_reach_the_actuator():
    params = HysteresisParams.section5()
    act = SpyActuator(params, v0=0.25)
    bad = {0: NAN, 5: NAN, 6: math.inf, 20: -math.inf, 21: NAN}
    ctrl = ScriptedController(bad)
    res = simulate(MassSpringDamper(4.0, 0.5), act, ctrl, [0.3, 0.0], 0.05,
                   control_period=1e-3)
    assert len(act.inputs) == len(res) == 51
    np.testing.assert_array_equal(res.nonfinite_v, [k in bad for k in range(51)])
    assert res.v[0] == 0.25  # held the actuator's initial input
    for k in bad:
        assert not math.isfinite(res.v_raw[k])
        if k > 0:
            assert res.v[k] == res.v[k - 1]
    assert np.all(np.isfinite(res.v)) and np.all(np.isfinite(res.x))
    np.testing.assert_array_equal(res.v, act.inputs)
    ok = [k for k in range(51) if k not in bad]
    np.testing.assert_array_equal(res.v[ok], res.v_raw[ok])
    assert ctrl.reset_with == [0.25]


def test_regions_are_those_of_the_true_actuator():
    params = HysteresisParams.section5()
    ctrl = ScriptedController({}, kp=8.0, kd=0.5)
    res = simulate(OneLinkRobot.section5(), ExtendedHysteresis(params), ctrl, [0.6, 0.0],
                   2.0)
    expected = [classify(params, v, u) for v, u in zip(res.v, res.u, strict=True)]
    np.testing.assert_array_equal(res.region, expected)
    assert len(set(expected)) >= 3

    class Wrapped:  # not an ExtendedHysteresis: its own region() is used every step
        def __init__(self):
            self.inner = ExtendedHysteresis(params)
            self.state = self.inner.state

        def step(self, v):
            u = self.inner.step(v)
            self.state = self.inner.state
            return u

        def region(self):
            return "R:" + self.inner.region()

    res2 = simulate(OneLinkRobot.section5(), Wrapped(), ScriptedController({}, 8.0, 0.5),
                    [0.6, 0.0], 2.0)
    np.testing.assert_array_equal(res2.region, ["R:" + r for r in expected])
    np.testing.assert_allclose(res2.x, res.x, atol=0)


def test_surface_argument_overrides_controller_s():
    surf = SlidingSurface(lam=3.0)
    res = simulate(OneLinkRobot.section5(), identity_actuator(), ScriptedController({}),
                   [0.4, 0.1], 0.2, surface=surf)
    np.testing.assert_allclose(res.s, res.x[:, 1] + 3.0 * res.x[:, 0])
    res2 = simulate(OneLinkRobot.section5(), identity_actuator(), ScriptedController({}),
                    [0.4, 0.1], 0.2, surface=lambda x: 7.0)
    assert np.all(res2.s == 7.0)
    res3 = simulate(OneLinkRobot.section5(), identity_actuator(), ScriptedController({}),
                    [0.4, 0.1], 0.2)
    np.testing.assert_allclose(res3.s, res3.x[:, 1] + 2.0 * res3.x[:, 0])


def test_divergence_stops_the_run():
    unstable = MassSpringDamper(k=-4.0, c=0.0)  # eigenvalues ±2
    res = simulate(unstable, identity_actuator(), PDController(0.0, 0.0), [1.0, 0.0], 10.0,
                   control_period=1e-2, max_state=1e3)
    assert res.diverged
    assert len(res) < 1001
    assert np.all(np.abs(res.x) <= 1e3)
    # x = (cosh 2t, 2 sinh 2t): x2 passes 1e3 at t* = asinh(500)/2 = 3.454; the last
    # recorded sample is the one before the period in which that happens
    t_star = math.asinh(500.0) / 2
    assert res.t[-1] < t_star <= res.t[-1] + 0.01 + 1e-12


def test_nan_state_counts_as_divergence():
    class NanAfterOne(MassSpringDamper):
        def zoh_kernel(self, steps):
            return lambda x, u: (x[0] + 0.1, math.nan if x[0] > 0.25 else x[1])

    res = simulate(NanAfterOne(1.0, 1.0), identity_actuator(), PDController(0.0, 0.0),
                   [0.0, 0.0], 1.0, control_period=0.01)
    assert res.diverged and len(res) == 4  # x1 = 0, .1, .2, .3; the next state has a nan
    assert np.all(np.isfinite(res.x))


def test_simulate_rejects_bad_inputs():
    plant = OneLinkRobot.section5()
    with pytest.raises(ValueError):
        simulate(plant, identity_actuator(), PDController(1, 1), [0.0, 0.0, 0.0], 1.0)
    with pytest.raises(ValueError):
        simulate(plant, identity_actuator(), PDController(1, 1), [NAN, 0.0], 1.0)
    with pytest.raises(ValueError):
        simulate(plant, identity_actuator(), PDController(1, 1), [0.0, 0.0], -1.0)
    with pytest.raises(ValueError):
        simulate(plant, identity_actuator(), PDController(1, 1), [0.0, 0.0], 1.0,
                 max_state=math.inf)


def test_sim_result_round_trip(tmp_path):
    res = simulate(OneLinkRobot.section5(), ExtendedHysteresis(HysteresisParams.section5()),
                   ScriptedController({3: NAN}), [0.3, 0.0], 0.05)
    path = tmp_path / "run.npz"
    np.savez(path, **res.to_dict())
    with np.load(path, allow_pickle=False) as data:
        back = SimResult.from_arrays(**{k: data[k] for k in data.files})
    for name in ("t", "x", "v", "u", "s", "theta", "v_r_max", "feasible", "nonfinite_v"):
        np.testing.assert_array_equal(getattr(back, name), getattr(res, name))
    np.testing.assert_array_equal(back.v_raw, res.v_raw)
    assert list(back.segment) == list(res.segment)
    assert list(back.region) == list(res.region)
    assert back.state_names == res.state_names and back.dt == res.dt
    minimal = SimResult.from_arrays(res.t, res.x, res.v, res.u)
    assert np.all(np.isnan(minimal.s)) and list(minimal.segment) == [""] * len(res)
    with pytest.raises(TypeError):
        SimResult.from_arrays(res.t, res.x, res.v, res.u, bogus=1)
    with pytest.raises(ValueError):
        SimResult.from_arrays(res.t, res.x, res.v[:-1], res.u)


# ------------------------------------------------------------------ baselines
def test_pd_controller_output():
    pd = PDController(kp=3.0, kd=0.5, x_ref=1.0, v_bias=0.2, v_max=2.0,
                      surface=SlidingSurface(2.0))
    out = pd.compute(np.array([1.5, -0.4]))
    assert out.v == pytest.approx(0.2 - 1.5 + 0.2)
    assert out.s == pytest.approx(-0.4 + 2.0 * 1.5)
    assert out.segment == "pd" and out.feasible
    assert pd.compute(np.array([10.0, 0.0])).v == -2.0  # clipped
    assert math.isnan(PDController(1.0, 1.0).compute(np.zeros(2)).s)


def test_classic_smc_reaches_the_layer_on_an_ideal_actuator():
    nominal = OneLinkRobot.section5()
    rho = nominal.relative_bounds(0.25)
    eta, eps = 2.0, 0.05
    surf = SlidingSurface(lam=5.0)
    rng = np.random.default_rng(0)
    for _ in range(3):
        true = nominal.perturbed(rng, 0.25)
        x0 = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1)])
        s0 = abs(surf.value(x0))
        smc = ClassicSMC(nominal, surf, rho, eta=eta, epsilon=eps)
        res = simulate(true, identity_actuator(), smc, x0, 4.0)
        assert set(res.segment) == {"smc"}
        inside = np.flatnonzero(np.abs(res.s) <= eps)
        assert inside.size, "never reached the boundary layer"
        # s s' <= -η |s| outside the layer: reached before (|s0| - ε) / η (+ sampling)
        assert res.t[inside[0]] <= max(0.0, (s0 - eps) / eta) + 0.01
        assert np.all(np.abs(res.s[inside[0]:]) <= eps * 1.05)
        assert abs(res.x[-1, 0]) < 0.02


def test_classic_smc_formula_and_validation():
    nominal = OneLinkRobot.section5()
    rho = {"alpha1": 0.1, "alpha2": 0.2, "alpha3": 0.3}
    surf = SlidingSurface(lam=4.0)
    x = np.array([0.3, -0.2])
    s = -0.2 + 4.0 * 0.3
    w = 4.0 * -0.2 + (-1.0 * -0.2 + 3.5 * 0.04 * math.cos(0.3) - 34.335 * math.sin(0.3))
    r_bound = 0.1 * 0.2 + 0.2 * 0.04 * math.cos(0.3) + 0.3 * math.sin(0.3)
    smc = ClassicSMC(nominal, surf, rho, eta=0.7, epsilon=2.0, actuator_gain=2.0)
    assert smc.compute(x).v == pytest.approx(-(w + (r_bound + 0.7) * s / 2.0) / 2.0)
    sign = ClassicSMC(nominal, surf, rho, eta=0.7, epsilon=0.0)
    assert sign.compute(x).v == pytest.approx(-(w + (r_bound + 0.7)))
    assert sign.compute(np.array([NAN, 0.0])).segment == "hold"
    for bad in ({"eta": 0.0}, {"epsilon": -1.0}, {"actuator_gain": 0.0}):
        with pytest.raises(ValueError):
            ClassicSMC(nominal, surf, rho, **bad)
    with pytest.raises(ValueError):
        ClassicSMC(nominal, surf, {"nope": 1.0})


# ------------------------------------------------------------------ Monte Carlo
def _make_run(draw):
    rng = np.random.default_rng(draw.seed)
    x0 = [rng.uniform(-0.5, 0.5), 0.0]
    ctrl = PDController(kp=60.0, kd=15.0, surface=SlidingSurface(5.0))
    res = simulate(draw.plant, ExtendedHysteresis(draw.hyst), ctrl, x0, 0.3,
                   control_period=1e-3, dt=5e-4)
    res.meta["x0"] = x0[0]
    return res


def _strip(runs):
    return [{k: v for k, v in r.items() if k != "run_wall"} for r in runs]


def _same(a, b):
    assert len(a) == len(b)
    for ra, rb in zip(a, b, strict=True):
        assert ra.keys() == rb.keys()
        for k in ra:
            va, vb = ra[k], rb[k]
            if isinstance(va, float) and math.isnan(va):
                assert isinstance(vb, float) and math.isnan(vb), k
            else:
                assert va == vb, k


def test_monte_carlo_is_reproducible_and_independent_of_workers():
    buf1, buf2 = io.StringIO(), io.StringIO()
    bar1, bar2 = ProgressBar(6, buf1), ProgressBar(6, buf2)
    one = monte_carlo(_make_run, 6, seed=3, workers=1, progress=bar1)
    two = monte_carlo(_make_run, 6, seed=3, workers=2, progress=bar2)
    _same(_strip(one.runs), _strip(two.runs))
    again = monte_carlo(_make_run, 6, seed=3, workers=2)
    _same(_strip(two.runs), _strip(again.runs))
    other = monte_carlo(_make_run, 6, seed=4, workers=1)
    assert one.column("plant.alpha1").tolist() != other.column("plant.alpha1").tolist()
    assert [r["index"] for r in two.runs] == list(range(6))
    for buf in (buf1, buf2):
        text = buf.getvalue()
        assert "6/6" in text and "0/6" in text and "(100%)" in text
    assert two.workers == 2 and two.wall_time > 0 and one.n == 6
    # metrics were computed, per run, with the run's own x0 recorded
    assert np.all(np.isfinite(one.column("total_variation")))
    np.testing.assert_allclose(one.column("initial_error"), np.abs(one.column("meta.x0")))


def test_monte_carlo_runs_in_worker_processes():
    parent = os.getpid()

    def run(draw):
        return {"pid": os.getpid(), "settling_time": 1.0, "final_error": 0.0}

    res = monte_carlo(run, 8, seed=0, workers=2, )
    pids = res.column("pid")
    assert np.all(pids != parent)
    local = monte_carlo(run, 3, seed=0, workers=1, )
    assert np.all(local.column("pid") == parent)


def test_monte_carlo_draws_respect_the_boxes():
    nominal = OneLinkRobot.section5()
    box = UncertaintyBox.relative(HysteresisParams.section5(), rel_m=0.15, rel_c=0.35)
    draws = default_draws(200, seed=9)
    nom = np.array(list(nominal.params().values()))
    for d in draws:
        rel = np.abs(np.array(list(d.plant.params().values())) - nom) / nom
        assert np.all(rel <= 0.25 + 1e-12)
        assert box.contains(d.hyst)
    assert len({d.seed for d in draws}) == 200
    # run i does not depend on how many runs are drawn
    short = default_draws(5, seed=9)
    assert [d.plant.params() for d in short] == [d.plant.params() for d in draws[:5]]
    assert [d.hyst for d in short] == [d.hyst for d in draws[:5]]
    spread = np.array([d.hyst.c_r for d in draws])
    assert spread.min() < 0.75 and spread.max() > 1.25  # ±35 % of ĉ_r = 1 used


def test_monte_carlo_records_errors_and_summarises():
    def run(draw):
        if draw.index == 2:
            raise RuntimeError("boom")
        return {"settling_time": math.inf if draw.index == 4 else float(draw.index),
                "final_error": 0.1 * draw.index, "diverged": False}

    res = monte_carlo(run, 6, seed=1, workers=2, )
    assert res.runs[2]["error"] == "RuntimeError: boom" and not res.runs[2]["success"]
    assert [r["success"] for r in res.runs] == [True, True, False, True, False, True]
    assert res.success_rate == pytest.approx(4 / 6)
    st = res.summary["settling_time"]
    assert st["n"] == 5 and st["n_finite"] == 4
    assert st["mean"] == pytest.approx(np.mean([0, 1, 3, 5]))
    assert st["worst"] == math.inf and st["worst_index"] == 4
    fe = res.summary["final_error"]
    assert fe["max"] == pytest.approx(0.5) and fe["p50"] == pytest.approx(0.3)
    assert len(res.failures()) == 2


def test_progress_bar_output():
    buf = io.StringIO()
    bar = ProgressBar(4, buf, label="runs", width=8, min_interval=0.0)
    for _ in range(4):
        bar.update()
    bar.close()
    text = buf.getvalue()
    assert "runs [--------] 0/4" in text
    assert "runs [####----] 2/4" in text
    assert "runs [########] 4/4 (100%)" in text
    assert text.count("4/4") == 1  # close() does not redraw the final state
    assert text.endswith("\n")


# ------------------------------------------------------------------ figures
@pytest.mark.slow
def test_figures_write_png_files(tmp_path):
    pytest.importorskip("matplotlib")
    from hyst_vsc_ros.plotting.figures import (
        compare_boundary_layer,
        four_panel,
        montecarlo_summary,
    )

    params = HysteresisParams.section5()
    res = simulate(OneLinkRobot.section5(), ExtendedHysteresis(params),
                   ScriptedController({}, kp=30.0, kd=3.0), [0.5, 0.0], 0.5)
    outs = [four_panel(res, params, tmp_path / "a" / "fig3.png", "Fig. 3"),
            four_panel(res.to_dict(), params, tmp_path / "fig3_dict.png"),
            compare_boundary_layer(res, res, params, tmp_path / "fig4.png"),
            montecarlo_summary([{"settling_time": 1.0, "final_error": 0.1},
                                {"settling_time": math.inf, "final_error": 0.2}],
                               tmp_path / "mc.png")]
    for out in outs:
        with open(out, "rb") as fh:
            assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
        assert out.stat().st_size > 10_000
    with pytest.raises(KeyError):
        four_panel({"t": res.t}, params, tmp_path / "bad.png")
