"""Invariants of the map Phi_h (eqs. 4-6) on random parameter sets and random inputs.

Parameter sets come from the Section 5 uncertainty box (15% on m_j, 35% on c_j, also
around the variant with m_t and m_b swapped), from wider random geometries built from the
corners P4, P3 and the slopes, and from the special cases of Remark 2.1.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from hyst_vsc_ros.core.batch import BatchHysteresis, BatchParams
from hyst_vsc_ros.core.hysteresis import (
    PARAM_NAMES,
    ExtendedHysteresis,
    HysteresisError,
    HysteresisParams,
)
from hyst_vsc_ros.core.uncertainty import UncertaintyBox

NOMINALS = (HysteresisParams.section5(),
            HysteresisParams.section5().replace(m_t=0.5, m_b=0.7),
            HysteresisParams.section5(m_s=0.3, m_i=2.0))
BOXES = tuple(UncertaintyBox.relative(n) for n in NOMINALS)
TOL = 1e-9


@st.composite
def box_params(draw) -> HysteresisParams:
    """A parameter set drawn from a Section 5 uncertainty box (UncertaintyBox.relative)."""
    box = draw(st.sampled_from(BOXES))
    lo, hi = box.interval
    values = {k: draw(st.floats(lo[k], hi[k])) for k in PARAM_NAMES}
    try:
        return HysteresisParams(**values)
    except HysteresisError:
        assume(False)
        raise


@st.composite
def wide_params(draw) -> HysteresisParams:
    """A wider random geometry: P4, P3 and slopes with the diagonal slope kept legal."""
    m_t = draw(st.floats(0.0, 3.0))
    m_b = draw(st.floats(0.0, 3.0))
    top = max(m_t, m_b)
    m_r = top + draw(st.floats(0.01, 8.0))
    m_l = top + draw(st.floats(0.01, 8.0))
    v4 = draw(st.floats(-3.0, 1.0))
    dv = draw(st.floats(0.01, 4.0))
    u4 = draw(st.floats(-3.0, 3.0))
    k = top + draw(st.floats(0.0, 1.0)) * (min(m_r, m_l) - top)  # edges included
    v3, u3 = v4 + dv, u4 + k * dv
    values = dict(m_r=m_r, m_l=m_l, m_t=m_t, m_b=m_b,
                  m_s=draw(st.floats(0.01, 5.0)), m_i=draw(st.floats(0.01, 5.0)),
                  c_r=v3 - u3 / m_r, c_t=u3 - m_t * v3, c_l=v4 - u4 / m_l, c_b=u4 - m_b * v4)
    try:
        return HysteresisParams(**values)
    except HysteresisError:
        assume(False)
        raise


@st.composite
def special_params(draw) -> HysteresisParams:
    c_l = draw(st.floats(-2.0, 1.0))
    c_r = c_l + draw(st.floats(0.0, 2.0))
    if draw(st.booleans()):
        return HysteresisParams.backlash(draw(st.floats(0.1, 4.0)), c_l, c_r,
                                         u_max=draw(st.floats(0.5, 5.0)))
    return HysteresisParams.dead_zone(draw(st.floats(0.1, 4.0)), draw(st.floats(0.1, 4.0)),
                                      c_l, c_r)


any_params = st.one_of(box_params(), wide_params(), special_params())


def span(p: HysteresisParams) -> tuple[float, float]:
    """An input range that covers the loop and both half lines."""
    w = p.v3 - p.v4 + 1.0
    return p.v4 - w, p.v3 + w


def inputs(p: HysteresisParams, min_size=1, max_size=40):
    lo, hi = span(p)
    return st.lists(st.floats(lo, hi), min_size=min_size, max_size=max_size)


def start_state(draw, p: HysteresisParams) -> tuple[float, float]:
    """A random state of Sigma_B (boundary included)."""
    lo, hi = span(p)
    v0 = draw(st.floats(lo, hi))
    frac = draw(st.sampled_from([0.0, 1.0]) | st.floats(0.0, 1.0))
    a, b = p.lower(v0), p.upper(v0)
    return v0, a + frac * (b - a)


# independent boundaries of Sigma_B (eq. 3 and the corners)
def sigma_b(p: HysteresisParams, v: float) -> tuple[float, float]:
    v3 = (p.m_r * p.c_r + p.c_t) / (p.m_r - p.m_t)
    v4 = (p.m_l * p.c_l + p.c_b) / (p.m_l - p.m_b)
    if v >= v3:
        u = p.m_s * (v - v3) + p.m_t * v3 + p.c_t
        return u, u
    if v <= v4:
        u = p.m_i * (v - v4) + p.m_b * v4 + p.c_b
        return u, u
    return (max(p.m_b * v + p.c_b, p.m_r * (v - p.c_r)),
            min(p.m_t * v + p.c_t, p.m_l * (v - p.c_l)))


def max_slope(p: HysteresisParams) -> float:
    return max(p.m_r, p.m_l, p.m_t, p.m_b, p.m_s, p.m_i)


def tol(p: HysteresisParams, *values: float) -> float:
    return TOL * (1.0 + max(abs(x) for x in values))


# ---------------------------------------------------------------- Sigma_B is invariant
@settings(max_examples=300, deadline=None)
@given(data=st.data(), p=any_params)
def test_output_stays_in_sigma_b(data, p):
    v0, u0 = start_state(data.draw, p)
    act = ExtendedHysteresis(p, v0=v0, u0=u0)
    for v in data.draw(inputs(p)):
        u = act.step(v)
        lo, hi = sigma_b(p, v)
        assert lo - tol(p, lo, hi) <= u <= hi + tol(p, lo, hi)
        assert act.region() in {"i", "b", "r", "s", "t", "l", "interior"}


# ---------------------------------------------------------------- rate independence
@settings(max_examples=300, deadline=None)
@given(data=st.data(), p=any_params)
def test_rate_independence_sub_moves(data, p):
    """Splitting each monotone move into monotone sub-moves changes nothing."""
    v0, u0 = start_state(data.draw, p)
    vs = data.draw(inputs(p, max_size=25))
    direct = ExtendedHysteresis(p, v0=v0, u0=u0)
    split = ExtendedHysteresis(p, v0=v0, u0=u0)
    prev = v0
    for v in vs:
        cuts = data.draw(st.lists(st.floats(0.0, 1.0), max_size=6))
        for c in sorted(cuts):  # monotone from prev to v
            split.step(prev + c * (v - prev))
        u_split = split.step(v)
        u_direct = direct.step(v)
        assert u_split == pytest.approx(u_direct, abs=tol(p, u_direct))
        prev = v


@settings(max_examples=100, deadline=None)
@given(data=st.data(), p=any_params)
def test_time_scaling_irrelevant_repeated_samples(data, p):
    """Holding the input (repeating samples) never changes the output."""
    v0, u0 = start_state(data.draw, p)
    vs = data.draw(inputs(p, max_size=20))
    a = ExtendedHysteresis(p, v0=v0, u0=u0)
    b = ExtendedHysteresis(p, v0=v0, u0=u0)
    for v in vs:
        ua = a.step(v)
        reps = data.draw(st.integers(1, 4))
        ub = [b.step(v) for _ in range(reps)]
        assert ub == [ua] * reps


# ---------------------------------------------------------------- continuity
@settings(max_examples=300, deadline=None)
@given(data=st.data(), p=any_params)
def test_continuity_in_v_lipschitz_by_max_slope(data, p):
    v0, u0 = start_state(data.draw, p)
    lo, hi = span(p)
    v = data.draw(st.floats(lo, hi))
    dv = data.draw(st.floats(-0.5, 0.5))
    ua = ExtendedHysteresis(p, v0=v0, u0=u0).step(v)
    ub = ExtendedHysteresis(p, v0=v0, u0=u0).step(v + dv)
    assert abs(ua - ub) <= max_slope(p) * abs(dv) + tol(p, ua, ub)


@settings(max_examples=200, deadline=None)
@given(data=st.data(), p=any_params)
def test_output_is_non_expansive_in_the_state(data, p):
    """Two states at the same v never drift apart under the same input."""
    v0, ua = start_state(data.draw, p)
    lo, hi = p.lower(v0), p.upper(v0)
    ub = lo + data.draw(st.floats(0.0, 1.0)) * (hi - lo)
    a = ExtendedHysteresis(p, v0=v0, u0=ua)
    b = ExtendedHysteresis(p, v0=v0, u0=ub)
    gap = abs(ua - ub)
    for v in data.draw(inputs(p)):
        new_gap = abs(a.step(v) - b.step(v))
        assert new_gap <= gap + tol(p, a.u, b.u)
        gap = new_gap


# ---------------------------------------------------------------- monotonicity, order
@settings(max_examples=300, deadline=None)
@given(data=st.data(), p=any_params)
def test_monotone_along_a_rising_and_a_falling_move(data, p):
    v0, u0 = start_state(data.draw, p)
    lo, hi = span(p)
    ups = sorted(data.draw(st.lists(st.floats(v0, hi), min_size=1, max_size=30)))
    act = ExtendedHysteresis(p, v0=v0, u0=u0)
    last = u0
    for v in ups:
        u = act.step(v)
        assert u >= last - tol(p, u, last)
        last = u
    # the end point of a longer rising move is never below that of a shorter one
    ends = [ExtendedHysteresis(p, v0=v0, u0=u0).step(v) for v in ups]
    assert all(b >= a - tol(p, a, b) for a, b in itertools.pairwise(ends))
    downs = sorted(data.draw(st.lists(st.floats(lo, act.v), min_size=1, max_size=30)),
                   reverse=True)
    last = act.u
    for v in downs:
        u = act.step(v)
        assert u <= last + tol(p, u, last)
        last = u


@settings(max_examples=300, deadline=None)
@given(data=st.data(), p=any_params)
def test_order_preservation(data, p):
    lo_v, hi_v = span(p)
    v0 = data.draw(st.floats(lo_v, hi_v))
    lo, hi = p.lower(v0), p.upper(v0)
    fa, fb = sorted(data.draw(st.lists(st.floats(0.0, 1.0), min_size=2, max_size=2)))
    a = ExtendedHysteresis(p, v0=v0, u0=lo + fa * (hi - lo))
    b = ExtendedHysteresis(p, v0=v0, u0=lo + fb * (hi - lo))
    assert a.u <= b.u
    for v in data.draw(inputs(p)):
        ua, ub = a.step(v), b.step(v)
        assert ua <= ub + tol(p, ua, ub)


# ---------------------------------------------------------------- batch == N scalars
@pytest.mark.slow
@settings(max_examples=150, deadline=None)
@given(data=st.data(), ps=st.lists(any_params, min_size=1, max_size=8))
def test_batch_equals_n_scalars(data, ps):
    n = len(ps)
    states = [start_state(data.draw, p) for p in ps]
    v0 = np.array([s[0] for s in states])
    u0 = np.array([s[1] for s in states])
    batch = BatchHysteresis(ps, v0=v0, u0=u0)
    scalars = [ExtendedHysteresis(p, v0=a, u0=b) for p, (a, b) in zip(ps, states, strict=True)]
    np.testing.assert_array_equal(batch.u, [s.u for s in scalars])
    k = data.draw(st.integers(1, 30))
    seqs = [data.draw(st.lists(st.floats(*span(p)), min_size=k, max_size=k)) for p in ps]
    for j in range(k):
        v = np.array([seqs[i][j] for i in range(n)])
        if data.draw(st.booleans()):  # sometimes hold some inputs still
            hold = np.array(data.draw(st.lists(st.booleans(), min_size=n, max_size=n)))
            v = np.where(hold, batch.v, v)
        out = batch.step(v)
        want = np.array([s.step(x) for s, x in zip(scalars, v, strict=True)])
        np.testing.assert_allclose(out, want, rtol=1e-13, atol=1e-13)
        np.testing.assert_array_equal(batch.v, [s.v for s in scalars])
        np.testing.assert_allclose(batch.rising_hit(), [s.rising_hit() for s in scalars],
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(batch.falling_hit(), [s.falling_hit() for s in scalars],
                                   rtol=1e-12, atol=1e-12)


@settings(max_examples=10, deadline=None, derandomize=True)
@given(data=st.data(), ps=st.lists(any_params, min_size=1, max_size=8))
def test_batch_equals_n_scalars_on_a_few_examples(data, ps):
    """The fast tier's share of the slow test above: batch hysteresis == scalar on 10
    reproducible examples."""
    test_batch_equals_n_scalars.hypothesis.inner_test(data, ps)


def test_batch_lower_upper_and_validation():
    ps = [b.nominal for b in BOXES] + [HysteresisParams.dead_zone(1.0, 2.0, -0.5, 0.5)]
    bp = BatchParams(ps)
    assert len(bp) == 4
    for v in np.linspace(-4.0, 4.0, 81):
        np.testing.assert_allclose(bp.lower(np.full(4, v)), [p.lower(v) for p in ps])
        np.testing.assert_allclose(bp.upper(np.full(4, v)), [p.upper(v) for p in ps])
    with pytest.raises(HysteresisError, match="at least one"):
        BatchParams([])
    # outside Sigma_B: rejected (naming the actuator) or projected like the scalar
    with pytest.raises(HysteresisError, match=r"initial state 1 .* outside Sigma_B"):
        BatchHysteresis(ps, v0=0.0, u0=np.array([0.0, 5.0, 0.0, 0.0]))
    batch = BatchHysteresis(ps, v0=0.0, u0=5.0, project=True)
    np.testing.assert_allclose(batch.u, [ExtendedHysteresis(p, 0.0, 5.0, project=True).u
                                         for p in ps])
    with pytest.raises(HysteresisError, match="finite"):
        BatchHysteresis(ps, v0=np.array([0.0, np.nan, 0.0, 0.0]))
    # a non-finite input leaves every state unchanged
    batch.step(0.5)
    v_before, u_before = batch.v.copy(), batch.u.copy()
    with pytest.raises(HysteresisError, match="finite"):
        batch.step(np.array([0.1, 0.2, np.inf, 0.3]))
    np.testing.assert_array_equal(batch.v, v_before)
    np.testing.assert_array_equal(batch.u, u_before)
    # step returns a copy
    out = batch.step(0.7)
    out[:] = 99.0
    assert not np.any(batch.u == 99.0)
