"""Closed-loop performance metrics, from a :class:`SimResult` or from plain arrays.

The array functions take numpy arrays only, so recorded ROS logs can use them too.
e = x1 - target is the regulation error of x1; each function's docstring gives its
rule: :func:`settling_time`, :func:`final_error`, :func:`max_error_tail` (errors),
:func:`total_variation` (chattering of the command), :func:`control_effort` (∫ |u| dt),
:func:`interior_depth`, :func:`interior_fraction` (use of the loop interior of the TRUE
actuator), :func:`segment_usage` (the law's segment labels), :func:`reaching_time`.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .hysteresis import HysteresisParams
from .laws import SEGMENT_CODES

__all__ = [
    "Metrics",
    "classify_array",
    "compute_metrics",
    "control_effort",
    "final_error",
    "interior_depth",
    "interior_fraction",
    "interior_mask",
    "max_error_tail",
    "metrics_from_arrays",
    "reaching_time",
    "segment_usage",
    "settling_time",
    "total_variation",
]


def _arr(a: Any) -> np.ndarray:
    return np.asarray(a, dtype=float).ravel()


def settling_time(t: Any, e: Any, band: float = 0.02, *, absolute: bool = False) -> float:
    """Time after which |e| stays within the band for the rest of the record.

    The band is ``band · |e(t0)|`` (relative, default 2 %) or ``band`` itself
    (``absolute=True``).  The crossing is located by linear interpolation of |e| between
    the last sample outside the band and the next one; ``t[0]`` if the record never
    leaves the band, ``inf`` if the last sample is outside it.  Same clock as t.
    """
    t, err = _arr(t), np.abs(_arr(e))
    if len(t) != len(err) or len(t) == 0:
        raise ValueError(f"t and e must have the same non-zero length ({len(t)}, {len(err)})")
    if not band >= 0:
        raise ValueError(f"band must be >= 0, got {band}")
    thr = band if absolute else band * err[0]
    outside = ~(err <= thr)  # nan counts as outside
    if not outside.any():
        return float(t[0])
    j = int(np.flatnonzero(outside)[-1])
    if j == len(t) - 1:
        return math.inf
    e0, e1 = err[j], err[j + 1]
    frac = (e0 - thr) / (e0 - e1) if math.isfinite(e0) and e0 > e1 else 1.0
    return float(t[j] + frac * (t[j + 1] - t[j]))


def final_error(e: Any) -> float:
    """|e| at the last sample."""
    return float(abs(_arr(e)[-1]))


def max_error_tail(t: Any, e: Any, window: float = 1.0) -> float:
    """max |e| over t >= t_end - window (a 1e-9 relative slack on the window start)."""
    t, err = _arr(t), np.abs(_arr(e))
    start = t[-1] - window - 1e-9 * max(1.0, abs(window))
    return float(np.max(err[t >= start]))


def total_variation(v: Any) -> float:
    """Σ |v_{k+1} - v_k|."""
    return float(np.sum(np.abs(np.diff(_arr(v)))))


def control_effort(t: Any, u: Any, hold: str = "zoh") -> float:
    """∫ |u| dt over the record.

    ``hold="zoh"`` (default): u_k held on [t_k, t_{k+1}), as in the simulation, so the
    integral is Σ |u_k| (t_{k+1} - t_k); ``"trapezoid"`` for a sampled continuous signal.
    """
    t, au = _arr(t), np.abs(_arr(u))
    if len(t) != len(au):
        raise ValueError("t and u must have the same length")
    if len(t) < 2:
        return 0.0
    dt = np.diff(t)
    if hold == "zoh":
        return float(np.sum(au[:-1] * dt))
    if hold == "trapezoid":
        return float(np.sum(0.5 * (au[:-1] + au[1:]) * dt))
    raise ValueError(f"hold must be 'zoh' or 'trapezoid', got {hold!r}")


def interior_mask(params: HysteresisParams, v: Any, u: Any, tol: float = 1e-6) -> np.ndarray:
    """Boolean mask: (v_k, u_k) strictly inside the loop interior Λ of ``params``.

    v4 < v < v3 and L(v) + τ < u < U(v) - τ with τ = max(tol, 1e-7 (1 + |u|)): a subset
    of ``classify(...) == "interior"`` (whose boundary tolerance is 1e-7 (1 + |u|)).
    """
    p = params
    v, u = _arr(v), _arr(u)
    lo = np.maximum(p.m_b * v + p.c_b, p.m_r * (v - p.c_r))
    hi = np.minimum(p.m_t * v + p.c_t, p.m_l * (v - p.c_l))
    tau = np.maximum(tol, 1e-7 * (1.0 + np.abs(u)))
    return (v > p.v4) & (v < p.v3) & (u - lo > tau) & (hi - u > tau)


def classify_array(params: HysteresisParams, v: Any, u: Any) -> np.ndarray:
    """Vectorised :func:`~hyst_vsc_ros.core.hysteresis.classify`: one label per (v_k, u_k).

    Same rule and tolerance (1e-7 (1 + |u|)) as the scalar function; object array of str.
    """
    p = params
    v, u = _arr(v), _arr(u)
    lo = np.maximum(p.m_b * v + p.c_b, p.m_r * (v - p.c_r))
    hi = np.minimum(p.m_t * v + p.c_t, p.m_l * (v - p.c_l))
    tol = 1e-7 * (1.0 + np.abs(u))
    on_lo = np.abs(u - lo) <= tol
    on_hi = np.abs(u - hi) <= tol
    code = np.where(on_lo, np.where(v < p.v2, 1, 2), np.where(on_hi, np.where(v < p.v1, 3, 4), 0))
    code = np.where(v <= p.v4, 5, code)
    return _REGIONS[np.where(v >= p.v3, 6, code)]


#: The labels of :func:`classify_array` by their codes there (an object array of str).
_REGIONS = np.array(["interior", "b", "r", "l", "t", "i", "s"], dtype=object)


def interior_depth(params: HysteresisParams, v: Any, u: Any) -> np.ndarray:
    """How deep each (v_k, u_k) lies inside the loop: min(u - L, U - u) / (U - L).

    0 on (or outside) the boundary and outside [v4, v3], 0.5 midway between the
    ascending and descending boundary.  Complements :func:`interior_fraction`, which
    counts a point 1e-3 below a boundary as inside.
    """
    p = params
    v, u = _arr(v), _arr(u)
    lo = np.maximum(p.m_b * v + p.c_b, p.m_r * (v - p.c_r))
    hi = np.minimum(p.m_t * v + p.c_t, p.m_l * (v - p.c_l))
    width = hi - lo
    inside = (v > p.v4) & (v < p.v3) & (width > 0)
    depth = np.minimum(u - lo, hi - u) / np.where(inside, width, 1.0)
    return np.where(inside, np.clip(depth, 0.0, 0.5), 0.0)


def interior_fraction(params: HysteresisParams, v: Any, u: Any, tol: float = 1e-6) -> float:
    """Fraction of samples strictly inside the loop interior Λ (nan for no samples)."""
    mask = interior_mask(params, v, u, tol)
    return float(mask.mean()) if mask.size else math.nan


_NAMES = {code: name for name, code in SEGMENT_CODES.items()}


def segment_usage(segment: Sequence[str] | np.ndarray
                  ) -> tuple[dict[str, int], dict[str, float]]:
    """(counts, fractions) of each label, in order of first appearance; ``segment`` the
    labels or their integer codes (:data:`~.laws.SEGMENT_CODES`, counted by bincount)."""
    arr = np.asarray(segment) if not isinstance(segment, np.ndarray) else segment
    if arr.dtype.kind in "iu":
        tally = np.bincount(arr.astype(np.intp), minlength=1)
        present = np.flatnonzero(tally)
        first = sorted(present.tolist(), key=lambda c: int(np.argmax(arr == c)))
        counts = {_NAMES[c]: int(tally[c]) for c in first}
    else:
        counts = {str(k): c for k, c in Counter(arr.tolist()).items()}
    total = len(arr)
    return counts, ({k: c / total for k, c in counts.items()} if total else {})


def reaching_time(t: Any, s: Any, tol: float = 1e-3) -> float:
    """First t_k with |s_k| <= tol or sign(s_k) != sign(s_{k-1}) (crossing); inf if never."""
    t, s = _arr(t), _arr(s)
    hit = np.abs(s) <= tol
    if len(s) > 1:
        hit[1:] |= (s[1:] * s[:-1]) < 0
    idx = np.flatnonzero(hit)
    return float(t[idx[0]]) if idx.size else math.inf


@dataclass
class Metrics:
    """Scalar metrics of one run (the functions of this module); ``as_dict`` flattens the
    segments."""

    settling_time: float
    final_error: float
    max_error_tail: float
    total_variation: float
    control_effort: float
    interior_fraction: float
    mean_interior_depth: float
    reaching_time: float
    infeasible_fraction: float
    nonfinite_v: int
    n_samples: int
    duration: float
    initial_error: float
    diverged: bool = False
    segment_counts: dict[str, int] = field(default_factory=dict)
    segment_fractions: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """Flat dict: the scalars plus ``seg_count.<label>`` and ``seg_frac.<label>``."""
        out = asdict(self)
        counts, fracs = out.pop("segment_counts"), out.pop("segment_fractions")
        out.update({f"seg_count.{k}": v for k, v in counts.items()})
        out.update({f"seg_frac.{k}": v for k, v in fracs.items()})
        return out


def metrics_from_arrays(t: Any, x1: Any, v: Any, u: Any, *, s: Any = None,
                        segment: Any = None, feasible: Any = None, nonfinite_v: Any = None,
                        region: Any = None, params_true: HysteresisParams | None = None,
                        diverged: bool = False, target: float = 0.0, band: float = 0.02,
                        absolute_band: bool = False, tail_window: float = 1.0,
                        s_tol: float = 1e-3, interior_tol: float = 1e-6) -> Metrics:
    """All metrics from plain arrays.

    The interior fraction uses ``params_true`` if given, else the ``region`` labels
    (``== "interior"``), else nan.  For a diverged run the settling time, final and
    tail errors are inf.
    """
    t = _arr(t)
    e = _arr(x1) - float(target)
    depth = math.nan
    if params_true is not None:
        interior = interior_fraction(params_true, v, u, interior_tol)
        depth = float(np.mean(interior_depth(params_true, v, u))) if len(t) else math.nan
    elif region is not None and len(region):
        interior = float(np.mean([str(r) == "interior" for r in region]))
    else:
        interior = math.nan
    counts, fracs = segment_usage(segment) if segment is not None else ({}, {})
    infeasible = (float(np.mean(~np.asarray(feasible, dtype=bool)))
                  if feasible is not None and len(feasible) else math.nan)
    if diverged:
        settle = final = tail = math.inf
    else:
        settle = settling_time(t, e, band, absolute=absolute_band)
        final = final_error(e)
        tail = max_error_tail(t, e, tail_window)
    return Metrics(
        settling_time=settle, final_error=final, max_error_tail=tail,
        total_variation=total_variation(v), control_effort=control_effort(t, u),
        interior_fraction=interior, mean_interior_depth=depth,
        reaching_time=reaching_time(t, s, s_tol) if s is not None else math.nan,
        infeasible_fraction=infeasible,
        nonfinite_v=int(np.sum(nonfinite_v)) if nonfinite_v is not None else 0,
        n_samples=len(t), duration=float(t[-1] - t[0]) if len(t) else 0.0,
        initial_error=float(abs(e[0])), diverged=bool(diverged),
        segment_counts=counts, segment_fractions=fracs,
    )


def compute_metrics(result: Any, params_true: HysteresisParams | None = None,
                    **kwargs: Any) -> Metrics:
    """Metrics of a :class:`~hyst_vsc_ros.core.simulate.SimResult` (keywords as
    :func:`metrics_from_arrays`: target, band, absolute_band, tail_window, s_tol,
    interior_tol)."""
    codes = getattr(result, "segment_code", None)
    return metrics_from_arrays(
        result.t, result.x[:, 0], result.v, result.u, s=result.s,
        segment=result.segment if codes is None else codes,
        feasible=result.feasible, nonfinite_v=result.nonfinite_v, region=result.region,
        params_true=params_true, diverged=result.diverged, **kwargs)
