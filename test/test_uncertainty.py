"""Assumption 2.1: the uncertainty box, its exact worst-case corners and its sampling.

The worst cases are checked two independent ways: an enumeration of all 2^10 vertices of
the box written here (corners of docs/paper-and-code.md), and dense random sampling of the box
(interior, faces and edges), which must never exceed the bounds and must come close to
them.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hyst_vsc_ros.core.hysteresis import PARAM_NAMES, HysteresisParams
from hyst_vsc_ros.core.uncertainty import (
    OFFSET_KEYS,
    SLOPE_KEYS,
    UncertaintyBox,
    UncertaintyError,
)

SECTION5 = HysteresisParams.section5()
SWAPPED = SECTION5.replace(m_t=0.5, m_b=0.7)


# ---------------------------------------------------------------- independent formulas
def corners_and_offsets(q: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """v1..v4 (corners of docs/paper-and-code.md) and c_s = u3 - m_s v3, c_i = u4 - m_i v4."""
    v1 = (q["m_l"] * q["c_l"] + q["c_t"]) / (q["m_l"] - q["m_t"])
    v2 = (q["m_r"] * q["c_r"] + q["c_b"]) / (q["m_r"] - q["m_b"])
    v3 = (q["m_r"] * q["c_r"] + q["c_t"]) / (q["m_r"] - q["m_t"])
    v4 = (q["m_l"] * q["c_l"] + q["c_b"]) / (q["m_l"] - q["m_b"])
    u3 = q["m_r"] * (v3 - q["c_r"])  # on r (also on t)
    u4 = q["m_l"] * (v4 - q["c_l"])  # on l (also on b)
    return {"v1": v1, "v2": v2, "v3": v3, "v4": v4,
            "c_s": u3 - q["m_s"] * v3, "c_i": u4 - q["m_i"] * v4}


def box_limits(nominal: HysteresisParams, rho_m: dict, rho_c: dict):
    lo, hi = {}, {}
    for name in PARAM_NAMES:
        rho = rho_m.get(name[2:], 0.0) if name.startswith("m_") else rho_c.get(name[2:], 0.0)
        lo[name] = getattr(nominal, name) - rho
        hi[name] = getattr(nominal, name) + rho
    return lo, hi


def all_vertices(lo: dict, hi: dict) -> dict[str, np.ndarray]:
    picks = np.array(list(itertools.product((0, 1), repeat=len(PARAM_NAMES))), dtype=bool)
    assert picks.shape == (1024, 10)
    return {k: np.where(picks[:, j], hi[k], lo[k]) for j, k in enumerate(PARAM_NAMES)}


def dense_samples(lo: dict, hi: dict, n: int, rng: np.random.Generator):
    """Interior (uniform and arcsine, which crowds the faces) plus random box edges."""
    names = list(PARAM_NAMES)
    x = np.empty((3 * n, len(names)))
    x[:n] = rng.uniform(size=(n, len(names)))
    x[n:2 * n] = 0.5 - 0.5 * np.cos(np.pi * rng.uniform(size=(n, len(names))))
    edge = rng.integers(0, 2, size=(n, len(names))).astype(float)
    free = rng.integers(0, len(names), size=n)
    edge[np.arange(n), free] = rng.uniform(size=n)  # one coordinate free, others at bounds
    x[2 * n:] = edge
    return {k: lo[k] + x[:, j] * (hi[k] - lo[k]) for j, k in enumerate(names)}


BOXES = {
    "section5": UncertaintyBox.relative(SECTION5),
    "swapped": UncertaintyBox.relative(SWAPPED),
    "ms-mi": UncertaintyBox.relative(SECTION5.replace(m_s=0.4, m_i=2.5), 0.1, 0.2),
    "backlash": UncertaintyBox.relative(HysteresisParams.backlash(1.0, -0.5, 0.5, 2.0)),
    "partial": UncertaintyBox(SECTION5, {"r": 0.5, "t": 0.1}, {"l": 0.2}),
}


# ---------------------------------------------------------------- exact worst cases
@pytest.mark.parametrize("key", BOXES)
def test_corner_bounds_equal_enumeration_of_all_vertices(key):
    box = BOXES[key]
    lo, hi = box_limits(box.nominal, box.rho_m, box.rho_c)
    values = corners_and_offsets(all_vertices(lo, hi))
    bounds = box.corner_bounds()
    assert set(bounds) == {"v1", "v2", "v3", "v4"}
    for name, (b_lo, b_hi) in bounds.items():
        assert b_lo == pytest.approx(values[name].min(), rel=1e-12, abs=1e-12)
        assert b_hi == pytest.approx(values[name].max(), rel=1e-12, abs=1e-12)
        assert b_lo <= getattr(box.nominal, name) <= b_hi
    for seg in ("s", "i"):
        c_hat = getattr(box.nominal, f"c_{seg}")
        want = np.abs(values[f"c_{seg}"] - c_hat).max()
        assert box.offset_bound(seg) == pytest.approx(want, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("key", BOXES)
def test_corner_bounds_against_dense_sampling(key):
    box = BOXES[key]
    lo, hi = box_limits(box.nominal, box.rho_m, box.rho_c)
    values = corners_and_offsets(dense_samples(lo, hi, 100_000, np.random.default_rng(7)))
    for name, (b_lo, b_hi) in box.corner_bounds().items():
        width = b_hi - b_lo
        eps = 1e-12 * (1.0 + abs(b_lo) + abs(b_hi))
        sample = values[name]
        assert sample.min() >= b_lo - eps and sample.max() <= b_hi + eps  # never exceeded
        assert sample.min() - b_lo <= 0.02 * width + eps  # and approached closely
        assert b_hi - sample.max() <= 0.02 * width + eps
    for seg in ("s", "i"):
        rho = box.offset_bound(seg)
        dev = np.abs(values[f"c_{seg}"] - getattr(box.nominal, f"c_{seg}"))
        assert dev.max() <= rho + 1e-12 * (1.0 + rho)
        assert rho - dev.max() <= 0.02 * rho + 1e-12


@settings(max_examples=40, deadline=None)
@given(rel_m=st.floats(0.0, 0.3), rel_c=st.floats(0.0, 0.8),
       m_t=st.floats(0.0, 1.5), m_b=st.floats(0.0, 1.5), m_s=st.floats(0.2, 3.0))
def test_corner_bounds_exact_on_random_boxes(rel_m, rel_c, m_t, m_b, m_s):
    nominal = SECTION5.replace(m_t=m_t, m_b=m_b, m_s=m_s)
    box = UncertaintyBox.relative(nominal, rel_m, rel_c)
    lo, hi = box_limits(nominal, box.rho_m, box.rho_c)
    values = corners_and_offsets(all_vertices(lo, hi))
    for name, (b_lo, b_hi) in box.corner_bounds().items():
        assert b_lo == pytest.approx(values[name].min(), rel=1e-12, abs=1e-12)
        assert b_hi == pytest.approx(values[name].max(), rel=1e-12, abs=1e-12)
    got = {seg: box.offset_bound(seg) for seg in ("s", "i")}
    for seg in ("s", "i"):
        want = np.abs(values[f"c_{seg}"] - getattr(nominal, f"c_{seg}")).max()
        assert got[seg] == pytest.approx(want, rel=1e-12, abs=1e-12)
    # and no sampled point of the box exceeds them
    v = corners_and_offsets(dense_samples(lo, hi, 3000, np.random.default_rng(1)))
    for name, (b_lo, b_hi) in box.corner_bounds().items():
        eps = 1e-12 * (1.0 + abs(b_lo) + abs(b_hi))
        assert b_lo - eps <= v[name].min() and v[name].max() <= b_hi + eps


def test_bounds_also_for_derived_offsets_and_given_offsets():
    box = BOXES["section5"]
    assert box.offset_bound("t") == pytest.approx(0.35)
    assert box.offset_bound("b") == pytest.approx(0.35)
    lo, hi = box.bounds("c_s")
    assert lo <= SECTION5.c_s <= hi
    assert box.offset_bound("s") == pytest.approx(max(hi - SECTION5.c_s, SECTION5.c_s - lo))
    assert box.slope_bound("r") == pytest.approx(0.75)
    with pytest.raises(KeyError):
        box.offset_bound("x")


def test_zero_box_is_a_point():
    box = UncertaintyBox(SECTION5)
    for name, (lo, hi) in box.corner_bounds().items():
        assert lo == hi == pytest.approx(getattr(SECTION5, name))
    assert box.offset_bound("s") == 0.0 and box.offset_bound("i") == 0.0
    assert box.sample(3, seed=0) == [SECTION5] * 3


# ---------------------------------------------------------------- intervals, sampling
def test_relative_box_intervals():
    box = UncertaintyBox.relative(SECTION5, 0.15, 0.35)
    lo, hi = box.interval
    for name in PARAM_NAMES:
        x = getattr(SECTION5, name)
        rel = 0.15 if name.startswith("m_") else 0.35
        assert lo[name] == pytest.approx(x - rel * abs(x))
        assert hi[name] == pytest.approx(x + rel * abs(x))
    assert set(box.rho_m) == set(SLOPE_KEYS) and set(box.rho_c) == set(OFFSET_KEYS)


def test_sample_in_box_valid_and_reproducible():
    box = BOXES["section5"]
    lo, hi = box.interval
    draws = box.sample(300, seed=11)
    assert len(draws) == 300
    for p in draws:
        assert isinstance(p, HysteresisParams)
        for name in PARAM_NAMES:
            assert lo[name] <= getattr(p, name) <= hi[name]
        assert box.contains(p)
        for name, (b_lo, b_hi) in box.corner_bounds().items():
            assert b_lo - 1e-12 <= getattr(p, name) <= b_hi + 1e-12
    assert box.sample(300, seed=11) == draws
    assert box.sample(300, seed=12) != draws
    assert box.sample(5, seed=np.random.default_rng(3)) == box.sample(5, seed=3)
    # the draws spread over the box, not a single point
    m_r = np.array([p.m_r for p in draws])
    assert m_r.min() < lo["m_r"] + 0.1 * (hi["m_r"] - lo["m_r"])
    assert m_r.max() > hi["m_r"] - 0.1 * (hi["m_r"] - lo["m_r"])


def test_sample_gives_up_when_no_loop_in_the_box():
    # about half of this box has c_t so far below c_b that the lines form no loop
    wide = UncertaintyBox(SECTION5, {}, {"t": 30.0})
    draws = wide.sample(20, seed=0)  # rejection sampling copes
    assert all(p.c_t > -1.0 for p in draws)
    with pytest.raises(UncertaintyError, match="consecutive draws"):
        wide.sample(50, seed=0, max_tries=1)


def test_vertices_are_distinct_valid_vertices():
    box = BOXES["section5"]
    lo, hi = box.interval
    vs = box.vertices(50, seed=2)
    assert len(vs) == 50 and len(set(vs)) == 50
    for p in vs:
        for name in PARAM_NAMES:
            x = getattr(p, name)
            assert x == lo[name] or x == hi[name]
    assert box.vertices(50, seed=2) == vs


# ---------------------------------------------------------------- membership
@pytest.mark.parametrize("name", PARAM_NAMES)
@pytest.mark.parametrize("side", [-1, 1])
def test_check_names_the_parameter_outside(name, side):
    box = BOXES["section5"]
    lo, hi = box.interval
    edge = hi[name] if side > 0 else lo[name]
    outside = edge + side * 1e-3 * (1.0 + abs(edge))
    p = SECTION5.replace(**{name: outside})
    with pytest.raises(UncertaintyError, match=rf"true {name}=\S+ is outside"):
        box.check(p)
    assert not box.contains(p)
    # exactly on the edge is inside
    box.check(SECTION5.replace(**{name: edge}))


# ---------------------------------------------------------------- invalid boxes
@pytest.mark.parametrize(
    ("rho_m", "rho_c", "pattern"),
    [
        ({"t": -0.1}, {}, r"rho_m_t must be finite and >= 0"),
        ({}, {"l": -1.0}, r"rho_c_l must be finite and >= 0"),
        ({"r": float("nan")}, {}, r"rho_m_r must be finite"),
        ({}, {"b": float("inf")}, r"rho_c_b must be finite"),
        ({"s": 1.0}, {}, r"need m̂_s - rho_ms > 0"),
        ({"i": 1.5}, {}, r"need m̂_i - rho_mi > 0"),
        ({"t": 0.8}, {}, r"need m̂_t - rho_mt >= 0"),
        ({"b": 0.6}, {}, r"need m̂_b - rho_mb >= 0"),
        ({"r": 4.4}, {}, r"need min m_r > max\(m_t, m_b\)"),
        ({"l": 7.0, "t": 0.4}, {}, r"need min m_l > max\(m_t, m_b\)"),
        # max m_b = 0.8 > min m_r = 0.75 > m_t = 0.7: the bottom slope decides
        ({"b": 0.3, "r": 4.25}, {}, r"need min m_r > max\(m_t, m_b\)"),
    ],
)
def test_invalid_boxes_name_the_condition(rho_m, rho_c, pattern):
    with pytest.raises(UncertaintyError, match=pattern):
        UncertaintyBox(SECTION5, rho_m, rho_c)


def test_unknown_uncertainty_key():
    with pytest.raises(UncertaintyError, match=r"unknown uncertainty keys \['x'\]"):
        UncertaintyBox(SECTION5, {"x": 0.1})
    with pytest.raises(UncertaintyError, match=r"unknown uncertainty keys \['s'\]"):
        UncertaintyBox(SECTION5, {}, {"s": 0.1})  # c_s is derived, not free


def test_law_segment_usable():
    backlash = UncertaintyBox.relative(HysteresisParams.backlash(1.0, -0.5, 0.5))
    assert not backlash.law_segment_usable("t")
    assert not backlash.law_segment_usable("b")
    for seg in ("r", "l", "s", "i"):
        assert backlash.law_segment_usable(seg)
    section5 = BOXES["section5"]
    assert all(section5.law_segment_usable(seg) for seg in SLOPE_KEYS)
    # a box that reaches m_t = 0 makes t unusable
    assert not UncertaintyBox(SECTION5, {"t": 0.7}).law_segment_usable("t")
