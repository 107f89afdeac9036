"""The exact map Phi_h (eqs. 4-6) over a whole input record, vectorised per monotone run.

Between two reversals the input moves monotonically, and every sample of that run is
one monotone move from the run's first state (rate independence): the output is
``clip(u0 + m (v - v0), L(v), U(v))`` inside [v4, v3] and s or i beyond, exactly as
:func:`hyst_vsc_ros.core.hysteresis._move` computes it one sample at a time
(test_identify.py checks the two agree to 1e-12 on random records).  Only the runs'
starting states are sequential (a few scalar operations per run); the samples are
then one numpy expression over the whole record: the identification simulates the
record many times (output-error refinement).

Parameters are taken as a plain float vector in ``PARAM_NAMES`` order and are not
validated, so an optimiser may probe any vector; :func:`geometry_ok` says whether it is
a loop.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SEGMENT_LABELS", "corners", "directions", "geometry_ok", "labels", "runs",
           "simulate_path"]

#: Label codes of :func:`labels`: the six lines, then the interior (inner lines).
SEGMENT_LABELS: tuple[str, ...] = ("i", "b", "r", "s", "t", "l", "interior")


def corners(theta: np.ndarray) -> dict[str, float]:
    """v1..v4, u3, u4, c_s, c_i of a parameter vector (Section 2.1, as HysteresisParams)."""
    m_r, m_l, m_t, m_b, m_s, m_i, c_r, c_t, c_l, c_b = (float(x) for x in theta)
    v1 = (m_l * c_l + c_t) / (m_l - m_t)
    v2 = (m_r * c_r + c_b) / (m_r - m_b)
    v3 = (m_r * c_r + c_t) / (m_r - m_t)
    v4 = (m_l * c_l + c_b) / (m_l - m_b)
    u3, u4 = m_t * v3 + c_t, m_b * v4 + c_b
    return {"v1": v1, "v2": v2, "v3": v3, "v4": v4, "u3": u3, "u4": u4,
            "c_s": u3 - m_s * v3, "c_i": u4 - m_i * v4}


def geometry_ok(theta: np.ndarray) -> bool:
    """The loop conditions of :class:`~hyst_vsc_ros.core.hysteresis.HysteresisParams`."""
    m_r, m_l, m_t, m_b, m_s, m_i = (float(x) for x in theta[:6])
    if not np.all(np.isfinite(theta)) or m_t < 0 or m_b < 0 or min(m_s, m_i) <= 0:
        return False
    if not (m_r > max(m_t, m_b) and m_l > max(m_t, m_b)):
        return False
    c = corners(theta)
    return c["v4"] <= c["v1"] <= c["v3"] and c["v4"] <= c["v2"] <= c["v3"]


def directions(v: np.ndarray, v0: float) -> np.ndarray:
    """Direction of each sample's move (+1 rising, -1 falling; K,).

    Sample k is the move from v[k-1] (v0 for k = 0) to v[k]; a move of zero length takes
    the direction of the last real move before it (the first real move's, at the start;
    +1 if v never moves).
    """
    d = np.sign(np.diff(np.concatenate(([v0], v))))
    nz = np.flatnonzero(d)
    if nz.size == 0:
        return np.ones(len(v))
    fill = np.maximum.accumulate(np.where(d != 0, np.arange(len(d)), -1))
    fill[fill < 0] = nz[0]
    return d[fill]


def runs(v: np.ndarray, v0: float) -> tuple[np.ndarray, np.ndarray]:
    """Start indices and directions (+1 rising, -1 falling) of the monotone runs of ``v``
    (moves of zero length join the run they are in, :func:`directions`)."""
    dd = directions(v, v0)
    starts = np.concatenate(([0], np.flatnonzero(np.diff(dd)) + 1))
    return starts, dd[starts]


def simulate_path(theta: np.ndarray, v: np.ndarray, v0: float, u0: float,
                  run_starts: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Outputs u_k of the map from state (v0, u0) under inputs v_k (module docstring).

    Parameters
    ----------
    theta : numpy.ndarray
        (10,) parameters in ``PARAM_NAMES`` order.
    v : numpy.ndarray
        (K,) inputs.
    v0, u0 : float
        The state before the first sample, in Sigma_B of ``theta``.
    run_starts : tuple, optional
        ``runs(v, v0)``, when the caller simulates the same inputs many times.

    Returns
    -------
    numpy.ndarray
        (K,) outputs.
    """
    m_r, m_l, m_t, m_b, m_s, m_i, c_r, c_t, c_l, c_b = (float(x) for x in theta)
    c = corners(theta)
    v3, v4, u3, u4, c_s, c_i = c["v3"], c["v4"], c["u3"], c["u4"], c["c_s"], c["c_i"]
    v = np.asarray(v, dtype=float)
    lo = np.maximum(m_b * v + c_b, m_r * (v - c_r))
    hi = np.minimum(m_t * v + c_t, m_l * (v - c_l))
    starts, dirs = runs(v, v0) if run_starts is None else run_starts
    ends = np.append(starts[1:], len(v))
    # each run's starting state (vs, us) and slope, in scalar floats (the same IEEE
    # operations as the array expression below, so the run's last output is that of
    # the array); then every sample at once
    n_runs = len(starts)
    run_v, run_u, run_m = np.empty(n_runs), np.empty(n_runs), np.empty(n_runs)
    last_v, last_lo, last_hi = v[ends - 1].tolist(), lo[ends - 1].tolist(), hi[ends - 1].tolist()
    vs, us = float(v0), float(u0)
    for r, d in enumerate(dirs.tolist()):
        if d > 0:
            if vs <= v4:
                vs, us = v4, u4
            m = m_b
        else:
            if vs >= v3:
                vs, us = v3, u3
            m = m_t
        run_v[r], run_u[r], run_m[r] = vs, us, m
        x = last_v[r]
        out = min(max(us + m * (x - vs), last_lo[r]), last_hi[r])
        if x >= v3:
            out = m_s * x + c_s
        if x <= v4:
            out = m_i * x + c_i
        if x == vs:
            out = us
        vs, us = x, out
    count = ends - starts
    vs_k, us_k = np.repeat(run_v, count), np.repeat(run_u, count)
    u = np.minimum(np.maximum(us_k + np.repeat(run_m, count) * (v - vs_k), lo), hi)
    for mask, m, c0 in ((v >= v3, m_s, c_s), (v <= v4, m_i, c_i)):
        u[mask] = m * v[mask] + c0
    same = v == vs_k
    u[same] = us_k[same]
    return u


def labels(theta: np.ndarray, v: np.ndarray, u: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Index into :data:`SEGMENT_LABELS` of each state (v_k, u_k) of a path of ``theta``.

    s beyond v3, i beyond v4; inside, the ascending boundary is b left of v2 and r right
    of it, the descending one l left of v1 and t right of it; anything else is interior.
    ``tol`` is relative to 1 + |u|.
    """
    c = corners(theta)
    m_r, m_l, m_t, m_b, _m_s, _m_i, c_r, c_t, c_l, c_b = (float(x) for x in theta)
    lo = np.maximum(m_b * v + c_b, m_r * (v - c_r))
    hi = np.minimum(m_t * v + c_t, m_l * (v - c_l))
    eps = tol * (1.0 + np.abs(u))
    out = np.full(len(v), SEGMENT_LABELS.index("interior"), dtype=np.int8)
    on_lo = np.abs(u - lo) <= eps
    on_hi = np.abs(u - hi) <= eps
    out[on_hi & (v < c["v1"])] = SEGMENT_LABELS.index("l")
    out[on_hi & (v >= c["v1"])] = SEGMENT_LABELS.index("t")
    out[on_lo & (v < c["v2"])] = SEGMENT_LABELS.index("b")
    out[on_lo & (v >= c["v2"])] = SEGMENT_LABELS.index("r")
    out[v >= c["v3"]] = SEGMENT_LABELS.index("s")
    out[v <= c["v4"]] = SEGMENT_LABELS.index("i")
    return out
