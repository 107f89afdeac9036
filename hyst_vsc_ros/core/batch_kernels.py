"""Compiled loops of the batch simulator's hot parts (numba).

Each loop runs over the N runs of a batch with the same floating-point operations in
the same order as the scalar code it stands for, so it gives the scalar numbers:

* :func:`bank_step`    -- the working-point banks: each member moved by the kernel
  :func:`~hyst_vsc_ros.core.kernels.move`, then the extreme hits;
* :func:`sliding_law`  -- ``SlidingModeLaw.compute`` without the estimator update,
  given each run's w, r and ρ(x);
* :func:`rk4_one_link`, :func:`rk4_mass_spring` -- the batch forms of those plants'
  ZOH RK4.

:data:`KERNELS` is None without numba; the numpy forms of the law and the plants then
run (the bank runs ``bank_step``'s Python form).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from .kernels import jit, move

__all__ = ["KERNELS", "bank_step", "rk4_mass_spring", "rk4_one_link", "sliding_law"]

HOLD, BLEND, NONE = 7, 6, -1  # SEGMENT_CODES["hold"], ["blend"]; NONE: branch not needed

try:  # optional accelerator (the "fast" extra)
    import numba
except ImportError:  # pragma: no cover - depends on the installation
    _JIT = None
else:
    # error_model="numpy": x/0 gives inf/nan as in numpy (the laws skip such segments)
    _JIT = numba.njit(cache=True, nogil=True, error_model="numpy")


def _compiled(fn):
    """``fn`` compiled (lazily, cached on disk) when numba is installed, else ``fn``."""
    return _JIT(fn) if _JIT is not None else fn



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


@_compiled
def _branch(i, up, w, r, rho, vr, vl, order, seg, theta):  # pragma: no cover - compiled
    """SlidingModeLaw.branch of run i: (v, segment code, Θ); (nan, HOLD, nan) if none.

    ``seg`` (11, N, 6): m̂, ĉ, ρ_m, ρ_c, corner lo, corner hi, shifted, usable;
    ``theta`` (4, N): margin rule (1/0), fraction, offset.
    """
    for p in range(order.shape[1]):
        j = order[i, p]
        if j < 0:
            break
        if seg[7, i, j] == 0.0:
            continue
        m_hat, c_hat, rho_m, rho_c = seg[0, i, j], seg[1, i, j], seg[2, i, j], seg[3, i, j]
        if seg[6, i, j] != 0.0:
            v_e = c_hat - w / (r * m_hat)
            num = rho + r * (m_hat + rho_m) * rho_c + r * rho_m * abs(c_hat - v_e)
        else:
            v_e = -c_hat / m_hat - w / (r * m_hat)
            num = rho + r * rho_c + r * rho_m * abs(v_e)
        f_bar = num / (r * (m_hat - rho_m))
        f_bar = max(f_bar, 1e-12)
        if up:
            lo = max(max(v_e + f_bar, vr), seg[4, i, j])
            hi = seg[5, i, j]
        else:
            lo = seg[4, i, j]
            hi = min(min(v_e - f_bar, vl), seg[5, i, j])
        if not (math.isfinite(v_e) and math.isfinite(f_bar)):
            continue
        if not lo < hi:
            continue
        if up:
            th_lo, th_hi = (lo - v_e) / f_bar, (hi - v_e) / f_bar
        else:
            th_lo, th_hi = (v_e - hi) / f_bar, (v_e - lo) / f_bar
        if math.isinf(th_hi):
            th = th_lo + theta[2, i]
        else:
            th = th_lo + theta[1, i] * (th_hi - th_lo)
            if theta[0, i] != 0.0:
                th = min(th_lo + theta[2, i], th)
        return (v_e + th * f_bar if up else v_e - th * f_bar), j, th
    return math.nan, HOLD, math.nan


@_compiled
def sliding_law(x1, x2, w_x, r_x, rho_x, vr, vl, plant, seg, theta, up, down, last_v,
                out_v, out_s, out_seg, out_theta, out_feas):  # pragma: no cover - compiled
    """SlidingModeLaw.compute for every run, given v_r^max (vr) and v_l^min (vl).

    ``w_x``, ``r_x``, ``rho_x`` (N,): w, r and ρ(x) of the nominal plant at x (its
    model's ``batch_terms``); ``plant`` (4, N): λ, x_ref, ρ_d, ε.  ``last_v`` is
    updated in place (the held command).
    """
    for i in range(x1.shape[0]):
        lam = plant[0, i]
        a, b = x1[i], x2[i]
        s = b + lam * (a - plant[1, i])
        out_s[i] = s
        held = not (math.isfinite(a) and math.isfinite(b) and math.isfinite(s))
        w = r = rho = 0.0
        if not held:
            w, r, rho = w_x[i], r_x[i], rho_x[i]
            held = not (math.isfinite(r) and r > 0)
        v, code, th, feasible = math.nan, HOLD, math.nan, False
        if not held:
            rho = rho + plant[2, i] * 1.0
            eps = plant[3, i]
            if eps > 0:
                sigma = s / eps
            else:
                sigma = math.copysign(1.0, s) if s != 0 else 0.0
            sigma = min(1.0, max(-1.0, sigma))
            v_up, seg_up, th_up = math.nan, NONE, math.nan
            v_dn, seg_dn, th_dn = math.nan, NONE, math.nan
            if sigma < 1.0:
                v_up, seg_up, th_up = _branch(i, True, w, r, rho, vr[i], vl[i], up, seg, theta)
            if sigma > -1.0:
                v_dn, seg_dn, th_dn = _branch(i, False, w, r, rho, vr[i], vl[i], down, seg,
                                              theta)
            if sigma <= -1.0:
                v, code, th = v_up, seg_up, th_up
            elif sigma >= 1.0:
                v, code, th = v_dn, seg_dn, th_dn
            else:
                v = v_up * (1.0 - sigma) / 2.0 + v_dn * (1.0 + sigma) / 2.0
                code, th = BLEND, math.nan
            feasible = code != HOLD and seg_up != HOLD and seg_dn != HOLD
            held = not math.isfinite(v)
        if held:
            v, code, th, feasible = last_v[i], HOLD, math.nan, False
        last_v[i] = v
        out_v[i], out_seg[i], out_theta[i], out_feas[i] = v, code, th, feasible


@_compiled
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


@_compiled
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


#: The compiled kernels, or None when numba is not installed.
KERNELS: SimpleNamespace | None = None if _JIT is None else SimpleNamespace(
    bank_step=bank_step, sliding_law=sliding_law, rk4_one_link=rk4_one_link,
    rk4_mass_spring=rk4_mass_spring)
