"""Remark 2.1: backlash and dead zone are special cases of the extended hysteresis.

The references are written here from their textbook definitions, not from the model:

* backlash (play operator) of slope m and band [c_l, c_r]:
  u_k = min(m (v_k - c_l), max(m (v_k - c_r), u_{k-1}));
* dead zone: u = m_s (v - c_r) for v >= c_r, u = m_i (v - c_l) for v <= c_l, 0 between.
"""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hyst_vsc_ros.core.batch import BatchHysteresis
from hyst_vsc_ros.core.hysteresis import ExtendedHysteresis, HysteresisError, HysteresisParams


def play_operator(m: float, c_l: float, c_r: float, u0: float, vs: list[float]) -> list[float]:
    out, u = [], u0
    for v in vs:
        u = min(m * (v - c_l), max(m * (v - c_r), u))
        out.append(u)
    return out


def dead_zone(m_s: float, m_i: float, c_l: float, c_r: float, v: float) -> float:
    if v >= c_r:
        return m_s * (v - c_r)
    if v <= c_l:
        return m_i * (v - c_l)
    return 0.0


finite = dict(allow_nan=False, allow_infinity=False)


@st.composite
def backlash_case(draw):
    m = draw(st.floats(0.1, 5.0))
    c_l = draw(st.floats(-3.0, 3.0))
    c_r = c_l + draw(st.floats(0.0, 3.0))  # a zero-width band is legal (u = m (v - c))
    # operating range: |u| <= 5 * 16 = 80, far below u_max = 1e3
    vs = draw(st.lists(st.floats(c_l - 10.0, c_r + 10.0, **finite), min_size=1, max_size=60))
    v0 = draw(st.floats(c_l - 10.0, c_r + 10.0))
    frac = draw(st.floats(0.0, 1.0))
    u0 = m * (v0 - c_r) + frac * m * (c_r - c_l)  # anywhere in the band at v0
    return m, c_l, c_r, v0, u0, vs


@settings(max_examples=300, deadline=None)
@given(backlash_case())
def test_backlash_equals_the_play_operator(case):
    m, c_l, c_r, v0, u0, vs = case
    p = HysteresisParams.backlash(m, c_l, c_r)
    assert (p.m_t, p.m_b, p.m_r, p.m_l) == (0.0, 0.0, m, m)
    act = ExtendedHysteresis(p, v0=v0, u0=u0)
    got = [act.step(v) for v in vs]
    want = play_operator(m, c_l, c_r, u0, vs)
    assert got == pytest.approx(want, abs=1e-9, rel=1e-12)
    # the batch form agrees too
    batch = BatchHysteresis([p], v0=v0, u0=u0)
    assert [float(batch.step(v)[0]) for v in vs] == pytest.approx(want, abs=1e-9, rel=1e-12)


def test_backlash_hand_computed_sequence():
    # m = 2, band [-1, 1]: dead travel of 2 in v at every reversal
    p = HysteresisParams.backlash(2.0, -1.0, 1.0)
    act = ExtendedHysteresis(p, v0=0.0, u0=0.0)
    vs = [0.5, 1.0, 2.0, 1.5, 0.0, -0.5, -1.0, 0.0, 1.0, 2.5]
    want = [0.0, 0.0, 2.0, 2.0, 2.0, 1.0, 0.0, 0.0, 0.0, 3.0]
    assert list(act.run(vs)) == pytest.approx(want, abs=1e-12)


def test_backlash_needs_an_ordered_band():
    with pytest.raises(HysteresisError, match="c_l <= c_r"):
        HysteresisParams.backlash(1.0, 1.0, -1.0)


def test_backlash_beyond_the_operating_range_saturates_on_t():
    # "c_t and c_b sufficiently large": with a small u_max the top t: u = 1 shows
    p = HysteresisParams.backlash(1.0, -0.5, 0.5, u_max=1.0)
    assert (p.v3, p.u3) == (pytest.approx(1.5), pytest.approx(1.0))
    act = ExtendedHysteresis(p, v0=0.0, u0=0.0)
    assert list(act.run([1.2, 1.4, 1.0, -1.0])) == pytest.approx(
        play_operator(1.0, -0.5, 0.5, 0.0, [1.2, 1.4, 1.0, -1.0]))  # |u| < u_max
    # from u = 2.5 > u_max, falling: the model starts from P3 on t, the play operator
    # stays at 2.5 until it meets l
    act = ExtendedHysteresis(p, v0=3.0)
    assert act.u == pytest.approx(2.5)
    assert act.step(1.0) == pytest.approx(1.0)
    assert play_operator(1.0, -0.5, 0.5, 2.5, [1.0]) == [1.5]


@st.composite
def dead_zone_case(draw):
    m_s = draw(st.floats(0.05, 5.0))
    m_i = draw(st.floats(0.05, 5.0))
    c_l = draw(st.floats(-3.0, 3.0))
    c_r = c_l + draw(st.floats(0.0, 3.0))
    # m_r, m_l only set zero-length segments; any positive value must give the same map
    m_r = draw(st.one_of(st.none(), st.floats(0.05, 10.0)))
    m_l = draw(st.one_of(st.none(), st.floats(0.05, 10.0)))
    vs = draw(st.lists(st.floats(c_l - 10.0, c_r + 10.0, **finite), min_size=1, max_size=60))
    v0 = draw(st.floats(c_l - 10.0, c_r + 10.0))
    return m_s, m_i, c_l, c_r, m_r, m_l, v0, vs


@settings(max_examples=300, deadline=None)
@given(dead_zone_case())
def test_dead_zone_equals_the_static_characteristic(case):
    m_s, m_i, c_l, c_r, m_r, m_l, v0, vs = case
    p = HysteresisParams.dead_zone(m_s, m_i, c_l, c_r, m_r=m_r, m_l=m_l)
    assert (p.c_t, p.c_b, p.m_t, p.m_b) == (0.0, 0.0, 0.0, 0.0)
    act = ExtendedHysteresis(p, v0=v0)  # Sigma_B is a curve: the only state at v0
    assert act.u == pytest.approx(dead_zone(m_s, m_i, c_l, c_r, v0), abs=1e-9)
    got = [act.step(v) for v in vs]
    want = [dead_zone(m_s, m_i, c_l, c_r, v) for v in vs]
    assert got == pytest.approx(want, abs=1e-9, rel=1e-12)
    batch = BatchHysteresis([p], v0=v0)
    assert [float(batch.step(v)[0]) for v in vs] == pytest.approx(want, abs=1e-9, rel=1e-12)


def test_dead_zone_has_no_memory_and_no_band():
    p = HysteresisParams.dead_zone(2.0, 0.5, -1.0, 1.0)
    for v in (-0.99, 0.0, 0.99):
        assert p.lower(v) == p.upper(v) == 0.0
    assert p.lower(3.0) == p.upper(3.0) == pytest.approx(4.0)
    assert p.lower(-3.0) == pytest.approx(-1.0)
    up = ExtendedHysteresis(p, v0=-5.0)
    down = ExtendedHysteresis(p, v0=5.0)
    for v in (0.5, 2.0, -0.3, -2.0, 1.5):
        assert up.step(v) == pytest.approx(down.step(v), abs=1e-12)
