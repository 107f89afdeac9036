"""N independent extended-hysteresis actuators advanced together (eqs. 4-6).

The move of every actuator is the one kernel :func:`hyst_vsc_ros.core.kernels.move`
(the scalar actuator's own map), run over N by the compiled loop
:func:`~hyst_vsc_ros.core.kernels.move_all` on a record array of the actuators'
geometries; the working-point banks of N controllers (:class:`BatchBank`) move by the
same kernel inside :func:`bank_step`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .hysteresis import PARAM_NAMES, HysteresisError, HysteresisParams
from .kernels import GEOMETRY_FIELDS, geometry_table, jit, move, move_all

__all__ = ["BatchBank", "BatchHysteresis", "BatchParams", "concat_params"]


class BatchParams:
    """Parameters of N actuators as arrays, with the derived corners precomputed.

    Parameters
    ----------
    params : sequence of HysteresisParams
        One validated parameter set per actuator (each is checked on construction).
    """

    def __init__(self, params: Sequence[HysteresisParams]) -> None:
        if len(params) == 0:
            raise HysteresisError("BatchParams needs at least one parameter set")
        self.sets: tuple[HysteresisParams, ...] = tuple(params)
        table = np.array([p.as_array() for p in self.sets], dtype=float)
        for j, name in enumerate(PARAM_NAMES):
            setattr(self, name, table[:, j].copy())
        self.v1 = np.array([p.v1 for p in self.sets])
        self.v2 = np.array([p.v2 for p in self.sets])
        self.v3 = np.array([p.v3 for p in self.sets])
        self.v4 = np.array([p.v4 for p in self.sets])
        self.u3 = np.array([p.u3 for p in self.sets])
        self.u4 = np.array([p.u4 for p in self.sets])
        self.c_s = np.array([p.c_s for p in self.sets])
        self.c_i = np.array([p.c_i for p in self.sets])

    def __len__(self) -> int:
        return len(self.sets)

    def lower(self, v: np.ndarray) -> np.ndarray:
        """Ascending boundary L(v) of every actuator (i, b, r, s)."""
        band = np.maximum(self.m_b * v + self.c_b, self.m_r * (v - self.c_r))
        return self._outside(v, band)

    def upper(self, v: np.ndarray) -> np.ndarray:
        """Descending boundary U(v) of every actuator (i, l, t, s)."""
        band = np.minimum(self.m_t * v + self.c_t, self.m_l * (v - self.c_l))
        return self._outside(v, band)

    def _outside(self, v: np.ndarray, band: np.ndarray) -> np.ndarray:
        out = np.where(v >= self.v3, self.m_s * v + self.c_s, band)
        return np.where(v <= self.v4, self.m_i * v + self.c_i, out)


class BatchHysteresis:
    """N extended-hysteresis actuators with memory; ``step`` advances all of them.

    Parameters
    ----------
    params : BatchParams or sequence of HysteresisParams
    v0 : float or array (N,)
        Initial inputs.
    u0 : float or array (N,), optional
        Initial outputs; default the midpoint of Sigma_B at v0.
    project : bool
        Project initial states outside Sigma_B (True) or raise (False).
    """

    def __init__(self, params: BatchParams | Sequence[HysteresisParams],
                 v0: float | np.ndarray = 0.0, u0: float | np.ndarray | None = None,
                 *, project: bool = False) -> None:
        self.params = params if isinstance(params, BatchParams) else BatchParams(params)
        self._geometry = geometry_table(self.params.sets)
        n = len(self.params)
        self.v = np.zeros(n)
        self.u = np.zeros(n)
        self.reset(v0, u0, project=project)

    def __len__(self) -> int:
        return len(self.params)

    def reset(self, v0: float | np.ndarray, u0: float | np.ndarray | None = None,
              *, project: bool = False) -> None:
        """Set the states; same rule as :meth:`ExtendedHysteresis.reset`."""
        n = len(self.params)
        v0 = np.broadcast_to(np.asarray(v0, dtype=float), (n,)).copy()
        lo, hi = self.params.lower(v0), self.params.upper(v0)
        u0 = 0.5 * (lo + hi) if u0 is None else np.broadcast_to(
            np.asarray(u0, dtype=float), (n,)).copy()
        if not (np.all(np.isfinite(v0)) and np.all(np.isfinite(u0))):
            raise HysteresisError("initial states must be finite")
        tol = 1e-9 * (1.0 + np.abs(lo) + np.abs(hi))
        bad = (u0 < lo - tol) | (u0 > hi + tol)
        if bad.any() and not project:
            k = int(np.flatnonzero(bad)[0])
            raise HysteresisError(
                f"initial state {k} (v={v0[k]}, u={u0[k]}) is outside Sigma_B: the output "
                f"must lie in [{lo[k]:.6g}, {hi[k]:.6g}]"
            )
        self.v, self.u = v0, np.clip(u0, lo, hi)

    def step(self, v: float | np.ndarray) -> np.ndarray:
        """Move every input monotonically to ``v``; return the new outputs (a copy).

        A non-finite entry raises :class:`HysteresisError` and no state changes.
        """
        v = np.array(np.broadcast_to(np.asarray(v, dtype=float), self.v.shape))
        if not np.all(np.isfinite(v)):
            raise HysteresisError("hysteresis inputs must be finite")
        u = np.empty_like(v)
        move_all(self._geometry, np.ascontiguousarray(self.v), np.ascontiguousarray(self.u),
                 v, u)
        self.v, self.u = v, u
        return u.copy()

    def rising_hit(self) -> np.ndarray:
        """Per actuator, the input at which a rising move reaches the ascending boundary."""
        p = self.params
        on = (self.v >= p.v3) | (self.v <= p.v4) | (
            self.u <= p.lower(self.v) + 1e-9 * (1.0 + np.abs(self.u)))
        v_u = self.v + (self.u - p.m_r * (self.v - p.c_r)) / (p.m_r - p.m_b)
        return np.where(on, self.v, np.minimum(v_u, p.v3))

    def falling_hit(self) -> np.ndarray:
        """Per actuator, the input at which a falling move reaches the descending boundary."""
        p = self.params
        on = (self.v >= p.v3) | (self.v <= p.v4) | (
            self.u >= p.upper(self.v) - 1e-9 * (1.0 + np.abs(self.u)))
        v_d = self.v - (p.m_l * (self.v - p.c_l) - self.u) / (p.m_l - p.m_t)
        return np.where(on, self.v, np.maximum(v_d, p.v4))


def concat_params(parts: Sequence[BatchParams]) -> BatchParams:
    """One :class:`BatchParams` holding the sets of ``parts`` in order (no recomputation:
    the derived corners are concatenated, so they are bit-identical to the parts')."""
    if not parts:
        raise HysteresisError("concat_params needs at least one BatchParams")
    out = BatchParams.__new__(BatchParams)
    out.sets = tuple(s for p in parts for s in p.sets)
    for name in (*PARAM_NAMES, "v1", "v2", "v3", "v4", "u3", "u4", "c_s", "c_i"):
        setattr(out, name, np.concatenate([getattr(p, name) for p in parts]))
    return out


_BANK_FIELDS = (*PARAM_NAMES, "v1", "v2", "v3", "v4", "u3", "u4", "c_s", "c_i")


@jit
def bank_row(geo: np.ndarray, inv_rb: np.ndarray, inv_lt: np.ndarray, b: float,
             bu: np.ndarray, v: float) -> tuple[float, float]:
    """Move one bank's members from the input b to v (``bu`` in place; each by the kernel
    :func:`~hyst_vsc_ros.core.kernels.move`), then its (max rising, min falling) hit.

    ``geo`` (M,) records of the members' geometries (:func:`.kernels.geometry_table`
    fields), ``inv_rb``, ``inv_lt`` (M,): 1/(m_r - m_b), 1/(m_l - m_t).
    """
    r_best, f_best = -np.inf, np.inf
    for m in range(bu.shape[0]):
        g = geo[m]
        u = bu[m]
        if v != b:
            u = move(g, b, u, v)
            bu[m] = u
        if v >= g.v3 or v <= g.v4:
            rise = fall = v
        else:
            r_v = g.m_r * (v - g.c_r)
            l_v = g.m_l * (v - g.c_l)
            lo = max(g.m_b * v + g.c_b, r_v)
            hi = min(g.m_t * v + g.c_t, l_v)
            tol = 1e-9 * (1.0 + abs(u))
            rise = v if u <= lo + tol else min(v + (u - r_v) * inv_rb[m], g.v3)
            fall = v if u >= hi - tol else max(v - (l_v - u) * inv_lt[m], g.v4)
        r_best = max(r_best, rise)
        f_best = min(f_best, fall)
    return r_best, f_best


@jit
def bank_step(geo: np.ndarray, inv_rb: np.ndarray, inv_lt: np.ndarray, bv: np.ndarray,
              bu: np.ndarray, v: np.ndarray, rise_max: np.ndarray, fall_min: np.ndarray
              ) -> None:
    """:func:`bank_row` of every bank i, from bv[i] to v[i] (then bv[i] = v[i]).

    ``geo``, ``inv_rb``, ``inv_lt`` (R, M): R = 1 (shared sets) or N.
    """
    shared = geo.shape[0] == 1
    for i in range(bu.shape[0]):
        row = 0 if shared else i
        rise_max[i], fall_min[i] = bank_row(geo[row], inv_rb[row], inv_lt[row], bv[i],
                                            bu[i], v[i])
        bv[i] = v[i]


class BatchBank:
    """The working-point banks of N controllers advanced together (batch protocol).

    The update and the hits run in one compiled pass,
    :func:`bank_step` (``compiled`` False: its Python
    form, the same numbers, for small checks).

    The batch form of :class:`~hyst_vsc_ros.core.working_point.WorkingPointEstimator`:
    bank i is row i of (N, M) arrays (a bank smaller than M is padded with copies of
    its first member, which changes no maximum or minimum); the parameter arrays are
    (1, M) when every bank holds the same sets, as in a sweep.  Every formula is the
    estimator's own, element by element, so bank i gives the same v_r^max, v_l^min as
    estimator i to the last bit.  Protocol: :meth:`v_r_max`, :meth:`v_l_min` (N,),
    :meth:`update` (v (N,)), :meth:`reset` (v0 (N,)).

    Build it with ``WorkingPointEstimator.batch(estimators)`` (the estimators' current
    states are copied; the estimators are not changed).
    """

    def __init__(self, params: Sequence[BatchParams], margin: Sequence[float],
                 v: Sequence[float], u: Sequence[np.ndarray], *,
                 compiled: bool | None = None) -> None:
        sizes = np.array([len(p) for p in params], dtype=np.intp)
        width = int(sizes.max())
        slots = [np.concatenate([np.arange(k), np.zeros(width - k, dtype=np.intp)])
                 for k in sizes]
        first = params[0]
        shared = all(len(p) == width and all(np.array_equal(getattr(p, f), getattr(first, f))
                                             for f in _BANK_FIELDS) for p in params)
        for name in _BANK_FIELDS:
            rows = [getattr(first, name)] if shared else [
                getattr(p, name)[ix] for p, ix in zip(params, slots, strict=True)]
            setattr(self, name, np.stack(rows))
        self.sizes = sizes
        local = np.stack(slots)
        self._upper_half = local >= (sizes // 2)[:, None]
        self._upper_half &= ~(np.arange(width)[None, :] >= sizes[:, None])  # padding: lower
        self.margin = np.asarray(margin, dtype=float).copy()
        self._inv_rb = 1.0 / (self.m_r - self.m_b)
        self._inv_lt = 1.0 / (self.m_l - self.m_t)
        self.v = np.asarray(v, dtype=float).copy()
        self.u = np.stack([np.asarray(ui, dtype=float)[ix] for ui, ix in zip(u, slots,
                                                                              strict=True)])
        self._hits: tuple[np.ndarray, np.ndarray] | None = None
        self.compiled = True if compiled is None else bool(compiled)
        self._geometry = np.recarray(self.m_r.shape, dtype=geometry_table([]).dtype)
        for f in GEOMETRY_FIELDS:
            self._geometry[f] = getattr(self, f)

    @classmethod
    def from_estimators(cls, estimators: Sequence, *, compiled: bool | None = None
                        ) -> BatchBank:
        """From bank estimators (``_params``, ``margin``, ``v``, ``u``), at their current state.

        ``compiled``: use the numba kernel (default: when numba is installed).
        """
        ests = list(estimators)
        return cls([e._params for e in ests], [e.margin for e in ests],
                   [e.v for e in ests], [e.u for e in ests],
                   compiled=compiled)

    def _kernel(self, v: np.ndarray) -> None:
        rise, fall = np.empty(len(self.v)), np.empty(len(self.v))
        step = bank_step if self.compiled else bank_step.py_func
        step(self._geometry, self._inv_rb, self._inv_lt, self.v, self.u, v, rise, fall)
        self._hits = (rise, fall)

    def __len__(self) -> int:
        return len(self.sizes)

    def _bounds(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """BatchParams.lower / upper at the inputs v (N, 1)."""
        band_lo = np.maximum(self.m_b * v + self.c_b, self.m_r * (v - self.c_r))
        band_hi = np.minimum(self.m_t * v + self.c_t, self.m_l * (v - self.c_l))
        out = []
        for band in (band_lo, band_hi):
            band = np.where(v >= self.v3, self.m_s * v + self.c_s, band)
            out.append(np.where(v <= self.v4, self.m_i * v + self.c_i, band))
        return out[0], out[1]

    def reset(self, v0: float | np.ndarray) -> None:
        """Each bank restarts at its v0 with both boundaries of Sigma_B (estimator rule)."""
        self.v = np.broadcast_to(np.asarray(v0, dtype=float), self.sizes.shape).copy()
        lo, hi = self._bounds(self.v[:, None])
        self.u = np.where(self._upper_half, hi, lo)
        self._hits = None

    def update(self, v: np.ndarray) -> None:
        """Drive bank i with command v[i]; a bank whose v[i] equals its input stays."""
        v = np.asarray(v, dtype=float)
        if not np.all(np.isfinite(v)):
            raise ValueError("working-point estimator: non-finite command")
        self._kernel(np.array(v, dtype=float))

    def _hit_extremes(self) -> tuple[np.ndarray, np.ndarray]:
        if self._hits is None:
            self._kernel(self.v.copy())  # no move: only the hits
        return self._hits

    def v_r_max(self) -> np.ndarray:
        """Per controller, the worst-case input at which a rising v reaches the boundary."""
        return self._hit_extremes()[0] + self.margin

    def v_l_min(self) -> np.ndarray:
        """Per controller, the worst-case input at which a falling v reaches the boundary."""
        return self._hit_extremes()[1] - self.margin
