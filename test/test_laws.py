"""Unit tests of the sliding-mode laws (Section 3) against independent expectations.

The central check is the sliding condition itself: for random states, random TRUE
plants and actuators drawn from the uncertainty boxes, the command of Theorem 3.1
(epsilon = 0) applied to the TRUE actuator and plant gives s * ds/dt < 0.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hyst_vsc_ros.core.hysteresis import ExtendedHysteresis, HysteresisParams
from hyst_vsc_ros.core.laws import (
    DOWN_SEGMENTS,
    UP_SEGMENTS,
    SlidingModeLaw,
    SlidingSurface,
    ThetaRule,
)
from hyst_vsc_ros.core.plants import OneLinkRobot
from hyst_vsc_ros.core.uncertainty import UncertaintyBox

NOMINAL_PLANT = OneLinkRobot.section5()
RHO_PLANT = {k: 0.25 * abs(v) for k, v in NOMINAL_PLANT.params().items()}


def make_law(box: UncertaintyBox, lam: float = 7.0, eps: float = 0.0, **kw) -> SlidingModeLaw:
    return SlidingModeLaw(plant=NOMINAL_PLANT, rho_plant=RHO_PLANT, box=box,
                          surface=SlidingSurface(lam), epsilon=eps, **kw)


def true_plant(rng: np.random.Generator) -> OneLinkRobot:
    p = NOMINAL_PLANT.params()
    return OneLinkRobot(**{k: v + rng.uniform(-RHO_PLANT[k], RHO_PLANT[k]) for k, v in p.items()})


def nominal_line_u(params: HysteresisParams, j: str, v: float) -> float:
    """u on line j written independently from eq. (3)."""
    return {
        "r": lambda: params.m_r * (v - params.c_r),
        "l": lambda: params.m_l * (v - params.c_l),
        "t": lambda: params.m_t * v + params.c_t,
        "b": lambda: params.m_b * v + params.c_b,
        "s": lambda: params.m_s * v + params.c_s,
        "i": lambda: params.m_i * v + params.c_i,
    }[j]()


BOXES = {
    "section5": UncertaintyBox.relative(HysteresisParams.section5(), 0.15, 0.35),
    "small": UncertaintyBox.relative(HysteresisParams.section5(), 0.03, 0.05),
}


@pytest.mark.parametrize("j", ["s", "i", "b", "t", "r", "l"])
def test_v_e_gives_the_equivalent_control_on_the_nominal_line(j):
    law = make_law(BOXES["section5"])
    rng = np.random.default_rng(0)
    for _ in range(50):
        w, r = rng.uniform(-30, 30), rng.uniform(0.2, 3.0)
        v_e, f_bar = law.v_e_and_f_bar(j, w, r, rho=rng.uniform(0, 5))
        assert nominal_line_u(BOXES["section5"].nominal, j, v_e) == pytest.approx(-w / r)
        assert f_bar > 0


@pytest.mark.parametrize("j", ["s", "i", "b", "t", "r", "l"])
def test_f_bar_bounds_the_true_line_error(j):
    """With v = v_e + Θ f̄, Θ > 1, the TRUE line gives r u + w > rho (and < -rho for -Θ).

    This is the inequality behind Lemma 3.1 and Theorem 3.1, checked on random TRUE
    parameter sets of the box (the derived c_s, c_i included).
    """
    box = BOXES["section5"]
    law = make_law(box)
    rng = np.random.default_rng(1)
    trues = box.sample(300, rng)
    for true in trues:
        w, r, rho = rng.uniform(-40, 40), rng.uniform(0.3, 2.0), rng.uniform(0, 3)
        v_e, f_bar = law.v_e_and_f_bar(j, w, r, rho)
        theta = 1.0 + 1e-9
        up = r * nominal_line_u(true, j, v_e + theta * f_bar) + w
        down = r * nominal_line_u(true, j, v_e - theta * f_bar) + w
        assert up >= rho - 1e-9
        assert down <= -rho + 1e-9


def test_paper_f_bar_r_term_is_not_a_bound_of_the_line_error_but_the_corrected_one_is():
    """docs/paper-and-code.md: the paper's |ĉ_k + rho_ck - v_e| term fails when v_e > ĉ_k.

    The quantity f̄_k must dominate is the error of the nominal line at v_e,
    |m_k (v_e - c_k) - m̂_k (v_e - ĉ_k)|, over the box; it is affine in c_k and in m_k,
    so its maximum is at a vertex, computed here by brute force.
    """
    nominal = HysteresisParams.section5()
    rm, rc = 1.0, 0.35
    box = UncertaintyBox(nominal, {"r": rm}, {"r": rc})
    m_hat, c_hat = nominal.m_r, nominal.c_r
    law = make_law(box)
    r, rho = 1.0, 0.0
    for w in (-40.0, -10.0, 0.0, 3.0, 20.0):
        v_e = c_hat - w / (r * m_hat)
        worst = max(abs(m * (v_e - c) - m_hat * (v_e - c_hat))
                    for m in (m_hat - rm, m_hat + rm) for c in (c_hat - rc, c_hat + rc))
        paper = (m_hat + rm) * rc + rm * abs(c_hat + rc - v_e)
        _, f_bar = law.v_e_and_f_bar("r", w, r, rho)
        corrected = f_bar * (m_hat - rm)  # = (m̂ + rho_m) rho_c + rho_m |ĉ - v_e| for r = 1
        assert corrected >= worst - 1e-12
        assert corrected == pytest.approx((m_hat + rm) * rc + rm * abs(c_hat - v_e))
        if v_e > c_hat + rc / 2:
            assert paper < worst, "the paper's term bounds the error only for v_e <= ĉ + ρ/2"


@pytest.mark.parametrize("box_name", ["section5", "small"])
def test_theorem_command_gives_sliding_condition_on_true_system(box_name):
    """Random states and histories: s * ds/dt < 0 for the TRUE actuator and plant."""
    box = BOXES[box_name]
    rng = np.random.default_rng(2)
    used = set()
    for trial in range(40):
        law = make_law(box, lam=rng.uniform(2, 10))
        true_h = box.sample(1, rng)[0]
        plant = true_plant(rng)
        act = ExtendedHysteresis(true_h, 0.0)  # u anywhere at v = 0: law assumes unknown
        for _ in range(30):
            x = rng.uniform([-1.5, -3.0], [1.5, 3.0])
            out = law.compute(x)
            assert out.feasible and math.isfinite(out.v)
            used.add(out.segment)
            u = act.step(out.v)
            s_dot = law.surface.grad(x) @ plant.f(x, u)
            assert out.s * s_dot < 0, (trial, x, out, u)
            assert act.region() != "interior"
    assert {"s", "i"} <= used
    if box_name == "small":
        assert used & {"b", "r", "t", "l"}, f"only {used} used"


def test_command_respects_working_point_and_robust_corners():
    box = BOXES["small"]
    law = make_law(box)
    corners = box.corner_bounds()
    rng = np.random.default_rng(3)
    limits_up = {"i": (-np.inf, corners["v4"][0]), "b": (corners["v4"][1], corners["v2"][0]),
                 "r": (corners["v2"][1], corners["v3"][0]), "s": (corners["v3"][1], np.inf)}
    limits_dn = {"s": (corners["v3"][1], np.inf), "t": (corners["v1"][1], corners["v3"][0]),
                 "l": (corners["v4"][1], corners["v1"][0]), "i": (-np.inf, corners["v4"][0])}
    for _ in range(300):
        x = rng.uniform([-1.5, -3.0], [1.5, 3.0])
        out = law.compute(x)
        if out.s < 0:
            lo, hi = limits_up[out.segment]
            assert out.v >= out.v_r_max
        else:
            lo, hi = limits_dn[out.segment]
            assert out.v <= out.v_l_min
        assert lo < out.v < hi
        assert out.theta > 1.0


def test_lemma_uses_only_the_half_lines():
    law = SlidingModeLaw.lemma(plant=NOMINAL_PLANT, rho_plant=RHO_PLANT, box=BOXES["small"],
                               surface=SlidingSurface(7.0))
    rng = np.random.default_rng(4)
    p = BOXES["small"].corner_bounds()
    for _ in range(200):
        out = law.compute(rng.uniform([-1.5, -3.0], [1.5, 3.0]))
        assert out.segment == ("s" if out.s < 0 else "i")
        assert (out.v > p["v3"][1]) if out.s < 0 else (out.v < p["v4"][0])


def test_case_selection_prefers_the_first_feasible_segment_in_the_theorem_order():
    """At a state where several segments are feasible the earliest in i,b,r,s is used."""
    box = BOXES["small"]
    law = make_law(box)
    rng = np.random.default_rng(5)
    for _ in range(200):
        x = rng.uniform([-1.5, -3.0], [1.5, 3.0])
        ds = law.surface.grad(x)
        w = float(ds @ NOMINAL_PLANT.h(x))
        r = float(ds @ NOMINAL_PLANT.g(x))
        rho = NOMINAL_PLANT.delta_bound(x, ds, RHO_PLANT)
        vr, vl = law.estimator.v_r_max(), law.estimator.v_l_min()
        out = law.compute(x)
        order = UP_SEGMENTS if out.s < 0 else DOWN_SEGMENTS
        for j in order[: order.index(out.segment)]:
            only_j = make_law(box, segments_up=(j,), segments_down=(j,))
            only_j.estimator = law.estimator  # same working point knowledge
            _v, seg, _, why = only_j.branch(out.s < 0, w, r, rho, vr, vl)
            assert seg == "hold" and "empty interval" in why


def test_backlash_box_never_uses_top_or_bottom():
    box = UncertaintyBox.relative(HysteresisParams.backlash(2.0, -0.5, 0.5, u_max=100.0))
    assert not box.law_segment_usable("t") and not box.law_segment_usable("b")
    law = make_law(box)
    rng = np.random.default_rng(6)
    segs = {law.compute(rng.uniform([-1, -2], [1, 2])).segment for _ in range(200)}
    assert segs <= {"r", "l"}, segs


def test_infeasible_branch_falls_back_to_holding_and_says_why():
    law = make_law(BOXES["section5"], segments_up=("b",), segments_down=("t",))
    law.reset(0.3)
    # far from the origin the equivalent control needs a large u: b and t are infeasible
    out = law.compute(np.array([1.4, 2.0]))
    assert out.segment == "hold" and not out.feasible
    assert out.v == 0.3
    assert "t:" in out.reason and "empty interval" in out.reason


def test_non_finite_state_holds_last_command():
    law = make_law(BOXES["section5"])
    first = law.compute(np.array([0.5, 0.0]))
    out = law.compute(np.array([np.nan, 0.0]))
    assert out.v == first.v and out.segment == "hold" and "non-finite" in out.reason


def test_boundary_layer_is_continuous_in_s_and_matches_branches_outside():
    box = BOXES["small"]
    eps = 0.2
    x1 = 0.3
    lam = 7.0
    vs = []
    s_values = np.linspace(-2 * eps, 2 * eps, 401)
    for s in s_values:
        law = make_law(box, lam=lam, eps=eps)
        vs.append(law.compute(np.array([x1, s - lam * x1])).v)
    vs = np.array(vs)
    # inside the layer v moves by at most a Lipschitz amount per step: no jump
    jumps = np.abs(np.diff(vs))
    assert jumps.max() < 20 * np.median(jumps) + 1e-6
    # outside the layer the boundary-layer law equals the switching law
    for s in (-0.35, 0.35):
        with_layer = make_law(box, lam=lam, eps=eps).compute(np.array([x1, s - lam * x1]))
        switching = make_law(box, lam=lam, eps=0.0).compute(np.array([x1, s - lam * x1]))
        assert with_layer.v == pytest.approx(switching.v)
        assert with_layer.segment == switching.segment


def test_theta_rules_pick_inside_the_interval():
    frac = ThetaRule("fraction", 0.25, 0.1)
    assert frac.pick(1.0, 3.0) == pytest.approx(1.5)
    assert frac.pick(2.0, math.inf) == pytest.approx(2.1)
    margin = ThetaRule("margin", 0.5, 0.1)
    assert margin.pick(1.0, 3.0) == pytest.approx(1.1)
    assert margin.pick(1.0, 1.1) == pytest.approx(1.05)
    with pytest.raises(ValueError, match="theta_fraction"):
        ThetaRule("fraction", 1.0)
    with pytest.raises(ValueError, match="theta_rule"):
        ThetaRule("middle")


def test_invalid_law_settings_are_rejected_with_the_condition():
    with pytest.raises(ValueError, match="lambda"):
        SlidingSurface(-1.0)
    with pytest.raises(ValueError, match="epsilon"):
        make_law(BOXES["small"], eps=-0.1)
    with pytest.raises(ValueError, match="rho_alpha1"):
        SlidingModeLaw(plant=NOMINAL_PLANT, rho_plant={"alpha1": -1.0}, box=BOXES["small"],
                       surface=SlidingSurface(1.0))


def test_working_point_bounds_equal_the_bank_extremes_of_the_batch_hits():
    """The estimator's fused computation equals max/min of BatchHysteresis hits."""
    from hyst_vsc_ros.core.batch import BatchHysteresis
    from hyst_vsc_ros.core.working_point import WorkingPointEstimator

    est = WorkingPointEstimator(BOXES["section5"], bank_size=16, seed=3, margin=0.0)
    ref = BatchHysteresis(est._params, np.full(len(est.u), est.v), est.u)
    rng = np.random.default_rng(7)
    for v in rng.uniform(-3, 3, 200):
        est.update(v)
        ref.step(v)
        assert est.v_r_max() == pytest.approx(ref.rising_hit().max(), abs=1e-12)
        assert est.v_l_min() == pytest.approx(ref.falling_hit().min(), abs=1e-12)


def test_working_point_bank_update_equals_the_general_batch_step():
    from hyst_vsc_ros.core.batch import BatchHysteresis
    from hyst_vsc_ros.core.working_point import WorkingPointEstimator

    est = WorkingPointEstimator(BOXES["section5"], bank_size=16, seed=3)
    ref = BatchHysteresis(est._params, np.full(len(est.u), est.v), est.u)
    rng = np.random.default_rng(8)
    for v in np.concatenate([rng.uniform(-3, 3, 300), np.repeat(0.4, 3)]):
        est.update(v)
        ref.step(v)
        np.testing.assert_array_equal(est.u, ref.u)
        assert np.all(ref.v == est.v)


@pytest.mark.parametrize("config", ["fig3.yaml", "fig4_switching.yaml",
                                    "mass_spring_damper.yaml"])
def test_scalar_path_gives_the_array_path_bit_for_bit(config):
    """compute() on (λ, 1) surfaces with hg2 plants skips numpy; every output field is
    the array path's, along a closed-loop-like sequence (the estimator is stateful),
    with non-finite states and the hold fallbacks included."""
    from pathlib import Path

    from hyst_vsc_ros import experiment
    from hyst_vsc_ros.io.yaml_config import load_params_file, node_params

    p = node_params(load_params_file(Path(__file__).parents[1] / "config" / config),
                    "controller")
    fast, slow = experiment.make_law(p), experiment.make_law(p)
    assert fast._scalar
    slow._scalar = False
    import dataclasses

    def same(a: object, b: object) -> bool:  # NaN equals NaN, nothing else is loosened
        return a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b))

    rng = np.random.default_rng(5)
    states = [tuple(float(v) for v in rng.normal(0.0, sd, 2))
              for sd in (0.01, 0.3, 2.0) for _ in range(700)]
    states[100] = (math.nan, 0.1)
    states[900] = (0.2, math.inf)
    holds = 0
    for x in states:
        a, b = fast.compute(x), slow.compute(np.array(x))
        holds += a.segment == "hold"
        for f in dataclasses.fields(a):
            assert same(getattr(a, f.name), getattr(b, f.name)), (x, f.name, a, b)
    assert holds >= 2 and fast.last_v == slow.last_v
