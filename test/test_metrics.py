"""Metrics on synthetic signals with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hyst_vsc_ros.core.hysteresis import HysteresisParams, classify
from hyst_vsc_ros.core.metrics import (
    Metrics,
    classify_array,
    compute_metrics,
    control_effort,
    final_error,
    interior_depth,
    interior_fraction,
    interior_mask,
    max_error_tail,
    metrics_from_arrays,
    reaching_time,
    segment_usage,
    settling_time,
    total_variation,
)
from hyst_vsc_ros.core.simulate import SimResult
from hyst_vsc_ros.core.uncertainty import UncertaintyBox

P5 = HysteresisParams.section5()


# ------------------------------------------------------------------ settling time
@pytest.mark.parametrize("a, e0", [(1.0, 1.0), (3.0, -0.5), (0.7, 2.0)])
def test_settling_time_of_exponential_decay_is_ln50_over_a(a, e0):
    t = np.arange(0.0, 10.0 + 1e-12, 1e-3)
    e = e0 * np.exp(-a * t)
    assert settling_time(t, e) == pytest.approx(math.log(50.0) / a, abs=1e-6)
    # with an error offset by a set point
    assert settling_time(t, e + 0.3 - 0.3) == pytest.approx(math.log(50.0) / a, abs=1e-6)


def test_settling_time_absolute_band():
    t = np.linspace(0.0, 5.0, 5001)
    e = 0.5 * np.exp(-2.0 * t)
    assert settling_time(t, e, 0.05, absolute=True) == pytest.approx(
        math.log(10.0) / 2.0, abs=1e-6)


def test_settling_time_uses_the_last_exit_from_the_band():
    t = np.arange(0.0, 4.0, 0.01)
    e = np.where(t < 1.0, 1.0, 0.01)
    e = np.where((t >= 2.0) & (t < 3.0), -0.5, e)  # leaves the 2 % band again on [2, 3)
    got = settling_time(t, e)
    j = int(np.flatnonzero(t < 3.0)[-1])  # last sample outside the band
    # linear interpolation of |e| between 0.5 and 0.01 crossing 0.02
    assert got == pytest.approx(t[j] + (0.5 - 0.02) / (0.5 - 0.01) * 0.01, abs=1e-12)
    assert t[j] < got < t[j + 1]


def test_settling_time_edge_cases():
    t = np.linspace(0.0, 1.0, 11)
    assert settling_time(t, np.ones(11), 1.5, absolute=True) == 0.0  # never outside
    assert settling_time(t, np.ones(11), 0.5, absolute=True) == math.inf
    assert settling_time(t, np.zeros(11)) == 0.0
    grow = np.exp(t)
    assert settling_time(t, grow) == math.inf  # the last sample is outside
    nan_tail = np.r_[np.ones(10), np.nan]
    assert settling_time(t, nan_tail, 0.1, absolute=True) == math.inf
    with pytest.raises(ValueError):
        settling_time(t, np.ones(5))


def test_settling_time_of_constant_error_never_outside_relative_band():
    # |e| = |e0| at every sample: 1 <= 0.02 fails after t0, so it never settles
    t = np.linspace(0.0, 1.0, 11)
    e = np.r_[1.0, np.full(10, 1.0)]
    assert settling_time(t, e, 0.02) == math.inf
    # a step down to exactly 2 % at t=0.5 settles between the samples around it
    e2 = np.where(t < 0.5, 1.0, 0.02)
    assert 0.4 < settling_time(t, e2) <= 0.5


# ------------------------------------------------------------------ other scalars
def test_final_and_tail_errors():
    t = np.linspace(0.0, 5.0, 5001)
    e = -np.exp(-t)
    assert final_error(e) == pytest.approx(math.exp(-5.0))
    assert max_error_tail(t, e, 1.0) == pytest.approx(math.exp(-4.0), rel=1e-12)
    assert max_error_tail(t, e, 10.0) == pytest.approx(1.0)


def test_total_variation_of_square_wave():
    t = np.arange(0.0, 5.0, 1e-3)
    amp = 1.5
    v = amp * np.where(np.floor(t / 0.5) % 2 == 0, 1.0, -1.0)  # 10 half periods
    assert np.count_nonzero(np.diff(v)) == 9
    assert total_variation(v) == pytest.approx(9 * 2 * amp)
    assert total_variation(np.full(10, 3.0)) == 0.0
    assert total_variation(np.array([0.0, 1.0, -1.0, 2.0])) == pytest.approx(1 + 2 + 3)


@pytest.mark.parametrize("hold", ["zoh", "trapezoid"])
def test_control_effort_of_a_sine(hold):
    w, b, periods = 3.0, 2.0, 4
    t = np.linspace(0.0, periods * 2 * math.pi / w, 200001)
    u = b * np.sin(w * t)
    assert control_effort(t, u, hold) == pytest.approx(4 * periods * b / w, rel=1e-6)


def test_control_effort_zoh_is_exact_for_held_samples():
    t = np.array([0.0, 0.1, 0.3, 0.6])
    u = np.array([1.0, -2.0, 4.0, 100.0])  # the last sample is never held
    assert control_effort(t, u) == pytest.approx(0.1 + 0.4 + 1.2)
    assert control_effort(t, u, "trapezoid") == pytest.approx(
        0.1 * 1.5 + 0.2 * 3.0 + 0.3 * 52.0)
    with pytest.raises(ValueError):
        control_effort(t, u, "simpson")


# ------------------------------------------------------------------ interior Λ
def test_interior_fraction_on_hand_placed_points():
    # Section 5 loop at v=0: L = b(0) = -1, U = t(0) = 1; at v=1.2: L = r = 1, U = t = 1.84
    pts = [
        (0.0, 0.0, True),          # middle of the loop
        (0.0, -1.0, False),        # on b
        (0.0, 1.0, False),         # on t
        (0.0, 1.0 - 1e-9, False),  # within the tolerance of t
        (1.2, 1.0, False),         # on r
        (1.2, 1.5, True),          # inside, right part
        (2.0, P5.line("s", 2.0), False),   # on s (v >= v3)
        (-2.0, P5.line("i", -2.0), False),  # on i (v <= v4)
        (-0.5, 0.2, True),         # inside near l: U(-0.5) = min(0.65, 4) = 0.65
        (-0.5, 0.65, False),       # on t
    ]
    v = [p[0] for p in pts]
    u = [p[1] for p in pts]
    np.testing.assert_array_equal(interior_mask(P5, v, u), [p[2] for p in pts])
    assert interior_fraction(P5, v, u) == pytest.approx(3 / 10)


def test_interior_depth_on_hand_placed_points():
    # v=0: L=-1, U=1 (width 2); v=1.2: L=1, U=1.84 (width 0.84)
    v = [0.0, 0.0, 0.0, 0.0, 1.2, 2.0, 0.0]
    u = [0.0, 0.5, -1.0, 1.0, 1.01, P5.line("s", 2.0), -3.0]
    np.testing.assert_allclose(interior_depth(P5, v, u),
                               [0.5, 0.25, 0.0, 0.0, 0.01 / 0.84, 0.0, 0.0], atol=1e-12)


def test_interior_fraction_uses_the_given_true_parameters():
    true = P5.replace(c_b=-0.8)  # bottom line higher: (0, -0.9) is below it
    assert interior_fraction(P5, [0.0], [-0.9]) == 1.0
    assert interior_fraction(true, [0.0], [-0.9]) == 0.0
    # the tolerance: a point 1e-4 above b counts only if tol < 1e-4
    assert interior_fraction(P5, [0.0], [-1.0 + 1e-4], tol=1e-5) == 1.0
    assert interior_fraction(P5, [0.0], [-1.0 + 1e-4], tol=1e-3) == 0.0


def test_interior_mask_is_inside_classify_interior_and_classify_array_matches():
    rng = np.random.default_rng(2)
    box = UncertaintyBox.relative(P5)
    for params in [P5, *box.sample(5, 7)]:
        v = rng.uniform(params.v4 - 1, params.v3 + 1, 3000)
        u = rng.uniform(-3, 3, 3000)
        # put a third of the points exactly on a boundary
        on = rng.random(3000) < 0.33
        up = rng.random(3000) < 0.5
        u[on & up] = [params.upper(x) for x in v[on & up]]
        u[on & ~up] = [params.lower(x) for x in v[on & ~up]]
        labels = [classify(params, a, b) for a, b in zip(v, u, strict=True)]
        np.testing.assert_array_equal(classify_array(params, v, u), labels)
        mask = interior_mask(params, v, u)
        lab = np.array(labels)
        assert np.all(lab[mask] == "interior")
        inside = np.array([params.lower(a) < b < params.upper(a) for a, b in zip(v, u,
                                                                              strict=True)])
        np.testing.assert_array_equal(mask, inside & (lab == "interior"))
        assert mask.sum() > 100


# ------------------------------------------------------------------ segments, reaching
def test_segment_usage():
    counts, fracs = segment_usage(np.array(["i", "b", "b", "blend", "b"], dtype=object))
    assert counts == {"i": 1, "b": 3, "blend": 1}
    assert fracs == pytest.approx({"i": 0.2, "b": 0.6, "blend": 0.2})
    assert list(counts) == ["i", "b", "blend"]
    assert segment_usage([]) == ({}, {})


def test_reaching_time():
    t = np.arange(0.0, 2.0, 1e-3)
    s = 1.0 - t
    assert reaching_time(t, s, tol=0.1) == pytest.approx(0.9, abs=1.5e-3)
    # crossing between samples counts even if no sample is within the tolerance
    t2 = np.arange(6) * 0.1
    s2 = np.array([0.5, 0.4, 0.3, -0.3, 0.2, -0.1])
    assert reaching_time(t2, s2, tol=0.01) == pytest.approx(0.3)
    assert reaching_time(t2, np.full(6, 0.5), tol=0.01) == math.inf


# ------------------------------------------------------------------ Metrics
def _synthetic():
    t = np.arange(0.0, 5.0 + 1e-12, 1e-3)
    x1 = 0.5 + 1.0 * np.exp(-2.0 * t)  # regulates to x_ref = 0.5
    x = np.c_[x1, -2.0 * np.exp(-2.0 * t)]
    v = np.where(np.floor(t / 0.25) % 2 == 0, 0.0, 0.3)
    u = np.sin(2 * math.pi * t)
    s = 2.0 * np.exp(-2.0 * t) - 0.01
    seg = np.array(["r"] * 1000 + ["t"] * (len(t) - 1000), dtype=object)
    feasible = np.r_[np.zeros(10, bool), np.ones(len(t) - 10, bool)]
    return SimResult.from_arrays(t, x, v, u, s=s, segment=seg, feasible=feasible)


def test_compute_metrics_combines_the_functions():
    r = _synthetic()
    m = compute_metrics(r, P5, target=0.5, s_tol=1e-3)
    assert isinstance(m, Metrics)
    assert m.settling_time == pytest.approx(math.log(50.0) / 2.0, abs=1e-6)
    assert m.final_error == pytest.approx(math.exp(-10.0))
    assert m.max_error_tail == pytest.approx(math.exp(-8.0))
    assert m.total_variation == pytest.approx(20 * 0.3)  # 20 jumps on [0, 5] (t=5 included)
    assert m.control_effort == pytest.approx(10 / math.pi, rel=1e-5)
    assert m.interior_fraction == pytest.approx(interior_fraction(P5, r.v, r.u))
    assert m.mean_interior_depth == pytest.approx(np.mean(interior_depth(P5, r.v, r.u)))
    assert 0 < m.mean_interior_depth < 0.5
    assert m.reaching_time == pytest.approx(math.log(2.0 / 0.011) / 2.0, abs=1.5e-3)
    assert m.segment_counts == {"r": 1000, "t": len(r.t) - 1000}
    assert m.infeasible_fraction == pytest.approx(10 / len(r.t))
    assert m.initial_error == pytest.approx(1.0)
    assert m.duration == pytest.approx(5.0)
    d = m.as_dict()
    assert d["seg_count.r"] == 1000
    assert d["seg_frac.t"] == pytest.approx(1 - 1000 / len(r.t))
    assert "segment_counts" not in d and d["settling_time"] == m.settling_time


def test_metrics_from_arrays_region_fallback_and_divergence():
    t = np.linspace(0, 1, 5)
    region = np.array(["interior", "b", "interior", "s", "t"], dtype=object)
    m = metrics_from_arrays(t, np.zeros(5), np.zeros(5), np.zeros(5), region=region)
    assert m.interior_fraction == pytest.approx(0.4)
    assert math.isnan(m.reaching_time) and math.isnan(m.mean_interior_depth)
    m2 = metrics_from_arrays(t, np.zeros(5), np.zeros(5), np.zeros(5), diverged=True)
    assert m2.diverged and m2.settling_time == math.inf and m2.final_error == math.inf
    assert math.isnan(m2.interior_fraction)


def test_segment_usage_of_codes_equals_that_of_their_labels():
    from hyst_vsc_ros.core.laws import SEGMENT_CODES

    labels = np.array(["smc", "i", "b", "b", "blend", "b", "hold", "i"], dtype=object)
    codes = np.array([SEGMENT_CODES[s] for s in labels], dtype=np.int8)
    counts, fracs = segment_usage(codes)
    assert (counts, fracs) == segment_usage(labels)
    assert list(counts) == ["smc", "i", "b", "blend", "hold"]  # first appearance
    assert counts["b"] == 3 and fracs["i"] == 0.25
