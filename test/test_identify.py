"""Identification of the hysteresis: data with a known truth, the targets checked.

The truth is drawn from the paper's box (Section 5: m_j ±15 %, c_j ±35 % around the
nominal values; m_s = m_i = 1 ±15 %), the data are its exact map (eqs. 4-6) under the
excitation sequence, with or without bounded uniform noise.  Independent checks: the
vectorised map against the scalar ExtendedHysteresis, the LP box against closed forms,
the identified parameters against the truth.  The full targets (50 noiseless sets, 200
noise seeds per bound) are in test_identify_slow.py and bench/bench_identify.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from hyst_vsc_ros.core.excitation import ExcitationError, ExcitationSpec, excitation, waypoints
from hyst_vsc_ros.core.hysteresis import PARAM_NAMES, ExtendedHysteresis, HysteresisParams
from hyst_vsc_ros.core.identify import IdentifyError, identify
from hyst_vsc_ros.core.identify_box import BoxError, LineSet, line_set, parameter_box
from hyst_vsc_ros.core.identify_path import directions, labels, simulate_path
from hyst_vsc_ros.core.uncertainty import UncertaintyBox

PAPER_BOX = UncertaintyBox.relative(HysteresisParams.section5())
#: rho of config/fig3.yaml (the paper's box) per parameter
PAPER_RHO = {**{f"m_{j}": PAPER_BOX.rho_m[j] for j in "rltbsi"},
             **{f"c_{j}": PAPER_BOX.rho_c[j] for j in "rltb"}}
SPEC = ExcitationSpec.for_box(PAPER_BOX)  # 20 s at 1 kHz
T, V = excitation(SPEC)


def record(p: HysteresisParams, v: np.ndarray = V) -> np.ndarray:
    act = ExtendedHysteresis(p, float(v[0]))
    return simulate_path(p.as_array(), v, *act.state)


def rel_error(p: HysteresisParams, q: HysteresisParams) -> float:
    a, b = p.as_array(), q.as_array()
    return float(np.max(np.abs(a - b) / np.abs(b)))


# ------------------------------------------------------------------ the map, vectorised
@pytest.mark.parametrize("seed", range(4))
def test_vectorised_map_equals_the_scalar_actuator(seed):
    rng = np.random.default_rng(seed)
    p = PAPER_BOX.sample(1, seed)[0]
    # a random walk with plateaus (zero moves), reversals everywhere, excursions past the loop
    steps = rng.normal(0, 0.05, 3000) * (rng.random(3000) > 0.1)
    v = np.clip(np.cumsum(steps), -3, 3)
    v0 = float(rng.uniform(p.v4, p.v3))
    u0 = float(rng.uniform(p.lower(v0), p.upper(v0)))
    act = ExtendedHysteresis(p, v0, u0)
    expected = act.run(v)
    got = simulate_path(p.as_array(), v, v0, u0)
    assert np.max(np.abs(got - expected)) <= 1e-12 * (1 + np.max(np.abs(expected)))


def test_directions_of_zero_moves_follow_the_last_real_move():
    v = np.array([0.0, 0.0, 1.0, 1.0, 0.5, 0.5, 0.5, 2.0])
    assert directions(v, 0.0).tolist() == [1, 1, 1, 1, -1, -1, -1, 1]


# ------------------------------------------------------------------ excitation
def test_excitation_is_reproducible_covers_its_range_and_passes_every_corner_of_the_box():
    t, v = excitation(SPEC)
    assert len(t) == 20000 and t[1] - t[0] == pytest.approx(1e-3)
    assert np.array_equal(v, excitation(SPEC)[1])
    assert not np.array_equal(v, excitation(ExcitationSpec(**{**SPEC.as_dict(), "seed": 1}))[1])
    assert SPEC.v_min - 1e-12 <= v.min() and v.max() <= SPEC.v_max + 1e-12
    assert v.min() < PAPER_BOX.bounds("v4")[0] and v.max() > PAPER_BOX.bounds("v3")[1]
    # every ramp within the speed limits
    tw, vw = waypoints(SPEC)
    speed = np.abs(np.diff(vw)) / np.diff(tw)
    assert np.all(speed >= SPEC.speed_min * (1 - 1e-12))
    assert np.all(speed <= SPEC.speed_max * (1 + 1e-12))
    # reversals inside [v4, v3] of the nominal loop
    turns = vw[1:-1][np.sign(np.diff(vw[:-1])) != np.sign(np.diff(vw[1:]))]
    inside = (turns > SPEC.inner_min - 1e-12) & (turns < SPEC.inner_max + 1e-12)
    assert inside.sum() >= 20


def test_the_excitation_visits_every_line_of_every_true_actuator_of_the_box():
    for p in PAPER_BOX.vertices(8, seed=3):
        lab = labels(p.as_array(), V, record(p))
        counts = np.bincount(lab, minlength=7)
        assert np.all(counts[:6] > 50), (p, counts)


@pytest.mark.parametrize("change, rule", [
    ({"duration": 0.0}, "duration must be > 0"),
    ({"v_min": 3.0}, "v_min < v_max"),
    ({"inner_min": -5.0}, "v_min <= inner_min"),
    ({"speed_min": 30.0}, "speed_min <= speed_max"),
    ({"reversals": 0}, "reversals must be an integer >= 1"),
    ({"rate_hz": float("nan")}, "rate_hz must be finite"),
])
def test_invalid_excitation_specs_name_the_rule(change, rule):
    with pytest.raises(ExcitationError, match=rule):
        ExcitationSpec(**{**SPEC.as_dict(), **change})


# ------------------------------------------------------------------ the strip LPs
def test_line_set_of_two_points_is_the_closed_form_parallelogram():
    # |0 - c| <= d and |1 - (m + c)| <= d: c in [-d, d], m in [1 - 2d, 1 + 2d]
    d = 0.01
    s = line_set(np.array([0.0, 1.0]), np.array([0.0, 1.0]), d)
    assert s.m == pytest.approx((1 - 2 * d, 1 + 2 * d), abs=1e-8)
    assert s.c == pytest.approx((-d, d), abs=1e-8)
    # an outer bound: the solver's tolerance is padded outwards, never inwards
    assert s.m[0] <= 1 - 2 * d and s.m[1] >= 1 + 2 * d and s.c[0] <= -d and s.c[1] >= d


def test_line_set_contains_the_truth_and_shrinks_with_more_data():
    rng = np.random.default_rng(0)
    widths = []
    for n in (20, 200, 2000):
        v = rng.uniform(-1, 1, n)
        u = 2.0 * v + 0.5 + rng.uniform(-1e-2, 1e-2, n)
        s = line_set(v, u, 1e-2)
        assert s.m[0] <= 2.0 <= s.m[1] and s.c[0] <= 0.5 <= s.c[1]
        widths.append(s.m[1] - s.m[0])
    assert widths[0] > widths[1] > widths[2]


def test_line_set_refuses_inconsistent_samples():
    with pytest.raises(BoxError, match="no \\(slope, intercept\\)"):
        line_set(np.array([0.0, 1.0, 2.0]), np.array([0.0, 1.0, 0.0]), 0.01)


def test_parameter_box_divides_intervals_for_the_zero_crossings():
    sets = {j: LineSet((1.0, 2.0), (-1.0, 1.0), 10, 4) for j in "tbsi"}
    sets["r"] = LineSet((4.0, 5.0), (-6.0, -4.0), 10, 4)  # c_r = -c/m in [0.8, 1.5]
    sets["l"] = LineSet((8.0, 10.0), (8.0, 10.0), 10, 4)  # c_l in [-1.25, -0.8]
    box = parameter_box(sets)
    assert box["c_r"] == pytest.approx((0.8, 1.5))
    assert box["c_l"] == pytest.approx((-1.25, -0.8))
    assert box["m_r"] == (4.0, 5.0) and box["c_t"] == (-1.0, 1.0)


# ------------------------------------------------------------------ targets
@pytest.mark.parametrize("seed", range(3))
def test_noiseless_exciter_data_give_every_parameter_within_1e_6(seed):
    p = PAPER_BOX.sample(1, 100 + seed)[0]
    ident = identify(V, record(p))
    assert rel_error(ident.params, p) <= 1e-6
    assert np.max(np.abs(ident.residual)) <= 1e-9
    for line in "rltbsi":
        assert len(ident.samples(line)) >= 50


@pytest.mark.parametrize("delta", [1e-4, 1e-3, 1e-2])
@pytest.mark.parametrize("seed", range(2))
def test_with_bounded_noise_the_truth_is_inside_the_box(delta, seed):
    p = PAPER_BOX.sample(1, 200 + seed)[0]
    rng = np.random.default_rng(seed)
    u = record(p) + rng.uniform(-delta, delta, len(V))
    ident = identify(V, u, noise=delta)
    assert ident.contains(p), {k: (lo, getattr(p, k), hi) for k, (lo, hi) in ident.box.items()}
    box = ident.uncertainty_box()
    assert box.contains(p)
    if delta == 1e-3:  # 20 s: every half width <= 1/20 of the paper's rho
        for k, (lo, hi) in ident.box.items():
            assert 0.5 * (hi - lo) <= PAPER_RHO[k] / 20, k


def test_the_box_shrinks_as_the_data_grow():
    p = PAPER_BOX.sample(1, 300)[0]
    delta = 1e-2
    spec = ExcitationSpec.for_box(PAPER_BOX, duration=20.0)
    _, v = excitation(spec)
    u = record(p, v) + np.random.default_rng(5).uniform(-delta, delta, len(v))
    widths = []
    for n in (5000, 20000):
        ident = identify(v[:n], u[:n], noise=delta)
        assert ident.contains(p)
        widths.append(np.array([ident.box[k][1] - ident.box[k][0] for k in PARAM_NAMES]))
    assert np.all(widths[1] <= widths[0] * (1 + 1e-9))
    assert np.sum(widths[1]) < 0.8 * np.sum(widths[0])


# ------------------------------------------------------------------ refusals
def test_a_record_on_one_line_is_refused_naming_what_is_missing():
    p = HysteresisParams.section5()
    v = np.linspace(2.0, 3.0, 50)
    v = np.concatenate([v, v[::-1]])
    with pytest.raises(IdentifyError, match=r"single-valued .* all of it \(one line visited\)"):
        identify(v, record(p, v))


def test_a_record_without_the_lower_loop_names_lines_b_and_r():
    p = HysteresisParams.section5()
    v = np.concatenate([np.linspace(0, 2.5, 500), np.linspace(2.5, -2.2, 2000),
                        np.linspace(-2.2, -1.5, 100), np.linspace(-1.5, -2.2, 100)])
    with pytest.raises(IdentifyError, match="lines b and r are not visited: rising"):
        identify(v, record(p, v), prior=p)


def test_fewer_than_ten_samples_are_refused():
    with pytest.raises(IdentifyError, match="at least 10 samples"):
        identify(np.arange(9.0), np.arange(9.0))
