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
from typing import Any

import numpy as np

from .kernels import jit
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


_STATE = ("v", "h_hi", "h_lo", "g_lo", "g_hi")
_SCALARS = ("kappa_min", "kappa_max", "mu_min", "mu_max", "v1_lo", "v1_hi", "v2_lo", "v2_hi",
            "v3_lo", "v3_hi", "v4_lo", "v4_hi", "margin", *_STATE)
#: The envelopes of (b) (max: +, min: -), in the order of a record's ``lines``.
_ENVELOPES = tuple(k + side for k in (*_RATIOS, *_GUARDS) for side in "+-")
(_TR_HI, _TR_LO, _LR_R_HI, _LR_R_LO, _LB_HI, _LB_LO, _LR_L_HI, _LR_L_LO, _TB_HI, _TB_LO,
 _LB_RAW_HI, _LB_RAW_LO, _TR_RAW_HI, _TR_RAW_LO) = range(len(_ENVELOPES))
#: One bound's record: its box's values of (b)-(e) by name and its state (the envelopes
#: are a separate array, whose width varies from box to box).
BOUND_DTYPE = np.dtype([*((n, np.float64) for n in _SCALARS), ("lift_b", np.int64),
                        ("lift_t", np.int64)])


def _bound_table(boxes: Sequence[UncertaintyBox], margin: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """One record a box (its (b)-(e) values by name and its state, :data:`BOUND_DTYPE`)
    and its envelopes (``lines[i, e]``: (slope, intercept) rows of envelope e of
    ``_ENVELOPES``, padded to one width by repeating the first line)."""
    cache: dict[tuple, dict[str, object]] = {}  # a sweep's runs share one box's values
    tables = []
    for box in boxes:
        key = (tuple(box.nominal.as_dict().items()), tuple(sorted(box.rho_m.items())),
               tuple(sorted(box.rho_c.items())))
        if key not in cache:
            cache[key] = _tables(box)
        tables.append(cache[key])
    out = np.zeros(len(boxes), dtype=BOUND_DTYPE)
    envelopes = []
    for row, t, m in zip(out, tables, margin, strict=True):
        for n in ("kappa", "mu", "v1", "v2", "v3", "v4"):
            low, high = t[n]
            row[f"{n}_min" if n in ("kappa", "mu") else f"{n}_lo"] = low
            row[f"{n}_max" if n in ("kappa", "mu") else f"{n}_hi"] = high
        row["lift_b"], row["lift_t"], row["margin"] = t["lift_b"], t["lift_t"], m
        envelopes.append([t[e] for e in _ENVELOPES])
    return out, pad_lines(envelopes)


def pad_lines(envelopes: Sequence[Sequence[np.ndarray]]) -> np.ndarray:
    """(N, len(_ENVELOPES), width, 2): each envelope's lines, padded to one width (a
    power of two) by repeating its first line (which changes no maximum or minimum)."""
    longest = max(len(lines) for env in envelopes for lines in env)
    width = 1 << max(2, (longest - 1).bit_length())
    return np.array([[np.vstack([lines, np.repeat(lines[:1], width - len(lines), 0)])
                      for lines in env] for env in envelopes], dtype=np.float64)


@jit
def _env(lines: np.ndarray, e: int, upper: bool, v: float) -> float:
    """Envelope e at v: max (``upper``) or min over its lines of a v + b."""
    env = lines[e]
    best = env[0, 0] * v + env[0, 1]
    for k in range(1, env.shape[0]):
        y = env[k, 0] * v + env[k, 1]
        best = max(best, y) if upper else min(best, y)
    return best


@jit
def rising_caps(p: Any, lines: np.ndarray, v: float) -> tuple[float, float]:
    """(H̄, H̲) at v, eq. (b)."""
    tol = _ON * (1.0 + abs(v))
    if v <= p.v4_lo or _env(lines, _TB_HI, True, v) <= 0.0:
        h_hi = v
    else:
        a = min(_env(lines, _TR_HI, True, v), _env(lines, _LR_R_HI, True, v))
        h_hi = max(v, min(v + a, p.v3_hi))
    if (v <= p.v4_hi or _env(lines, _TB_LO, False, v) <= tol
            or _env(lines, _LB_RAW_LO, False, v) <= tol):
        h_lo = v
    else:
        a = min(_env(lines, _TR_LO, False, v), _env(lines, _LR_R_LO, False, v))
        h_lo = max(v, min(v + a, p.v3_lo))
    return h_hi, h_lo


@jit
def falling_caps(p: Any, lines: np.ndarray, v: float) -> tuple[float, float]:
    """(G̲, Ḡ) at v, eq. (b)."""
    tol = _ON * (1.0 + abs(v))
    if v >= p.v3_hi or _env(lines, _TB_HI, True, v) <= 0.0:
        g_lo = v
    else:
        b = min(_env(lines, _LB_HI, True, v), _env(lines, _LR_L_HI, True, v))
        g_lo = min(v, max(v - b, p.v4_lo))
    if (v >= p.v3_lo or _env(lines, _TB_LO, False, v) <= tol
            or _env(lines, _TR_RAW_LO, False, v) <= tol):
        g_hi = v
    else:
        b = min(_env(lines, _LB_LO, False, v), _env(lines, _LR_L_LO, False, v))
        g_hi = min(v, max(v - b, p.v4_hi))
    return g_lo, g_hi


@jit
def bound_start(p: Any, lines: np.ndarray, v: float) -> None:
    """Bound record ``p`` restarts at input v with the output anywhere in Sigma_B."""
    p.v, p.h_lo, p.g_hi = v, v, v
    p.h_hi = rising_caps(p, lines, v)[0]
    p.g_lo = falling_caps(p, lines, v)[0]


@jit
def bound_move(p: Any, lines: np.ndarray, v: float) -> None:
    """Bound record ``p`` accounts for the command v: steps (c), (d), (e)."""
    v_old = p.v
    delta = abs(v - v_old)
    on = _ON * (1.0 + abs(v_old))
    if v > v_old:
        g_lo_cap, g_hi_cap = falling_caps(p, lines, v)
        lift = p.lift_t and v_old > p.v1_lo and p.g_hi >= v_old - on
        g0 = min(p.g_lo, p.v1_lo) if lift else p.g_lo
        g_lo = max(min(g0 + delta * p.mu_min, v), g_lo_cap)
        if not p.lift_t and p.g_lo >= v_old - on and v_old - on > p.v1_hi:
            g_lo = v
        p.g_hi = max(min(p.g_hi + delta * p.mu_max, v), g_hi_cap)
        p.g_lo = g_lo
        p.h_hi, p.h_lo = max(p.h_hi, v), max(p.h_lo, v)
    elif v < v_old:
        h_hi_cap, h_lo_cap = rising_caps(p, lines, v)
        lift = p.lift_b and v_old < p.v2_hi and p.h_lo <= v_old + on
        h0 = max(p.h_hi, p.v2_hi) if lift else p.h_hi
        h_hi = min(max(h0 + delta * p.kappa_max, v), h_hi_cap)
        if not p.lift_b and p.h_hi <= v_old + on and v_old + on < p.v2_lo:
            h_hi = v
        p.h_lo = min(max(p.h_lo + delta * p.kappa_min, v), h_lo_cap)
        p.h_hi = h_hi
        p.g_lo, p.g_hi = min(p.g_lo, v), min(p.g_hi, v)
    p.v = v


@jit
def bound_limits(h_hi: float, g_lo: float, margin: float) -> tuple[float, float]:
    """(v_r^max, v_l^min) reported from the enclosures H and G (round-off and margin)."""
    return (h_hi + _ROUND * (1.0 + abs(h_hi)) + margin,
            g_lo - _ROUND * (1.0 + abs(g_lo)) - margin)


@jit
def bound_reset(table: np.ndarray, lines: np.ndarray, v0: np.ndarray) -> None:
    """:func:`bound_start` of every record of ``table`` at v0[i]."""
    for i in range(table.shape[0]):
        bound_start(table[i], lines[i], v0[i])


@jit
def bound_update(table: np.ndarray, lines: np.ndarray, vs: np.ndarray) -> None:
    """:func:`bound_move` of every record of ``table`` with its command vs[i]."""
    for i in range(table.shape[0]):
        bound_move(table[i], lines[i], vs[i])


class BatchWorkingPointBound:
    """N guaranteed working-point bounds advanced together, arrays of shape (N,).

    The kernels :func:`bound_update` and :func:`bound_reset` over the N records of the
    runs (the scalar :class:`WorkingPointBound` is N = 1).  Each run has its own box,
    margin and state.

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
        margin = np.broadcast_to(np.asarray(margin, dtype=float), (len(boxes),))
        if not np.all(margin >= 0):
            raise ValueError(f"margin must be >= 0, got {margin}")
        self.table, self.lines = _bound_table(boxes, margin)
        self.reset(v0)

    def __len__(self) -> int:
        return len(self.table)

    @property
    def v(self) -> np.ndarray:
        """(N,) the last input of each run."""
        return self.table["v"].copy()

    def reset(self, v0: float | np.ndarray) -> None:
        """Start again at ``v0`` (scalar or (N,)) with the outputs anywhere in Sigma_B."""
        v0 = np.broadcast_to(np.asarray(v0, dtype=float), (len(self),)).copy()
        if not np.all(np.isfinite(v0)):
            raise ValueError("working-point estimator: non-finite input")
        bound_reset(self.table, self.lines, v0)

    def update(self, v: float | np.ndarray) -> None:
        """Advance every run by its move to ``v`` (scalar or (N,)): steps (c), (d)."""
        v = np.broadcast_to(np.asarray(v, dtype=float), (len(self),)).copy()
        if not np.all(np.isfinite(v)):
            raise ValueError("working-point estimator: non-finite command")
        bound_update(self.table, self.lines, v)

    def v_r_max(self) -> np.ndarray:
        """(N,) input beyond which a rising v surely reaches the ascending boundary."""
        t = self.table  # bound_limits element by element (the same operations)
        return t["h_hi"] + _ROUND * (1.0 + np.abs(t["h_hi"])) + t["margin"]

    def v_l_min(self) -> np.ndarray:
        """(N,) input below which a falling v surely reaches the descending boundary."""
        t = self.table
        return t["g_lo"] - _ROUND * (1.0 + np.abs(t["g_lo"])) - t["margin"]


def _field(name: str, kind: type = float) -> property:
    """The field ``name`` of a scalar bound's record, read and written by name."""
    return property(lambda self: kind(self.table[name][0]),
                    lambda self, value: self.table[name].__setitem__(0, value))


class WorkingPointBound:
    """v_r^max and v_l^min guaranteed for every parameter set of the box and every
    initial output in Sigma_B (proof in the module docstring): the kernels of
    :class:`BatchWorkingPointBound` on one record.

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

    v, h_hi, h_lo, g_lo, g_hi, margin = (_field(n) for n in (*_STATE, "margin"))
    lift_b, lift_t = _field("lift_b", bool), _field("lift_t", bool)

    def __init__(self, box: UncertaintyBox, margin: float = 0.0, v0: float = 0.0) -> None:
        if not margin >= 0:
            raise ValueError(f"margin must be >= 0, got {margin}")
        self.box = box
        self.table, self.lines = _bound_table([box], np.array([float(margin)]))
        self._v = np.zeros(1)
        self.reset(v0)

    def reset(self, v0: float) -> None:
        """Start again at input ``v0`` with the output anywhere in Sigma_B."""
        v0 = float(v0)
        if not math.isfinite(v0):
            raise ValueError(f"working-point estimator: non-finite input {v0}")
        self._v[0] = v0
        bound_reset(self.table, self.lines, self._v)

    def update(self, v: float) -> None:
        """Account for the command just sent to the actuator: steps (c), (d), (e)."""
        v = float(v)
        if not math.isfinite(v):
            raise ValueError(f"working-point estimator: non-finite command {v}")
        self._v[0] = v
        bound_update(self.table, self.lines, self._v)

    def v_r_max(self) -> float:
        """Input beyond which a rising v surely reaches the ascending boundary."""
        return _limits(self.h_hi, 0.0, self.margin)[0]

    def v_l_min(self) -> float:
        """Input below which a falling v surely reaches the descending boundary."""
        return _limits(0.0, self.g_lo, self.margin)[1]

    def hit_bounds(self) -> tuple[float, float, float, float]:
        """(H_lo, H, G, G_hi): the enclosures of the rising and falling hits."""
        return self.h_lo, self.h_hi, self.g_lo, self.g_hi

    @classmethod
    def batch(cls, estimators: Sequence[WorkingPointBound]) -> BatchWorkingPointBound:
        """The estimators as one batch over N runs, their current states kept (their
        records and envelopes copied, nothing recomputed)."""
        if len(estimators) == 0:
            raise ValueError("batch needs at least one estimator")
        out = BatchWorkingPointBound.__new__(BatchWorkingPointBound)
        out.table = np.concatenate([e.table for e in estimators])
        shapes = {e.lines.shape for e in estimators}
        out.lines = (np.concatenate([e.lines for e in estimators]) if len(shapes) == 1
                     else pad_lines([list(e.lines[0]) for e in estimators]))
        return out


#: The reported limits (:func:`bound_limits`), in its Python form for one bound.
_limits = bound_limits.py_func
