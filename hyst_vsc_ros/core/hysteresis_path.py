"""The exact path of the extended hysteresis (eqs. 4-6) under a sampled input, and test inputs.

Between two samples the input moves monotonically and the output of eqs. (4)-(6) is
piecewise linear in v, with kinks only where the inner line of slope m_b (rising) or
m_t (falling) meets a boundary line (the points v_u, v_g when rising, v_d, v_h when
falling, the sign of v_h corrected) or where the boundary changes line (the corners
v1..v4).  :func:`exact_path` inserts those abscissas, so straight segments between the
returned vertices are the true path, not an interpolation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .hysteresis import ExtendedHysteresis, HysteresisError, HysteresisParams

__all__ = ["exact_path", "kink_abscissas", "make_signal"]


def kink_abscissas(p: HysteresisParams, v0: float, u0: float, v: float) -> list[float]:
    """Abscissas strictly between v0 and v where the path of the move may have a kink.

    Parameters
    ----------
    p : HysteresisParams
        The characteristic (eq. 3).
    v0, u0 : float
        The state before the move, in Sigma_B.
    v : float
        The input the move ends at.

    Returns
    -------
    list of float
        In the order the move passes them (descending for a falling move): the corners
        v1..v4 and, for a start inside the loop, where the inner line
        u = m (v - v0) + u0 (m = m_b rising, m_t falling) meets r, l, t and b.
    """
    if v == v0:
        return []
    cands = [p.v1, p.v2, p.v3, p.v4]
    if p.v4 < v0 < p.v3:
        m = p.m_b if v > v0 else p.m_t
        c0 = u0 - m * v0
        cands.append((p.m_r * p.c_r + c0) / (p.m_r - m))  # meets r
        cands.append((p.m_l * p.c_l + c0) / (p.m_l - m))  # meets l
        if m != p.m_t:
            cands.append((p.c_t - c0) / (m - p.m_t))  # meets t
        if m != p.m_b:
            cands.append((c0 - p.c_b) / (p.m_b - m))  # meets b (v_h, sign corrected)
    lo, hi = min(v0, v), max(v0, v)
    inside = sorted({x for x in cands if lo < x < hi and math.isfinite(x)})
    return inside if v > v0 else inside[::-1]


def exact_path(params: HysteresisParams, v_signal: Sequence[float] | np.ndarray,
               v0: float | None = None, u0: float | None = None, *,
               project: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices (v, u) of the exact path (eqs. 4-6) and the sample index k of each vertex.

    Parameters
    ----------
    params : HysteresisParams
        The characteristic.
    v_signal : array_like
        (K,) input samples; each is a monotone move from the previous one.
    v0, u0 : float, optional
        Initial state (default: the first sample and the midpoint of Sigma_B there).
    project : bool
        Project an initial state outside Sigma_B onto it (as
        :class:`~hyst_vsc_ros.core.hysteresis.ExtendedHysteresis`) instead of raising.

    Returns
    -------
    v, u, k : numpy.ndarray
        (N,) vertices and the sample each belongs to: index 0 is the initial state, the
        vertices of move k carry index k.

    Raises
    ------
    ValueError
        The signal is empty.
    HysteresisError
        A sample is not finite, or the initial state is outside Sigma_B.
    """
    vs = np.asarray(v_signal, dtype=float).ravel()
    if vs.size == 0:
        raise ValueError("the input signal is empty")
    act = ExtendedHysteresis(params, v0=float(vs[0]) if v0 is None else v0, u0=u0,
                             project=project)
    pv, pu, pk = [act.v], [act.u], [0]
    for k, v in enumerate(vs.tolist(), start=1):
        if not math.isfinite(v):
            raise HysteresisError(f"sample {k} of the input signal is not finite: {v}")
        for b in kink_abscissas(params, act.v, act.u, v):
            pu.append(act.step(b))
            pv.append(b)
            pk.append(k)
        pu.append(act.step(v))
        pv.append(v)
        pk.append(k)
    return np.array(pv), np.array(pu), np.array(pk)


def make_signal(kind: str, params: HysteresisParams, samples: int = 400,
                cycles: float | None = None) -> np.ndarray:
    """A test input centred on the loop whose first swing passes both corners P3, P4.

    Parameters
    ----------
    kind : str
        ``"sine"``: constant amplitude (2 cycles by default); ``"decaying"``: the
        amplitude falls to 1/12 over 6 cycles (default), so the path shows nested
        inner loops.
    params : HysteresisParams
        The loop the signal is centred on (amplitude 1.5 × its half width, >= 0.375).
    samples : int
        Number of samples K.
    cycles : float, optional
        Number of periods.

    Returns
    -------
    numpy.ndarray
        (K,) input samples.
    """
    center = 0.5 * (params.v3 + params.v4)
    amp = 1.5 * max(0.5 * (params.v3 - params.v4), 0.25)
    if kind == "sine":
        t = np.linspace(0.0, 2.0 if cycles is None else cycles, samples)
        return center + amp * np.sin(2.0 * np.pi * t)
    if kind == "decaying":
        n = 6.0 if cycles is None else cycles
        t = np.linspace(0.0, n, samples)
        return center + amp * np.exp(-t * math.log(12.0) / n) * np.sin(2.0 * np.pi * t)
    raise ValueError(f"unknown signal {kind!r}; expected sine, decaying or a CSV file")
