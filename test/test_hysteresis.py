"""The extended hysteresis of Section 2.1: parameters, corners, Sigma_B and the map Phi_h.

Every expectation here is written independently of ``hyst_vsc_ros.core.hysteresis``: the
lines of eq. (3), the corner values of docs/paper-and-code.md for Section 5, and the paper's
intersection formulas v_u, v_g, v_d, v_h (v_h with the sign corrected as in docs/paper-and-code.md).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, event, given, settings
from hypothesis import strategies as st

from hyst_vsc_ros.core.hysteresis import (
    PARAM_NAMES,
    ExtendedHysteresis,
    HysteresisError,
    HysteresisParams,
)

SECTION5 = dict(m_r=5.0, m_l=8.0, m_t=0.7, m_b=0.5, m_s=1.0, m_i=1.0,
                c_r=1.0, c_t=1.0, c_l=-1.0, c_b=-1.0)
#: Section 5 with m_t and m_b swapped: the rising inner line can reach t (footnote 1).
SWAPPED = dict(SECTION5, m_t=0.5, m_b=0.7)


# ---------------------------------------------------------------- independent geometry
def lines(q: dict[str, float]) -> dict[str, callable]:
    """The six lines of eq. (3) for a parameter dict, c_s and c_i from the corners."""
    v3 = (q["m_r"] * q["c_r"] + q["c_t"]) / (q["m_r"] - q["m_t"])
    v4 = (q["m_l"] * q["c_l"] + q["c_b"]) / (q["m_l"] - q["m_b"])
    c_s = (q["m_t"] * v3 + q["c_t"]) - q["m_s"] * v3
    c_i = (q["m_b"] * v4 + q["c_b"]) - q["m_i"] * v4
    return {
        "r": lambda v: q["m_r"] * (v - q["c_r"]),
        "l": lambda v: q["m_l"] * (v - q["c_l"]),
        "t": lambda v: q["m_t"] * v + q["c_t"],
        "b": lambda v: q["m_b"] * v + q["c_b"],
        "s": lambda v: q["m_s"] * v + c_s,
        "i": lambda v: q["m_i"] * v + c_i,
    }


def from_corners(v4, u4, v3, u3, m_r, m_l, m_t, m_b, m_s=1.0, m_i=1.0) -> dict[str, float]:
    """Parameter dict whose lines l, b pass through P4 and r, t through P3."""
    return dict(m_r=m_r, m_l=m_l, m_t=m_t, m_b=m_b, m_s=m_s, m_i=m_i,
                c_r=v3 - u3 / m_r, c_t=u3 - m_t * v3, c_l=v4 - u4 / m_l, c_b=u4 - m_b * v4)


@st.composite
def loops(draw, order: str | None = None) -> HysteresisParams:
    """Random valid loops built from P4, P3 and slopes; ``order`` "b>t" or "t>b"."""
    lo_gap = 0.1
    m_t = draw(st.floats(0.0, 3.0))
    if order == "b>t":
        m_b = m_t + draw(st.floats(lo_gap, 3.0))
    elif order == "t>b":
        m_b = max(0.0, m_t - draw(st.floats(lo_gap, 3.0)))
        assume(m_t - m_b >= lo_gap)
    else:
        m_b = draw(st.floats(0.0, 3.0))
    top = max(m_t, m_b)
    m_r = top + draw(st.floats(lo_gap, 8.0))
    m_l = top + draw(st.floats(lo_gap, 8.0))
    v4 = draw(st.floats(-3.0, 1.0))
    dv = draw(st.floats(0.2, 4.0))
    u4 = draw(st.floats(-3.0, 3.0))
    # the diagonal P4-P3 must have a slope in [max(m_t, m_b), min(m_r, m_l)]
    frac = draw(st.floats(0.05, 0.95))
    k = top + frac * (min(m_r, m_l) - top)
    q = from_corners(v4, u4, v4 + dv, u4 + k * dv, m_r, m_l, m_t, m_b,
                     draw(st.floats(0.05, 5.0)), draw(st.floats(0.05, 5.0)))
    try:
        return HysteresisParams(**q)
    except HysteresisError:
        assume(False)
        raise


def interior_state(draw, p: HysteresisParams) -> tuple[float, float]:
    """A state strictly inside Lambda, drawn with hypothesis."""
    v0 = p.v4 + draw(st.floats(0.05, 0.95)) * (p.v3 - p.v4)
    lo = max(p.m_b * v0 + p.c_b, p.m_r * (v0 - p.c_r))
    hi = min(p.m_t * v0 + p.c_t, p.m_l * (v0 - p.c_l))
    assume(hi - lo > 1e-3)
    return v0, lo + draw(st.floats(0.05, 0.95)) * (hi - lo)


# ---------------------------------------------------------------- validation
def test_valid_section5_values_are_stored_as_floats():
    p = HysteresisParams(**{k: int(v) if v == int(v) else v for k, v in SECTION5.items()})
    assert p.as_dict() == SECTION5
    assert all(isinstance(getattr(p, k), float) for k in PARAM_NAMES)
    assert list(p.as_array()) == [SECTION5[k] for k in PARAM_NAMES]
    assert HysteresisParams.section5() == p
    assert HysteresisParams.from_mapping(SECTION5) == p


@pytest.mark.parametrize("name", PARAM_NAMES)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_parameter_is_rejected_by_name(name, bad):
    with pytest.raises(HysteresisError, match=rf"^{name} must be finite"):
        HysteresisParams(**dict(SECTION5, **{name: bad}))


def test_non_numeric_parameter_is_rejected_by_name():
    with pytest.raises(HysteresisError, match=r"^c_t must be a real number"):
        HysteresisParams(**dict(SECTION5, c_t="one"))


@pytest.mark.parametrize("name", ["m_s", "m_i"])
@pytest.mark.parametrize("bad", [0.0, -0.5])
def test_m_s_m_i_must_be_positive(name, bad):
    with pytest.raises(HysteresisError, match=rf"^{name} must be > 0"):
        HysteresisParams(**dict(SECTION5, **{name: bad}))


@pytest.mark.parametrize("name", ["m_t", "m_b"])
def test_m_t_m_b_must_be_nonnegative_and_zero_is_allowed(name):
    with pytest.raises(HysteresisError, match=rf"^{name} must be >= 0"):
        HysteresisParams(**dict(SECTION5, **{name: -1e-3}))
    assert getattr(HysteresisParams(**dict(SECTION5, **{name: 0.0})), name) == 0.0


@pytest.mark.parametrize("name", ["m_r", "m_l"])
@pytest.mark.parametrize("value", [0.7, 0.6, 0.0])
def test_r_and_l_must_be_steeper_than_t_and_b(name, value):
    # m_t = 0.7 in SECTION5: slopes <= 0.7 leave r or l parallel to / flatter than t
    pattern = rf"^{name} must (exceed m_t and m_b|be > 0)"
    with pytest.raises(HysteresisError, match=pattern):
        HysteresisParams(**dict(SECTION5, **{name: value}))


@pytest.mark.parametrize(
    ("slopes", "diag", "needed"),
    [
        # (m_r, m_l, m_t, m_b), slope of the diagonal P4-P3, violated inequality
        ((5.0, 8.0, 0.9, 0.3), 0.6, "v4 <= v1"),  # diagonal flatter than t: P1 left of P4
        ((5.0, 2.0, 0.3, 0.2), 3.0, "v1 <= v3"),  # steeper than l: P1 right of P3
        ((2.0, 5.0, 0.3, 0.2), 3.0, "v4 <= v2"),  # steeper than r: P2 left of P4
        ((5.0, 8.0, 0.3, 0.9), 0.6, "v2 <= v3"),  # flatter than b: P2 right of P3
    ],
)
def test_corner_order_violations_are_named(slopes, diag, needed):
    m_r, m_l, m_t, m_b = slopes
    q = from_corners(-1.0, -1.0, 1.0, -1.0 + 2.0 * diag, m_r, m_l, m_t, m_b)
    with pytest.raises(HysteresisError, match="corner order violated") as err:
        HysteresisParams(**q)
    assert needed in str(err.value)
    assert "do not form a hysteresis loop" in str(err.value)


def test_t_below_b_is_not_a_loop():
    with pytest.raises(HysteresisError, match="corner order violated"):
        HysteresisParams(**dict(SECTION5, c_t=-1.0, c_b=1.0))


def test_dead_zone_degenerate_loop_is_accepted():
    p = HysteresisParams.dead_zone(m_s=2.0, m_i=3.0, c_l=-0.5, c_r=0.25)
    assert (p.m_t, p.m_b, p.c_t, p.c_b) == (0.0, 0.0, 0.0, 0.0)
    assert p.v4 == p.v1 == -0.5 and p.v2 == p.v3 == 0.25
    assert p.u1 == p.u2 == p.u3 == p.u4 == 0.0
    # a dead zone with c_l > c_r is not one
    with pytest.raises(HysteresisError, match="corner order violated"):
        HysteresisParams.dead_zone(m_s=2.0, m_i=3.0, c_l=0.5, c_r=0.25)


def test_from_mapping_names_missing_and_unknown_keys():
    bad = dict(SECTION5)
    del bad["m_s"]
    bad["m_x"] = 1.0
    with pytest.raises(HysteresisError, match=r"missing \['m_s'\], unknown \['m_x'\]"):
        HysteresisParams.from_mapping(bad)


def test_replace_revalidates():
    p = HysteresisParams.section5()
    assert p.replace(m_r=6.0).m_r == 6.0
    with pytest.raises(HysteresisError, match="m_s must be > 0"):
        p.replace(m_s=0.0)


# ---------------------------------------------------------------- corners and offsets
def test_section5_corners_match_published_values():
    p = HysteresisParams.section5()
    published = {"v1": -0.9589, "v2": 0.8889, "v3": 1.3953, "v4": -1.2,
                 "u1": 0.3288, "u2": -0.5556, "u3": 1.9767, "u4": -1.6}
    for name, value in published.items():
        assert round(getattr(p, name), 4) == value, name
    assert p.corners() == {"P1": (p.v1, p.u1), "P2": (p.v2, p.u2),
                           "P3": (p.v3, p.u3), "P4": (p.v4, p.u4)}
    # exact rational values: v1 = -7/7.3, v2 = 4/4.5, v3 = 6/4.3, v4 = -9/7.5
    assert p.v1 == pytest.approx(-70 / 73, rel=1e-15)
    assert p.v2 == pytest.approx(8 / 9, rel=1e-15)
    assert p.v3 == pytest.approx(60 / 43, rel=1e-15)
    assert p.v4 == pytest.approx(-1.2, rel=1e-15)


@pytest.mark.parametrize("q", [SECTION5, SWAPPED, dict(SECTION5, m_s=0.3, m_i=2.5)])
def test_corners_are_the_intersections_of_their_lines(q):
    p = HysteresisParams(**q)
    f = lines(q)
    for (va, ua), (a, b) in [((p.v1, p.u1), "lt"), ((p.v2, p.u2), "rb"),
                             ((p.v3, p.u3), "rt"), ((p.v4, p.u4), "lb")]:
        assert f[a](va) == pytest.approx(ua, abs=1e-12)
        assert f[b](va) == pytest.approx(ua, abs=1e-12)


@pytest.mark.parametrize("q", [SECTION5, SWAPPED, dict(SECTION5, m_s=0.3, m_i=2.5)])
def test_c_s_c_i_closed_forms(q):
    p = HysteresisParams(**q)
    v3 = (q["m_r"] * q["c_r"] + q["c_t"]) / (q["m_r"] - q["m_t"])
    v4 = (q["m_l"] * q["c_l"] + q["c_b"]) / (q["m_l"] - q["m_b"])
    # c_s = u3 - m_s v3 with u3 on t; the same point lies on r
    assert p.c_s == pytest.approx(q["m_t"] * v3 + q["c_t"] - q["m_s"] * v3, abs=1e-12)
    assert p.c_s == pytest.approx(q["m_r"] * (v3 - q["c_r"]) - q["m_s"] * v3, abs=1e-12)
    assert p.c_i == pytest.approx(q["m_b"] * v4 + q["c_b"] - q["m_i"] * v4, abs=1e-12)
    assert p.c_i == pytest.approx(q["m_l"] * (v4 - q["c_l"]) - q["m_i"] * v4, abs=1e-12)
    # s and i are continuous with the loop at P3 and P4
    assert p.line("s", p.v3) == pytest.approx(p.u3, abs=1e-12)
    assert p.line("i", p.v4) == pytest.approx(p.u4, abs=1e-12)


def test_section5_offsets_with_unit_m_s_m_i():
    p = HysteresisParams.section5()
    assert p.c_s == pytest.approx(1.9767441860465116 - 1.3953488372093024, abs=1e-12)
    assert p.c_i == pytest.approx(-1.6 + 1.2, abs=1e-12)
    assert p.slope_offset("r") == (5.0, -5.0)
    assert p.slope_offset("l") == (8.0, 8.0)
    with pytest.raises(KeyError):
        p.slope_offset("x")


# ---------------------------------------------------------------- initial states
@pytest.mark.parametrize(("v0", "u0"), [(0.0, 1.5), (0.0, -2.0), (2.0, 0.0), (-2.0, 0.0)])
def test_initial_state_outside_sigma_b_is_rejected(v0, u0):
    with pytest.raises(HysteresisError, match="outside Sigma_B"):
        ExtendedHysteresis(HysteresisParams.section5(), v0=v0, u0=u0)


def test_initial_state_projection_rule():
    q = SECTION5
    p = HysteresisParams(**q)
    f = lines(q)
    # inside [v4, v3]: u is clipped onto [max(b, r), min(l, t)] at the same v
    for v0 in (-1.1, -0.5, 0.0, 0.95, 1.3):
        lo, hi = max(f["b"](v0), f["r"](v0)), min(f["l"](v0), f["t"](v0))
        above = ExtendedHysteresis(p, v0=v0, u0=hi + 5.0, project=True)
        below = ExtendedHysteresis(p, v0=v0, u0=lo - 5.0, project=True)
        inside = ExtendedHysteresis(p, v0=v0, u0=0.3 * lo + 0.7 * hi, project=True)
        assert above.state == (v0, pytest.approx(hi, abs=1e-12))
        assert below.state == (v0, pytest.approx(lo, abs=1e-12))
        assert inside.u == 0.3 * lo + 0.7 * hi  # inside: unchanged
    # outside [v4, v3]: onto the half lines s and i
    assert ExtendedHysteresis(p, v0=2.5, u0=-9.0, project=True).u == pytest.approx(f["s"](2.5))
    assert ExtendedHysteresis(p, v0=-2.5, u0=9.0, project=True).u == pytest.approx(f["i"](-2.5))


def test_default_initial_output_is_midpoint_of_sigma_b():
    f = lines(SECTION5)
    act = ExtendedHysteresis(HysteresisParams.section5(), v0=0.2)
    expect = 0.5 * (max(f["b"](0.2), f["r"](0.2)) + min(f["l"](0.2), f["t"](0.2)))
    assert act.u == pytest.approx(expect, abs=1e-12)
    assert act.region() == "interior"
    assert ExtendedHysteresis(HysteresisParams.section5(), v0=3.0).u == pytest.approx(
        f["s"](3.0))


def test_non_finite_initial_state_is_rejected():
    p = HysteresisParams.section5()
    for v0, u0 in [(math.nan, 0.0), (math.inf, None), (0.0, math.nan)]:
        with pytest.raises(HysteresisError, match="finite"):
            ExtendedHysteresis(p, v0=v0, u0=u0)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_input_raises_and_keeps_state(bad):
    act = ExtendedHysteresis(HysteresisParams.section5(), v0=0.3)
    act.step(0.7)
    before = act.state
    with pytest.raises(HysteresisError, match="finite"):
        act.step(bad)
    assert act.state == before
    # the actuator still works afterwards, from the same state
    ref = ExtendedHysteresis(HysteresisParams.section5(), v0=before[0], u0=before[1])
    assert act.step(0.1) == ref.step(0.1)


# ---------------------------------------------------------------- the major loop
def _compress(labels):
    out = []
    for x in labels:
        if not out or out[-1] != x:
            out.append(x)
    return out


@pytest.mark.parametrize("q", [SECTION5, SWAPPED, dict(SECTION5, m_s=0.4, m_i=3.0)])
def test_major_loop_visits_the_boundaries_in_order(q):
    p = HysteresisParams(**q)
    f = lines(q)
    v4, v3 = p.v4, p.v3
    grid = np.linspace(v4 - 1.0, v3 + 1.0, 4001) + 1e-4 * math.pi  # no grid point on a corner
    act = ExtendedHysteresis(p, v0=grid[0])
    assert act.region() == "i"
    up = []
    for v in grid:
        u = act.step(v)
        up.append(act.region())
        # independent expectation: i, b, r, s
        if v <= p.v4:
            expect = f["i"](v)
        elif v <= p.v2:
            expect = f["b"](v)
        elif v <= p.v3:
            expect = f["r"](v)
        else:
            expect = f["s"](v)
        assert u == pytest.approx(expect, abs=1e-9), v
    assert _compress(up) == ["i", "b", "r", "s"]
    down = []
    for v in grid[::-1]:
        u = act.step(v)
        down.append(act.region())
        if v >= p.v3:
            expect = f["s"](v)
        elif v >= p.v1:
            expect = f["t"](v)
        elif v >= p.v4:
            expect = f["l"](v)
        else:
            expect = f["i"](v)
        assert u == pytest.approx(expect, abs=1e-9), v
    assert _compress(down) == ["s", "t", "l", "i"]


@pytest.mark.parametrize("q", [SECTION5, SWAPPED])
def test_outputs_at_corner_abscissas_are_the_corner_ordinates(q):
    p = HysteresisParams(**q)
    act = ExtendedHysteresis(p, v0=p.v4 - 2.0)
    for v, u in [(p.v4, p.u4), (p.v2, p.u2), (p.v3, p.u3)]:
        assert act.step(v) == pytest.approx(u, abs=1e-12)
    act.step(p.v3 + 2.0)
    for v, u in [(p.v3, p.u3), (p.v1, p.u1), (p.v4, p.u4)]:
        assert act.step(v) == pytest.approx(u, abs=1e-12)
    # section 5 published values, through the actuator
    if q is SECTION5:
        act = ExtendedHysteresis(p, v0=-3.0)
        assert act.step(0.8889) == pytest.approx(5.0 * (0.8889 - 1.0), abs=1e-12)
        assert round(act.step(p.v3), 4) == 1.9767
        act.step(3.0)
        assert round(act.step(p.v1), 4) == 0.3288


def test_region_labels_on_each_segment():
    p = HysteresisParams.section5()
    f = lines(SECTION5)
    cases = {"b": (0.0, f["b"](0.0)), "r": (1.2, f["r"](1.2)), "t": (0.0, f["t"](0.0)),
             "l": (-1.1, f["l"](-1.1)), "s": (2.0, f["s"](2.0)), "i": (-2.0, f["i"](-2.0)),
             "interior": (0.0, 0.0)}
    for label, (v, u) in cases.items():
        assert ExtendedHysteresis(p, v0=v, u0=u).region() == label


# ---------------------------------------------------------------- inner movement
@pytest.mark.parametrize("q", [SECTION5, SWAPPED])
@pytest.mark.parametrize("v0", [-0.8, 0.0, 0.9])
def test_inner_slopes_m_b_rising_and_m_t_falling(q, v0):
    p = HysteresisParams(**q)
    dv = 1e-3
    act = ExtendedHysteresis(p, v0=v0)  # midpoint: interior
    assert act.region() == "interior"
    u0 = act.u
    assert (act.step(v0 + dv) - u0) / dv == pytest.approx(q["m_b"], rel=1e-9)
    act = ExtendedHysteresis(p, v0=v0)
    assert (act.step(v0 - dv) - u0) / -dv == pytest.approx(q["m_t"], rel=1e-9)
    # a reversal inside the loop retraces nothing: it follows the other slope
    act = ExtendedHysteresis(p, v0=v0)
    act.step(v0 + dv)
    assert act.step(v0) == pytest.approx(u0 + (q["m_b"] - q["m_t"]) * dv, abs=1e-12)


def _phi(p, v0, u0, v):
    """Output of one monotone move, fresh actuator (no shared state)."""
    return ExtendedHysteresis(p, v0=v0, u0=u0).step(v)


def _check_departure(p, v0, u0, v_star, inner_slope, boundary, label, eps):
    """The path from (v0, u0) is on the inner line up to v_star and on ``boundary`` after."""
    inner = lambda v: u0 + inner_slope * (v - v0)  # noqa: E731
    before = v_star - math.copysign(eps, v_star - v0)
    after = v_star + math.copysign(eps, v_star - v0)
    assert _phi(p, v0, u0, before) == pytest.approx(inner(before), abs=1e-9)
    assert _phi(p, v0, u0, v_star) == pytest.approx(inner(v_star), abs=1e-9)
    assert _phi(p, v0, u0, v_star) == pytest.approx(boundary(v_star), abs=1e-9)
    u_after = _phi(p, v0, u0, after)
    assert u_after == pytest.approx(boundary(after), abs=1e-9)
    assert abs(u_after - inner(after)) > 0.05 * eps  # it left the inner line
    act = ExtendedHysteresis(p, v0=v0, u0=u0)
    act.step(after)
    assert act.region() == label


@pytest.mark.slow
@settings(max_examples=150, deadline=None)
@given(data=st.data(), order=st.sampled_from(["b>t", "t>b"]))
def test_rising_departure_matches_v_u_and_v_g(data, order):
    p = data.draw(loops(order))
    v0, u0 = interior_state(data.draw, p)
    q = p.as_dict()
    f = lines(q)
    eps = 1e-6
    c_u = u0 - q["m_b"] * v0
    v_u = (q["m_r"] * q["c_r"] + c_u) / (q["m_r"] - q["m_b"])
    if v_u < p.v3:
        v_star, boundary, label = v_u, f["r"], "r"
    else:
        assert q["m_b"] > q["m_t"]  # footnote 1
        v_star = (q["c_t"] - c_u) / (q["m_b"] - q["m_t"])  # v_g
        boundary, label = f["t"], "t"
    assume(v0 + 2 * eps < v_star < p.v3 - 2 * eps)
    event(f"{order}: rising leaves onto {label}")
    _check_departure(p, v0, u0, v_star, q["m_b"], boundary, label, eps)
    # rising_hit is where the rising input reaches the ascending boundary (r, or P3)
    hit = ExtendedHysteresis(p, v0=v0, u0=u0).rising_hit()
    assert hit == pytest.approx(v_u if label == "r" else p.v3, abs=1e-9)


@settings(max_examples=12, deadline=None, derandomize=True)
@given(data=st.data(), order=st.sampled_from(["b>t", "t>b"]))
def test_rising_departure_on_a_few_examples(data, order):
    """The fast tier's share of the slow test above: the closed-form rising moves (v_u,
    v_g) on 12 reproducible examples."""
    test_rising_departure_matches_v_u_and_v_g.hypothesis.inner_test(data, order)


@settings(max_examples=150, deadline=None)
@given(data=st.data(), order=st.sampled_from(["b>t", "t>b"]))
def test_falling_departure_matches_v_d_and_corrected_v_h(data, order):
    p = data.draw(loops(order))
    v0, u0 = interior_state(data.draw, p)
    q = p.as_dict()
    f = lines(q)
    eps = 1e-6
    c_d = u0 - q["m_t"] * v0
    v_d = (q["m_l"] * q["c_l"] + c_d) / (q["m_l"] - q["m_t"])
    if v_d > p.v4:
        v_star, boundary, label = v_d, f["l"], "l"
    else:
        assert q["m_t"] > q["m_b"]
        v_star = (c_d - q["c_b"]) / (q["m_b"] - q["m_t"])  # v_h, sign corrected
        boundary, label = f["b"], "b"
    assume(p.v4 + 2 * eps < v_star < v0 - 2 * eps)
    event(f"{order}: falling leaves onto {label}")
    _check_departure(p, v0, u0, v_star, q["m_t"], boundary, label, eps)
    hit = ExtendedHysteresis(p, v0=v0, u0=u0).falling_hit()
    assert hit == pytest.approx(v_d if label == "l" else p.v4, abs=1e-9)


def test_both_departure_kinds_occur_for_each_slope_order():
    """Cases for the four branches of f_i and f_d (footnote 1, docs/paper-and-code.md)."""
    f5 = lines(SECTION5)
    p5 = HysteresisParams(**SECTION5)  # m_t > m_b: falling may reach b, rising never t
    ps = HysteresisParams(**SWAPPED)  # m_b > m_t: rising may reach t, falling never b
    # Section 5, state just above b near P2: falling with slope 0.7 meets b at v_h
    v0, u0 = 0.8, f5["b"](0.8) + 0.01
    c_d = u0 - 0.7 * v0
    v_h = (c_d - (-1.0)) / (0.5 - 0.7)
    assert p5.v4 < v_h < v0
    assert _phi(p5, v0, u0, v_h - 0.01) == pytest.approx(f5["b"](v_h - 0.01), abs=1e-12)
    # the paper's printed v_h = (c_b - c_d)/(m_b - m_t) is the mirror image and is wrong
    v_h_paper = (-1.0 - c_d) / (0.5 - 0.7)
    assert v_h_paper == pytest.approx(-v_h)
    # between the two the path is already on b, no longer on the inner line
    mid = 0.5 * (v_h + v_h_paper)
    assert p5.v4 < v_h_paper < v_h
    assert _phi(p5, v0, u0, mid) == pytest.approx(f5["b"](mid), abs=1e-12)
    assert abs(_phi(p5, v0, u0, mid) - (u0 + 0.7 * (mid - v0))) > 0.1
    # swapped: state just below t near P1, rising with slope 0.7 meets t at v_g
    fs = lines(SWAPPED)
    v0, u0 = -0.9, fs["t"](-0.9) - 0.01
    c_u = u0 - 0.7 * v0
    v_g = (1.0 - c_u) / (0.7 - 0.5)
    assert v0 < v_g < ps.v3
    assert _phi(ps, v0, u0, v_g + 0.01) == pytest.approx(fs["t"](v_g + 0.01), abs=1e-12)
    act = ExtendedHysteresis(ps, v0=v0, u0=u0)
    act.step(v_g + 0.01)
    assert act.region() == "t"


def test_hits_on_boundary_states():
    p = HysteresisParams.section5()
    f = lines(SECTION5)
    on_r = ExtendedHysteresis(p, v0=1.2, u0=f["r"](1.2))
    assert on_r.rising_hit() == 1.2
    on_l = ExtendedHysteresis(p, v0=-1.0, u0=f["l"](-1.0))
    assert on_l.falling_hit() == -1.0
    on_s = ExtendedHysteresis(p, v0=2.0)
    assert on_s.rising_hit() == on_s.falling_hit() == 2.0
    # from t, falling first follows the inner line of slope m_t = t itself: still on t
    on_t = ExtendedHysteresis(p, v0=0.0, u0=f["t"](0.0))
    assert on_t.falling_hit() == 0.0
    c_u = f["t"](0.0) - 0.5 * 0.0
    assert on_t.rising_hit() == pytest.approx((5.0 * 1.0 + c_u) / (5.0 - 0.5))


def test_run_matches_repeated_step():
    p = HysteresisParams.section5()
    vs = [0.0, 1.0, -0.3, 2.0, -2.0, 0.4, 0.1, 0.6]
    a, b = ExtendedHysteresis(p, v0=0.2), ExtendedHysteresis(p, v0=0.2)
    assert list(a.run(vs)) == [b.step(v) for v in vs]
