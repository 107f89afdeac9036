"""N independent extended-hysteresis actuators advanced in one numpy call (eqs. 4-6).

The same exact map as :mod:`hyst_vsc_ros.core.hysteresis`, written with array operations:
for every actuator k, a monotone move of the input from v0[k] to v[k] gives::

    u[k] = s_k(v[k])                                   if v[k] >= v3[k]
    u[k] = i_k(v[k])                                   if v[k] <= v4[k]
    u[k] = clip(u0' + m (v[k] - v0'), L_k(v[k]), U_k(v[k]))   otherwise

with m = m_b[k] when rising and m_t[k] when falling, and (v0', u0') the state, or the
corner P4 (rising from the i half line) or P3 (falling from the s half line).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .hysteresis import PARAM_NAMES, HysteresisError, HysteresisParams

__all__ = ["BatchHysteresis", "BatchParams"]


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
        p = self.params
        v = np.broadcast_to(np.asarray(v, dtype=float), self.v.shape)
        if not np.all(np.isfinite(v)):
            raise HysteresisError("hysteresis inputs must be finite")
        rising = v > self.v
        v0 = np.where(rising & (self.v <= p.v4), p.v4, self.v)
        u0 = np.where(rising & (self.v <= p.v4), p.u4, self.u)
        falling_from_s = ~rising & (self.v >= p.v3)
        v0 = np.where(falling_from_s, p.v3, v0)
        u0 = np.where(falling_from_s, p.u3, u0)
        line = u0 + np.where(rising, p.m_b, p.m_t) * (v - v0)
        band_lo = np.maximum(p.m_b * v + p.c_b, p.m_r * (v - p.c_r))
        band_hi = np.minimum(p.m_t * v + p.c_t, p.m_l * (v - p.c_l))
        u = p._outside(v, np.minimum(np.maximum(line, band_lo), band_hi))
        self.u = np.where(v == self.v, self.u, u)
        self.v = v.copy()
        return self.u.copy()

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
