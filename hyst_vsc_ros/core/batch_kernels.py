"""Compiled loops of the batch simulator's hot parts (numba).

Each loop runs over the N runs of a batch with the same floating-point operations in
the same order as the scalar code it stands for, so it gives the scalar numbers:

* :func:`bank_step`    -- the working-point banks: each member moved by the kernel
  :func:`~hyst_vsc_ros.core.kernels.move`, then the extreme hits;
* :func:`rk4_one_link`, :func:`rk4_mass_spring` -- the batch forms of those plants'
  ZOH RK4.
"""

from __future__ import annotations

import math

import numpy as np

from .kernels import jit, move

__all__ = ["bank_step", "rk4_mass_spring", "rk4_one_link"]


@jit
def bank_step(geo, inv_rb, inv_lt, bv, bu, v, rise_max, fall_min):  # pragma: no cover
    """Move bank i from bv[i] to v[i] (in place; each member by the kernel
    :func:`~hyst_vsc_ros.core.kernels.move`), then its (max rising, min falling) hit.

    ``geo`` (R, M) records of the members' geometries (:func:`.kernels.geometry_table`
    fields), ``inv_rb``, ``inv_lt`` (R, M): 1/(m_r - m_b), 1/(m_l - m_t); R = 1 (shared
    sets) or N.
    """
    n, width = bu.shape
    shared = geo.shape[0] == 1
    for i in range(n):
        vi, b = v[i], bv[i]
        row = 0 if shared else i
        r_best, f_best = -np.inf, np.inf
        for m in range(width):
            g = geo[row, m]
            u = bu[i, m]
            if vi != b:
                u = move(g, b, u, vi)
                bu[i, m] = u
            if vi >= g.v3 or vi <= g.v4:
                rise = fall = vi
            else:
                r_v = g.m_r * (vi - g.c_r)
                l_v = g.m_l * (vi - g.c_l)
                lo = max(g.m_b * vi + g.c_b, r_v)
                hi = min(g.m_t * vi + g.c_t, l_v)
                tol = 1e-9 * (1.0 + abs(u))
                rise = vi if u <= lo + tol else min(vi + (u - r_v) * inv_rb[row, m], g.v3)
                fall = vi if u >= hi - tol else max(vi - (l_v - u) * inv_lt[row, m], g.v4)
            r_best = max(r_best, rise)
            f_best = min(f_best, fall)
        bv[i] = vi
        rise_max[i] = r_best
        fall_min[i] = f_best


@jit
def rk4_one_link(a1, a2, a3, plan, x1, x2, u, o1, o2):  # pragma: no cover - compiled
    """OneLinkRobot.zoh_kernel (eq. 11) for every run; ``plan`` rows (h, h/2, h/6)."""
    for i in range(x1.shape[0]):
        p, q, r, X1, X2, U = a1[i], a2[i], a3[i], x1[i], x2[i], u[i]
        for j in range(plan.shape[0]):
            h, hh, h6 = plan[j, 0], plan[j, 1], plan[j, 2]
            b1 = -p * X2 + q * X2 * X2 * math.cos(X1) - r * math.sin(X1) + U
            y1, y2 = X1 + hh * X2, X2 + hh * b1
            b2 = -p * y2 + q * y2 * y2 * math.cos(y1) - r * math.sin(y1) + U
            z1, z2 = X1 + hh * y2, X2 + hh * b2
            b3 = -p * z2 + q * z2 * z2 * math.cos(z1) - r * math.sin(z1) + U
            w1, w2 = X1 + h * z2, X2 + h * b3
            b4 = -p * w2 + q * w2 * w2 * math.cos(w1) - r * math.sin(w1) + U
            X1 = X1 + h6 * (X2 + 2.0 * y2 + 2.0 * z2 + w2)
            X2 = X2 + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        o1[i], o2[i] = X1, X2


@jit
def rk4_mass_spring(k, c, inv_m, plan, x1, x2, u, o1, o2):  # pragma: no cover - compiled
    """plants.rk4_two_state with MassSpringDamper.two_state_rhs for every run."""
    for i in range(x1.shape[0]):
        kk, cc, im, X1, X2, U = k[i], c[i], inv_m[i], x1[i], x2[i], u[i]
        for j in range(plan.shape[0]):
            h, hh, h6 = plan[j, 0], plan[j, 1], plan[j, 2]
            a1, b1 = X2, (U - kk * X1 - cc * X2) * im
            p1, p2 = X1 + hh * a1, X2 + hh * b1
            a2, b2 = p2, (U - kk * p1 - cc * p2) * im
            q1, q2 = X1 + hh * a2, X2 + hh * b2
            a3, b3 = q2, (U - kk * q1 - cc * q2) * im
            r1, r2 = X1 + h * a3, X2 + h * b3
            a4, b4 = r2, (U - kk * r1 - cc * r2) * im
            X1 = X1 + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            X2 = X2 + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        o1[i], o2[i] = X1, X2

