"""A working-point estimate that is a bound: v_r^max, v_l^min for the whole box.

For every parameter set p of the box (Assumption 2.1) and every initial output in
Sigma_B, the estimator keeps four numbers with::

    H_lo <= h_r <= H,        G <= h_f <= G_hi

where h_r, h_f are the rising and falling hit points of the actuator's state, and
reports v_r^max = H + margin, v_l^min = G - margin.  The boundary hits are extreme at
the 2^8 vertices of (m_r, m_l, m_t, m_b, c_r, c_t, c_l, c_b); only the upper (lower)
convex hull of those lines in v is kept and evaluated per step.  Each step moves the
bounds case by case (rising, falling, all on b, all on t, from s, into i); every right
side is nondecreasing in the previous bound, so the box's extremes keep the
inequalities.  The proof, step by step, is in docs/paper-and-code.md, section 4
("The working-point bound: proof").
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .uncertainty import UncertaintyBox

__all__ = ["BatchWorkingPointBound", "WorkingPointBound"]

#: Round-off allowance of the reported bounds, relative.
_ROUND = 1e-12
#: Tolerance of the "may be exactly on a boundary" and degeneracy tests, relative.
_ON = 1e-9

_VERTEX_NAMES = ("m_r", "m_l", "m_t", "m_b", "c_r", "c_t", "c_l", "c_b")
_RATIOS = ("tr", "lr_r", "lb", "lr_l")
_GUARDS = ("tb", "lb_raw", "tr_raw")


def _upper_hull(lines: np.ndarray) -> np.ndarray:
    """The lines (slope, intercept) that reach max_k (a_k v + b_k) for some v."""
    order = np.lexsort((lines[:, 1], lines[:, 0]))
    hull: list[tuple[float, float]] = []
    for a, b in lines[order]:
        if hull and hull[-1][0] == a:  # same slope: the higher intercept wins
            hull.pop()
        while len(hull) >= 2:
            (a1, b1), (a2, b2) = hull[-2], hull[-1]
            # line 2 is never the maximum if line 3 overtakes line 1 before line 2 does
            if (b - b1) * (a2 - a1) >= (b2 - b1) * (a - a1):
                hull.pop()
            else:
                break
        hull.append((float(a), float(b)))
    return np.array(hull)


def _tables(box: UncertaintyBox) -> dict[str, object]:
    """Everything the bound needs, from the 2^8 vertices of the box (see (b))."""
    lo, hi = box.interval
    grid = np.array(np.meshgrid(*[(lo[n], hi[n]) for n in _VERTEX_NAMES],
                                indexing="ij")).reshape(len(_VERTEX_NAMES), -1)
    q = dict(zip(_VERTEX_NAMES, grid, strict=True))
    m_r, m_l, m_t, m_b = q["m_r"], q["m_l"], q["m_t"], q["m_b"]
    c_r, c_t, c_l, c_b = q["c_r"], q["c_t"], q["c_l"], q["c_b"]
    drb, dlt = m_r - m_b, m_l - m_t
    raw = {
        "tr": ((m_t - m_r) / drb, (c_t + m_r * c_r) / drb),
        "lr_r": ((m_l - m_r) / drb, (m_r * c_r - m_l * c_l) / drb),
        "lb": ((m_l - m_b) / dlt, (-m_l * c_l - c_b) / dlt),
        "lr_l": ((m_l - m_r) / dlt, (m_r * c_r - m_l * c_l) / dlt),
        "tb": (m_t - m_b, c_t - c_b),
        "lb_raw": (m_l - m_b, -m_l * c_l - c_b),
        "tr_raw": (m_t - m_r, c_t + m_r * c_r),
    }
    out: dict[str, object] = {}
    for name, (a, b) in raw.items():
        lines = np.unique(np.column_stack([a, b]), axis=0)
        out[name + "+"] = _upper_hull(lines)
        out[name + "-"] = _upper_hull(-lines) * -1.0  # min_k = -max_k of the negated
    kappa, mu = (m_b - m_t) / drb, (m_b - m_t) / dlt
    corners = box.corner_bounds()
    out.update(
        kappa=(float(kappa.min()), float(kappa.max())), mu=(float(mu.min()), float(mu.max())),
        v1=corners["v1"], v2=corners["v2"], v3=corners["v3"], v4=corners["v4"],
        # can a state leave b by falling (some m_t < m_b) / leave t by rising (m_b < m_t)?
        lift_b=hi["m_b"] > lo["m_t"], lift_t=lo["m_b"] < hi["m_t"])
    return out


def _pad_stack(hulls: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(N, K) slopes and intercepts; shorter hulls repeat their first line."""
    k = max(len(h) for h in hulls)
    table = np.stack([np.vstack([h, np.repeat(h[:1], k - len(h), axis=0)]) for h in hulls])
    return table[:, :, 0], table[:, :, 1]


class BatchWorkingPointBound:
    """N guaranteed working-point bounds advanced together, arrays of shape (N,).

    (b)-(e) of the module docstring on arrays, operation for operation as
    :class:`WorkingPointBound` does them on floats (tested equal).  Each run has its
    own box, margin and state.

    Parameters
    ----------
    boxes : sequence of UncertaintyBox
        One box per run (Assumption 2.1).
    margin : float or array (N,)
        Added to v_r^max and subtracted from v_l^min (>= 0).
    v0 : float or array (N,)
        Inputs the actuators start from.
    """

    def __init__(self, boxes: Sequence[UncertaintyBox], margin: float | np.ndarray = 0.0,
                 v0: float | np.ndarray = 0.0) -> None:
        if len(boxes) == 0:
            raise ValueError("BatchWorkingPointBound needs at least one box")
        cache: dict[tuple, dict[str, object]] = {}  # a sweep's runs share one box's values
        tables = []
        for box in boxes:
            key = (tuple(box.nominal.as_dict().items()), tuple(sorted(box.rho_m.items())),
                   tuple(sorted(box.rho_c.items())))
            if key not in cache:
                cache[key] = _tables(box)
            tables.append(cache[key])
        n = len(boxes)
        self._lines = {f"{k}{s}": _pad_stack([t[f"{k}{s}"] for t in tables])
                       for k in (*_RATIOS, *_GUARDS) for s in "+-"}
        col = lambda key, j=None: np.array(  # noqa: E731
            [t[key] if j is None else t[key][j] for t in tables], dtype=float)
        self.kappa_min, self.kappa_max = col("kappa", 0), col("kappa", 1)
        self.mu_min, self.mu_max = col("mu", 0), col("mu", 1)
        self._v1_lo, self._v1_hi = col("v1", 0), col("v1", 1)
        self._v2_lo, self._v2_hi = col("v2", 0), col("v2", 1)
        self._v3_lo, self._v3_hi = col("v3", 0), col("v3", 1)
        self._v4_lo, self._v4_hi = col("v4", 0), col("v4", 1)
        self.lift_b = col("lift_b").astype(bool)
        self.lift_t = col("lift_t").astype(bool)
        self.margin = np.broadcast_to(np.asarray(margin, dtype=float), (n,)).copy()
        if not np.all(self.margin >= 0):
            raise ValueError(f"margin must be >= 0, got {margin}")
        self.v = np.zeros(n)
        self.h_hi, self.h_lo, self.g_lo, self.g_hi = (np.zeros(n) for _ in range(4))
        self.reset(v0)

    def __len__(self) -> int:
        return len(self.v)

    # ------------------------------------------------------------------ (b)
    def _env(self, key: str, v: np.ndarray) -> np.ndarray:
        a, b = self._lines[key]
        values = a * v[:, None] + b
        return values.max(axis=1) if key.endswith("+") else values.min(axis=1)

    def boundary_hits(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                    np.ndarray, np.ndarray]:
        """(H̄, H̲, G̲, Ḡ) at v (N,): bounds of the hits of the boundary points, eq. (b)."""
        env = self._env
        tol = _ON * (1.0 + np.abs(v))
        thin_r = (env("tb-", v) <= tol) | (env("lb_raw-", v) <= tol)
        thin_f = (env("tb-", v) <= tol) | (env("tr_raw-", v) <= tol)
        a_hi = np.minimum(env("tr+", v), env("lr_r+", v))
        a_lo = np.minimum(env("tr-", v), env("lr_r-", v))
        b_hi = np.minimum(env("lb+", v), env("lr_l+", v))
        b_lo = np.minimum(env("lb-", v), env("lr_l-", v))
        flat = env("tb+", v) <= 0.0  # t <= b for every p: the loop is a segment (dead zone)
        h_hi = np.where((v <= self._v4_lo) | flat, v,
                        np.maximum(v, np.minimum(v + a_hi, self._v3_hi)))
        h_lo = np.where((v <= self._v4_hi) | thin_r, v,
                        np.maximum(v, np.minimum(v + a_lo, self._v3_lo)))
        g_lo = np.where((v >= self._v3_hi) | flat, v,
                        np.minimum(v, np.maximum(v - b_hi, self._v4_lo)))
        g_hi = np.where((v >= self._v3_lo) | thin_f, v,
                        np.minimum(v, np.maximum(v - b_lo, self._v4_hi)))
        return h_hi, h_lo, g_lo, g_hi

    # ------------------------------------------------------------------ protocol
    def reset(self, v0: float | np.ndarray) -> None:
        """Start again at ``v0`` (scalar or (N,)) with the outputs anywhere in Sigma_B."""
        v0 = np.broadcast_to(np.asarray(v0, dtype=float), self.v.shape).copy()
        if not np.all(np.isfinite(v0)):
            raise ValueError("working-point estimator: non-finite input")
        self.v = v0
        self.h_hi, _, self.g_lo, _ = self.boundary_hits(v0)
        self.h_lo, self.g_hi = v0.copy(), v0.copy()

    def update(self, v: float | np.ndarray) -> None:
        """Advance every run by its move to ``v`` (scalar or (N,)): steps (c), (d)."""
        v = np.broadcast_to(np.asarray(v, dtype=float), self.v.shape).copy()
        if not np.all(np.isfinite(v)):
            raise ValueError("working-point estimator: non-finite command")
        v_old = self.v
        up, down = v > v_old, v < v_old
        delta = np.abs(v - v_old)
        h_hi_cap, h_lo_cap, g_lo_cap, g_hi_cap = self.boundary_hits(v)
        on = _ON * (1.0 + np.abs(v_old))
        # rising: (c), with the lift-off of a state exactly on t, and (e)
        lift = self.lift_t & (v_old > self._v1_lo) & (self.g_hi >= v_old - on)
        g0 = np.where(lift, np.minimum(self.g_lo, self._v1_lo), self.g_lo)
        g_lo_up = np.maximum(np.minimum(g0 + delta * self.mu_min, v), g_lo_cap)
        on_t = ~self.lift_t & (self.g_lo >= v_old - on) & (v_old - on > self._v1_hi)
        g_lo_up = np.where(on_t, v, g_lo_up)
        g_hi_up = np.maximum(np.minimum(self.g_hi + delta * self.mu_max, v), g_hi_cap)
        # falling: (d), with the lift-off of a state exactly on b
        lift = self.lift_b & (v_old < self._v2_hi) & (self.h_lo <= v_old + on)
        h0 = np.where(lift, np.maximum(self.h_hi, self._v2_hi), self.h_hi)
        h_hi_dn = np.minimum(np.maximum(h0 + delta * self.kappa_max, v), h_hi_cap)
        on_b = ~self.lift_b & (self.h_hi <= v_old + on) & (v_old + on < self._v2_lo)
        h_hi_dn = np.where(on_b, v, h_hi_dn)
        h_lo_dn = np.minimum(np.maximum(self.h_lo + delta * self.kappa_min, v), h_lo_cap)
        self.h_hi = np.where(up, np.maximum(self.h_hi, v), np.where(down, h_hi_dn, self.h_hi))
        self.h_lo = np.where(up, np.maximum(self.h_lo, v), np.where(down, h_lo_dn, self.h_lo))
        self.g_lo = np.where(up, g_lo_up, np.where(down, np.minimum(self.g_lo, v), self.g_lo))
        self.g_hi = np.where(up, g_hi_up, np.where(down, np.minimum(self.g_hi, v), self.g_hi))
        self.v = v

    def v_r_max(self) -> np.ndarray:
        """(N,) input beyond which a rising v surely reaches the ascending boundary."""
        return self.h_hi + _ROUND * (1.0 + np.abs(self.h_hi)) + self.margin

    def v_l_min(self) -> np.ndarray:
        """(N,) input below which a falling v surely reaches the descending boundary."""
        return self.g_lo - _ROUND * (1.0 + np.abs(self.g_lo)) - self.margin


class WorkingPointBound:
    """v_r^max and v_l^min guaranteed for every parameter set of the box and every
    initial output in Sigma_B (proof in the module docstring).

    Same interface as the bank (:class:`~.working_point.WorkingPointEstimator`):
    ``v_r_max()``, ``v_l_min()``, ``update(v)``, ``reset(v0)``, ``margin``.

    Parameters
    ----------
    box : UncertaintyBox
        Nominal hysteresis and bounds (Assumption 2.1).
    margin : float
        Added to v_r^max and subtracted from v_l^min (>= 0).
    v0 : float
        Input the actuator starts from.
    """

    def __init__(self, box: UncertaintyBox, margin: float = 0.0, v0: float = 0.0) -> None:
        if not margin >= 0:
            raise ValueError(f"margin must be >= 0, got {margin}")
        self.box = box
        self.margin = float(margin)
        core = BatchWorkingPointBound([box], margin, v0)
        # plain floats and tuples: the same operations as the batch class, without numpy's
        # per-call overhead (tested equal)
        self._lines = {k: tuple(zip(a[0].tolist(), b[0].tolist(), strict=True))
                       for k, (a, b) in core._lines.items()}
        names = ("kappa_min", "kappa_max", "mu_min", "mu_max", "_v1_lo", "_v1_hi", "_v2_lo",
                 "_v2_hi", "_v3_lo", "_v3_hi", "_v4_lo", "_v4_hi")
        for name in names:
            setattr(self, name, float(getattr(core, name)[0]))
        self.lift_b, self.lift_t = bool(core.lift_b[0]), bool(core.lift_t[0])
        self.v = 0.0
        self.h_hi = self.h_lo = self.g_lo = self.g_hi = 0.0
        self.reset(v0)

    def _env(self, key: str, v: float) -> float:
        values = [a * v + b for a, b in self._lines[key]]
        return max(values) if key.endswith("+") else min(values)

    def _rising_caps(self, v: float) -> tuple[float, float]:
        """(H̄, H̲) at v, eq. (b)."""
        env = self._env
        tol = _ON * (1.0 + abs(v))
        if v <= self._v4_lo or env("tb+", v) <= 0.0:
            h_hi = v
        else:
            h_hi = max(v, min(v + min(env("tr+", v), env("lr_r+", v)), self._v3_hi))
        if v <= self._v4_hi or env("tb-", v) <= tol or env("lb_raw-", v) <= tol:
            h_lo = v
        else:
            h_lo = max(v, min(v + min(env("tr-", v), env("lr_r-", v)), self._v3_lo))
        return h_hi, h_lo

    def _falling_caps(self, v: float) -> tuple[float, float]:
        """(G̲, Ḡ) at v, eq. (b)."""
        env = self._env
        tol = _ON * (1.0 + abs(v))
        if v >= self._v3_hi or env("tb+", v) <= 0.0:
            g_lo = v
        else:
            g_lo = min(v, max(v - min(env("lb+", v), env("lr_l+", v)), self._v4_lo))
        if v >= self._v3_lo or env("tb-", v) <= tol or env("tr_raw-", v) <= tol:
            g_hi = v
        else:
            g_hi = min(v, max(v - min(env("lb-", v), env("lr_l-", v)), self._v4_hi))
        return g_lo, g_hi

    def reset(self, v0: float) -> None:
        """Start again at input ``v0`` with the output anywhere in Sigma_B."""
        v0 = float(v0)
        if not math.isfinite(v0):
            raise ValueError(f"working-point estimator: non-finite input {v0}")
        self.v = v0
        self.h_hi, _ = self._rising_caps(v0)
        self.g_lo, _ = self._falling_caps(v0)
        self.h_lo = self.g_hi = v0

    def update(self, v: float) -> None:
        """Account for the command just sent to the actuator: steps (c), (d), (e)."""
        v = float(v)
        if not math.isfinite(v):
            raise ValueError(f"working-point estimator: non-finite command {v}")
        v_old = self.v
        delta = abs(v - v_old)
        on = _ON * (1.0 + abs(v_old))
        if v > v_old:
            g_lo_cap, g_hi_cap = self._falling_caps(v)
            lift = self.lift_t and v_old > self._v1_lo and self.g_hi >= v_old - on
            g0 = min(self.g_lo, self._v1_lo) if lift else self.g_lo
            g_lo = max(min(g0 + delta * self.mu_min, v), g_lo_cap)
            if not self.lift_t and self.g_lo >= v_old - on and v_old - on > self._v1_hi:
                g_lo = v
            self.g_hi = max(min(self.g_hi + delta * self.mu_max, v), g_hi_cap)
            self.g_lo = g_lo
            self.h_hi, self.h_lo = max(self.h_hi, v), max(self.h_lo, v)
        elif v < v_old:
            h_hi_cap, h_lo_cap = self._rising_caps(v)
            lift = self.lift_b and v_old < self._v2_hi and self.h_lo <= v_old + on
            h0 = max(self.h_hi, self._v2_hi) if lift else self.h_hi
            h_hi = min(max(h0 + delta * self.kappa_max, v), h_hi_cap)
            if not self.lift_b and self.h_hi <= v_old + on and v_old + on < self._v2_lo:
                h_hi = v
            self.h_lo = min(max(self.h_lo + delta * self.kappa_min, v), h_lo_cap)
            self.h_hi = h_hi
            self.g_lo, self.g_hi = min(self.g_lo, v), min(self.g_hi, v)
        self.v = v

    def v_r_max(self) -> float:
        """Input beyond which a rising v surely reaches the ascending boundary."""
        return self.h_hi + _ROUND * (1.0 + abs(self.h_hi)) + self.margin

    def v_l_min(self) -> float:
        """Input below which a falling v surely reaches the descending boundary."""
        return self.g_lo - _ROUND * (1.0 + abs(self.g_lo)) - self.margin

    def hit_bounds(self) -> tuple[float, float, float, float]:
        """(H_lo, H, G, G_hi): the enclosures of the rising and falling hits."""
        return self.h_lo, self.h_hi, self.g_lo, self.g_hi

    @classmethod
    def batch(cls, estimators: Sequence[WorkingPointBound]) -> BatchWorkingPointBound:
        """The estimators as one batch over N runs, their current states kept."""
        if len(estimators) == 0:
            raise ValueError("batch needs at least one estimator")
        out = BatchWorkingPointBound([e.box for e in estimators],
                                     np.array([e.margin for e in estimators]),
                                     np.array([e.v for e in estimators]))
        for name in ("h_hi", "h_lo", "g_lo", "g_hi"):
            setattr(out, name, np.array([getattr(e, name) for e in estimators]))
        return out
