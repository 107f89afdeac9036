"""The guaranteed working-point bound: v_r^max / v_l^min enclose the TRUE hit points.

Independent expectations: the exact hysteresis map (ExtendedHysteresis, BatchHysteresis)
driven by the same inputs as the estimator, from parameter sets drawn uniformly from the
box and from its vertices, with random initial outputs in Sigma_B (boundaries included);
a one-point box, where the bound must equal the exact hit of the one actuator; and a
brute-force upper envelope for the hull reduction.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hyst_vsc_ros import experiment
from hyst_vsc_ros.core.batch import BatchHysteresis, BatchParams
from hyst_vsc_ros.core.hysteresis import ExtendedHysteresis, HysteresisParams
from hyst_vsc_ros.core.uncertainty import UncertaintyBox
from hyst_vsc_ros.core.working_point import (
    BatchWorkingPointBound,
    WorkingPointBound,
    WorkingPointEstimator,
    make_estimator,
)
from hyst_vsc_ros.core.working_point_bound import _upper_hull
from hyst_vsc_ros.offline import Run

CONFIG = Path(__file__).resolve().parent.parent / "config"
S5 = HysteresisParams.section5()


def _config_box(name: str) -> UncertaintyBox:
    return experiment.uncertainty_box(Run.from_file(CONFIG / name).params["controller"])


BOXES = {
    "section5": UncertaintyBox.relative(S5, 0.15, 0.35),
    "small": UncertaintyBox.relative(S5, 0.03, 0.05),
    # m_t and m_b intervals overlap: states can leave b by falling and t by rising
    "crossed": UncertaintyBox.relative(S5.replace(m_t=0.55), 0.15, 0.35),
    # m_b > m_t everywhere: a state on b leaves it when the input falls
    "mirrored": UncertaintyBox.relative(S5.replace(m_t=0.5, m_b=0.7), 0.1, 0.35),
    "backlash": _config_box("backlash.yaml"),
    "deadzone": _config_box("deadzone.yaml"),
}


def _actuators(box: UncertaintyBox, v0: float, n_draws: int, n_vertices: int,
               seed: int) -> BatchHysteresis:
    """TRUE actuators from the box (uniform + vertices), initial u random in Sigma_B(v0)."""
    rng = np.random.default_rng(seed)
    sets = box.sample(n_draws, rng) + box.vertices(n_vertices, rng)
    params = BatchParams(sets)
    v = np.full(len(sets), v0)
    lo, hi = params.lower(v), params.upper(v)
    frac = rng.uniform(0.0, 1.0, len(sets))
    frac[::4], frac[1::4] = 0.0, 1.0  # exactly on the boundaries too
    return BatchHysteresis(params, v0, lo + frac * (hi - lo))


def _violations(box, vs, v0, est, n_draws=40, n_vertices=40, seed=0):
    """Per step, the largest amount by which a true hit lies outside [v_l^min, v_r^max]."""
    act = _actuators(box, v0, n_draws, n_vertices, seed)
    out = np.empty(len(vs))
    for k, v in enumerate(vs):
        act.step(v)
        est.update(v)
        out[k] = max(act.rising_hit().max() - est.v_r_max(),
                     est.v_l_min() - act.falling_hit().min())
    return out


@pytest.fixture(scope="module")
def fig3_inputs() -> np.ndarray:
    """The command sequence of a Fig. 3 run (2 s, nominal truth)."""
    return Run.from_file(CONFIG / "fig3.yaml", {"seed": -1}).simulate(2.0).v


def test_bound_holds_on_the_inputs_of_a_fig3_run(fig3_inputs):
    box = BOXES["section5"]
    excess = _violations(box, fig3_inputs, 0.0, WorkingPointBound(box, v0=0.0))
    assert excess.max() <= 0.0


def test_the_bank_is_not_a_bound_on_the_same_run(fig3_inputs):
    """The same actuators and inputs break the bank of nominal + 31 vertices."""
    box = BOXES["section5"]
    excess = _violations(box, fig3_inputs, 0.0, WorkingPointEstimator(box, 32, 0, 0.0, 0.0))
    assert (excess > 1e-6).mean() > 0.1  # most steps have some actuator outside
    assert excess.max() > 0.01


def _walk(seed: int, n: int = 1500) -> np.ndarray:
    """Small steps, large jumps and repeats across the whole loop and beyond."""
    rng = np.random.default_rng(seed)
    steps = np.where(rng.uniform(size=n) < 0.1, rng.normal(0, 1.5, n), rng.normal(0, 0.05, n))
    steps[rng.uniform(size=n) < 0.05] = 0.0
    return np.clip(np.cumsum(steps), -4.0, 4.0)


@pytest.mark.parametrize("name", sorted(BOXES))
@pytest.mark.parametrize("seed", [1, 2])
def test_bound_holds_for_random_inputs_on_every_box(name, seed):
    box = BOXES[name]
    v0 = float(np.random.default_rng(seed).uniform(-1.0, 1.0))
    est = WorkingPointBound(box, v0=v0)
    excess = _violations(box, _walk(seed), v0, est, 30, 30, seed)
    assert excess.max() <= 0.0


def test_without_the_lift_off_rules_the_bound_would_fail(fig3_inputs):
    """A state exactly on t (b) leaves it on a tiny rise (fall) when m_b < m_t (m_b > m_t)
    and its hit jumps by about v3 - v1 (v2 - v4).  Switching the rule off breaks the
    bound: on t with the Section 5 box and the Fig. 3 inputs, on b with m_b > m_t."""
    onto_b = np.concatenate([np.linspace(-2.0, 0.0, 40), -0.01 * np.arange(1, 20)])
    for name, vs, flag in (("section5", fig3_inputs, "lift_t"),
                           ("mirrored", onto_b, "lift_b")):
        box = BOXES[name]
        v0 = float(vs[0])
        for lift in (True, False):
            est = WorkingPointBound(box, v0=v0)
            assert getattr(est, flag)
            setattr(est, flag, lift)
            excess = _violations(box, vs, v0, est, 30, 30, 5)
            assert (excess.max() <= 0.0) if lift else (excess.max() > 0.1), (name, lift)


def test_one_point_box_gives_the_exact_hits_after_a_wipe_out():
    """With no uncertainty the bound must equal the one actuator's hit points once an
    excursion beyond v3 and below v4 has erased the initial uncertainty (before: a bound)."""
    box = UncertaintyBox(S5)
    vs = np.concatenate([np.linspace(0.0, 2.0, 50), np.linspace(2.0, -2.0, 80),
                         _walk(3, 800) * 0.6])
    est = WorkingPointBound(box)
    lo = ExtendedHysteresis(S5, 0.0, S5.lower(0.0))
    hi = ExtendedHysteresis(S5, 0.0, S5.upper(0.0))
    for k, v in enumerate(vs):
        lo.step(v)
        hi.step(v)
        est.update(v)
        r_true = max(lo.rising_hit(), hi.rising_hit())
        f_true = min(lo.falling_hit(), hi.falling_hit())
        assert r_true <= est.v_r_max() and f_true >= est.v_l_min()
        assert est.v_r_max() == pytest.approx(hi.rising_hit(), abs=1e-9)  # u0 = U is the worst
        if k >= 130:
            assert est.v_l_min() == pytest.approx(f_true, abs=1e-9)


def test_long_moves_end_on_the_boundary_the_bound_is_then_v():
    est = WorkingPointBound(BOXES["section5"])
    v3_hi, v4_lo = BOXES["section5"].bounds("v3")[1], BOXES["section5"].bounds("v4")[0]
    est.update(v3_hi + 0.5)
    assert est.v_r_max() == pytest.approx(v3_hi + 0.5, abs=1e-9)
    est.update(v4_lo - 0.5)
    assert est.v_l_min() == pytest.approx(v4_lo - 0.5, abs=1e-9)


def test_batch_equals_the_scalar_estimators_step_by_step():
    names = ["section5", "crossed", "backlash", "small"]
    scalars = [WorkingPointBound(BOXES[n], margin=0.01 * k, v0=0.1 * k)
               for k, n in enumerate(names)]
    rng = np.random.default_rng(4)
    for e in scalars:  # different histories before batching
        for v in rng.uniform(-2, 2, 5):
            e.update(v)
    batch = WorkingPointBound.batch(scalars)
    assert isinstance(batch, BatchWorkingPointBound) and len(batch) == 4
    for _ in range(300):
        v = rng.uniform(-3, 3, 4)
        same = rng.uniform(size=4) < 0.2  # some runs do not move
        v[same] = batch.v[same]
        batch.update(v)
        for k, e in enumerate(scalars):
            e.update(v[k])
        np.testing.assert_array_equal(batch.v_r_max(), [e.v_r_max() for e in scalars])
        np.testing.assert_array_equal(batch.v_l_min(), [e.v_l_min() for e in scalars])
    batch.reset(0.3)
    for e in scalars:
        e.reset(0.3)
    np.testing.assert_array_equal(batch.v_r_max(), [e.v_r_max() for e in scalars])


def test_margin_shifts_both_bounds_and_bad_input_is_rejected():
    box = BOXES["section5"]
    a, b = WorkingPointBound(box), WorkingPointBound(box, margin=0.2)
    for v in (0.3, -0.4, 1.0):
        a.update(v)
        b.update(v)
    assert b.v_r_max() - a.v_r_max() == pytest.approx(0.2)
    assert a.v_l_min() - b.v_l_min() == pytest.approx(0.2)
    with pytest.raises(ValueError, match="non-finite"):
        a.update(float("nan"))
    with pytest.raises(ValueError, match="margin"):
        WorkingPointBound(box, margin=-1.0)
    with pytest.raises(ValueError, match=r"working_point\.method"):
        make_estimator("median", box)
    assert isinstance(make_estimator("bank", box), WorkingPointEstimator)


def test_hull_reduction_equals_the_brute_force_envelope():
    rng = np.random.default_rng(9)
    for _ in range(50):
        lines = rng.normal(size=(rng.integers(1, 40), 2))
        lines[::3, 0] = lines[0, 0]  # repeated slopes
        hull = _upper_hull(np.unique(lines, axis=0))
        v = rng.uniform(-20, 20, 200)
        brute = (lines[:, :1] * v + lines[:, 1:]).max(axis=0)
        np.testing.assert_allclose((hull[:, :1] * v + hull[:, 1:]).max(axis=0), brute,
                                   rtol=0, atol=1e-12)


@pytest.mark.parametrize("law", ["theorem", "lemma"])
def test_batch_simulator_with_either_estimator_equals_the_scalar_simulator(law):
    """simulate_batch drives WorkingPointBound.batch (and the bank's batch) exactly as the
    scalar simulator drives the scalar estimators: the same x, v, u, v_r^max."""
    from hyst_vsc_ros.core.batch_sim import simulate_batch

    runs = [Run.from_file(CONFIG / name, {"seed": seed, "law": law,
                                          "working_point.method": method})
            for name in ("fig3.yaml", "fig4_switching.yaml", "backlash.yaml")
            for seed, method in ((1, "bound"), (2, "bank"), (3, "bound"))]
    objs = [r.build() for r in runs]
    batch = simulate_batch([o["plant"] for o in objs], [o["actuator"] for o in objs],
                           [o["law"] for o in objs], np.array([o["x0"] for o in objs]),
                           0.6, runs[0].control_period, runs[0].dt)
    for i, r in enumerate(runs):
        ref = r.simulate(0.6)
        got = batch.run(i)
        for name in ("x", "v", "u", "v_r_max", "v_l_min"):
            np.testing.assert_array_equal(getattr(got, name), getattr(ref, name), err_msg=name)
