"""Set-membership bounds of a line from samples with a bounded error (docs/identification.md).

Each sample (v_k, u_k) of a line u = m v + c, measured with |error| <= delta, says that
(m, c) lies in the strip ``|u_k - (m v_k + c)| <= delta``.  The feasible set of the line
is the intersection of its strips, a convex polygon; its extremes in m and in c are four
linear programs (``scipy.optimize.linprog``, HiGHS).  Only the lower convex hull of the
points (v_k, u_k + delta) and the upper hull of (v_k, u_k - delta) can bind, so the LPs
are given those vertices only: the same polygon, far fewer rows.

:func:`parameter_box` turns the (m, c) intervals of the six lines into intervals of the
ten parameters by interval arithmetic (c_r = -c / m_r for line r, likewise l).
:func:`strip_box` is the same in any dimension: the box of {p: |y_k - a_k p| <= e_k}
(the plant's parameters, :mod:`.identify_plant`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

__all__ = ["BoxError", "LineSet", "line_set", "parameter_box", "strip_box"]


#: HiGHS's feasibility tolerances (default 1e-7), tightened: the strips can be 1e-6 wide.
_HIGHS = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}
#: Relative outward padding of each LP bound (a few times the tolerance above).
_PAD = 1e-9


class BoxError(ValueError):
    """No (m, c) is consistent with the samples and the noise bound (the message says why)."""


@dataclass(frozen=True)
class LineSet:
    """Extremes of the feasible (m, c) polygon of one line."""

    m: tuple[float, float]
    c: tuple[float, float]
    samples: int
    constraints: int
    a_ub: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)), repr=False)
    b_ub: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)

    def value_range(self, v: float) -> tuple[float, float]:
        """Exact (min, max) of m v + c over the polygon (two LPs): the line's spread at v.

        Tighter than the (m, c) rectangle: over the strips, m and c are correlated (the
        line pivots about its data), so the rectangle's corners are far outside.
        """
        from scipy.optimize import linprog

        out = []
        for sign in (1.0, -1.0):
            res = linprog(sign * np.array([v, 1.0]), A_ub=self.a_ub, b_ub=self.b_ub,
                          bounds=[(None, None)] * 2, method="highs", options=_HIGHS)
            if res.status != 0:
                raise BoxError(f"line value at v = {v:g}: linear program failed "
                               f"({res.message})")
            out.append(sign * float(res.fun))
        pad = _PAD * (1.0 + abs(out[0]) + abs(out[1]))
        return out[0] - pad, out[1] + pad

    def as_dict(self) -> dict[str, object]:
        return {"m": list(self.m), "c": list(self.c), "samples": self.samples,
                "binding_candidates": self.constraints}


def _hull(x: np.ndarray, y: np.ndarray, lower: bool) -> np.ndarray:
    """Indices of the lower (or upper) convex hull of points sorted by x (monotone chain)."""
    sign = 1.0 if lower else -1.0
    keep: list[int] = []
    for k in range(len(x)):
        while len(keep) >= 2:
            i, j = keep[-2], keep[-1]
            cross = (x[j] - x[i]) * (y[k] - y[i]) - (y[j] - y[i]) * (x[k] - x[i])
            if sign * cross <= 0:
                keep.pop()
            else:
                break
        keep.append(k)
    return np.asarray(keep, dtype=int)


def _hull_vertices(x: np.ndarray, y: np.ndarray, lower: bool) -> np.ndarray:
    """Indices of points that include the lower (upper) hull: qhull's vertices (a few
    of the upper side too, harmless: the same polygon), or the monotone chain when the
    points are collinear (qhull refuses a flat set)."""
    from scipy.spatial import ConvexHull, QhullError

    if len(x) > 64:
        try:
            return np.sort(ConvexHull(np.column_stack([x, y])).vertices)
        except QhullError:
            pass
    return _hull(x, y, lower)


def _reduce(v: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points sorted by v, with equal v merged to their tightest values (min and max u)."""
    order = np.argsort(v, kind="stable")
    vs, us = v[order], u[order]
    uniq, start = np.unique(vs, return_index=True)
    lo = np.minimum.reduceat(us, start)
    hi = np.maximum.reduceat(us, start)
    return uniq, np.column_stack([lo, hi])


def line_set(v: np.ndarray, u: np.ndarray, delta: float, name: str = "line") -> LineSet:
    """Extremes of {(m, c): |u_k - (m v_k + c)| <= delta for every k} (module docstring).

    Raises
    ------
    BoxError
        Fewer than two distinct v, or the strips have no common point (the data are not
        on one line within delta: a wrong bound, or samples of another segment).
    """
    from scipy.optimize import linprog

    v = np.asarray(v, dtype=float)
    u = np.asarray(u, dtype=float)
    if len(np.unique(v)) < 2:
        raise BoxError(f"line {name}: fewer than two distinct v among its samples")
    vs, lohi = _reduce(v, u)
    if np.any(lohi[:, 1] - lohi[:, 0] > 2 * delta):
        raise BoxError(f"line {name}: two samples at the same v differ by more than "
                       f"2 delta = {2 * delta:g}; the noise bound is too small")
    top = lohi[:, 0] + delta       # m v + c <= u + delta: the line below these points
    bottom = lohi[:, 1] - delta    # m v + c >= u - delta: above these
    below = _hull_vertices(vs, top, lower=True)
    above = _hull_vertices(vs, bottom, lower=False)
    a_ub = np.vstack([np.column_stack([vs[below], np.ones(len(below))]),
                      -np.column_stack([vs[above], np.ones(len(above))])])
    b_ub = np.concatenate([top[below], -bottom[above]])
    out = []
    for cost in ((1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)):
        res = linprog(np.array(cost), A_ub=a_ub, b_ub=b_ub, bounds=[(None, None)] * 2,
                      method="highs", options=_HIGHS)
        if res.status == 2:
            raise BoxError(f"line {name}: no (slope, intercept) is within delta = {delta:g} "
                           f"of all its {len(v)} samples; the noise bound is too small or "
                           f"samples of another segment were taken for it")
        if res.status != 0:
            raise BoxError(f"line {name}: linear program failed ({res.message})")
        out.append(float(np.dot(cost, res.x)))
    # the solver meets each row to its tolerance: move the bounds out by that much
    pad_m = _PAD * (1.0 + abs(out[0]) + abs(out[1]))
    pad_c = _PAD * (1.0 + abs(out[2]) + abs(out[3]))
    return LineSet(m=(out[0] - pad_m, -out[1] + pad_m), c=(out[2] - pad_c, -out[3] + pad_c),
                   samples=len(v), constraints=len(b_ub), a_ub=a_ub, b_ub=b_ub)


def _ratio(c: tuple[float, float], m: tuple[float, float]) -> tuple[float, float]:
    """Interval of -c / m for c in [c0, c1], m in [m0, m1], m0 > 0."""
    if not m[0] > 0:
        raise BoxError(f"slope interval [{m[0]:.6g}, {m[1]:.6g}] reaches 0; the zero "
                       f"crossing c = -intercept / slope is unbounded")
    vals = [-ci / mi for ci in c for mi in m]
    return min(vals), max(vals)


def parameter_box(sets: Mapping[str, LineSet]) -> dict[str, tuple[float, float]]:
    """Intervals of the ten parameters from the (m, c) intervals of lines r, l, t, b, s, i.

    r: u = m_r v - m_r c_r and l likewise, so c_r = -c / m (interval quotient);
    t and b: c_t, c_b are the intercepts; s, i: only their slopes are free parameters
    (c_s, c_i are derived, Section 2.1).
    """
    box = {f"m_{j}": sets[j].m for j in ("r", "l", "t", "b", "s", "i")}
    box["c_r"] = _ratio(sets["r"].c, sets["r"].m)
    box["c_l"] = _ratio(sets["l"].c, sets["l"].m)
    box["c_t"] = sets["t"].c
    box["c_b"] = sets["b"].c
    return box


def _hull_rows(a: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Indices of rows likely to bind a_k p <= z_k: the vertices of the convex hull of the
    points (a_k, z_k) (qhull, joggled: a nearly flat set of points is common).  A row
    left out only enlarges the polytope; :func:`strip_box` adds back any it needs."""
    from scipy.spatial import ConvexHull, QhullError

    if len(z) <= 64:
        return np.arange(len(z))
    pts = np.column_stack([a, z])
    spread = np.ptp(pts, axis=0)
    pts = (pts - pts.min(axis=0)) / np.where(spread > 0, spread, 1.0)
    try:
        return np.sort(ConvexHull(pts, qhull_options="QJ").vertices)
    except (QhullError, ValueError):
        return np.argsort(z)[:64]


def strip_box(a: np.ndarray, y: np.ndarray, e: np.ndarray
              ) -> tuple[list[tuple[float, float]], int]:
    """Per coordinate (low, high) of {p: |y_k - a_k p| <= e_k for every k}, and the rows
    given to the LPs.

    The LPs run in scaled coordinates: p = c + D q about the weighted least-squares
    point c, with D the spread that fit would have if every error were e_k, and every
    strip divided by its e_k, so that thin strips (1e-9) stay well within the solver's
    tolerances.  They start from the rows that can bind (the hull vertices of the points
    (a_k, y_k + e_k) for the upper sides, of (a_k, y_k - e_k) for the lower ones); each
    optimum is checked against every row, and rows it violates are added until none
    is: the optimum over the whole set.  A coordinate the strips do not bound gets an
    infinite side.

    Raises
    ------
    BoxError
        The strips have no common point, or a linear program failed.
    """
    from scipy.optimize import linprog

    a = np.asarray(a, dtype=float)
    y = np.asarray(y, dtype=float)
    e = np.asarray(e, dtype=float)
    if np.any(~(e > 0)):
        raise BoxError("every strip needs a half width > 0")
    aw, yw = a / e[:, None], y / e
    centre, *_ = np.linalg.lstsq(aw, yw, rcond=None)
    try:
        spread = np.sqrt(np.abs(np.diag(np.linalg.pinv(aw.T @ aw))))
    except np.linalg.LinAlgError:
        spread = np.ones(a.shape[1])
    spread = np.where((spread > 0) & np.isfinite(spread), spread, 1.0)
    aq = aw * spread            # row k / e_k, in q
    rq = yw - aw @ centre       # residual / e_k at the centre
    a_full = np.vstack([aq, -aq])
    b_full = np.concatenate([rq + 1.0, 1.0 - rq])
    tol = 1e-9 * (1.0 + np.abs(b_full))
    n = len(y)
    rows = np.union1d(_hull_rows(aq, rq + 1.0), n + _hull_rows(-aq, 1.0 - rq))
    dim = a.shape[1]
    ends = np.empty((dim, 2))
    everything = np.arange(len(b_full))
    for _ in range(50):
        points = []
        unbounded = False
        for i in range(dim):
            for j, sign in enumerate((1.0, -1.0)):
                cost = np.zeros(dim)
                cost[i] = sign
                res = linprog(cost, A_ub=a_full[rows], b_ub=b_full[rows],
                              bounds=[(None, None)] * dim, method="highs", options=_HIGHS)
                if res.status == 2:
                    raise BoxError(f"no point is within the bounds of all {n} strips")
                if res.status == 3:
                    ends[i, j] = -sign * np.inf
                    unbounded = True
                    continue
                if res.status != 0:
                    raise BoxError(f"linear program failed ({res.message})")
                ends[i, j] = float(res.x[i])
                points.append(res.x)
        if unbounded and len(rows) < len(everything):
            rows = everything  # unbounded on a subset: decide on every row
            continue
        worst = np.zeros(len(b_full))
        for q in points:
            worst = np.maximum(worst, a_full @ q - b_full - tol)
        missing = np.setdiff1d(np.flatnonzero(worst > 0), rows)
        if missing.size == 0:
            break
        rows = np.union1d(rows, missing[np.argsort(-worst[missing])[:4096]])
    else:
        raise BoxError("the linear programs did not settle on the strips' rows")
    out = []
    for i, (lo, hi) in enumerate(ends):
        pad = _PAD * (1.0 + sum(abs(v) for v in (lo, hi) if np.isfinite(v)))
        out.append((float(centre[i] + spread[i] * (lo - pad)),
                    float(centre[i] + spread[i] * (hi + pad))))
    return out, len(rows)
