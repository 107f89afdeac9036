"""Identify a plant's parameters, and a guaranteed box, from a record (t_k, x_k, u_k).

The plant is x' = h0(x) + Φ(x) p + g(x) u (eq. 1 with :meth:`Plant.regressor`): affine
in its parameters p, u_k held from t_k to t_(k+1) (zero-order hold).  Integrating the
equation of a state x_i over a window [t_k, t_(k+M)], with the trapezoid rule on each
interval, gives one strip in parameter space per window::

    y_w = a_w · p + e_w,    |e_w| <= E_w

E_w adds the measurement error at the window's ends, the trapezoid rule's error (a
bound on |x_i'''| from the model along the data, times :data:`SAFETY_JERK`) and the
measurement errors through the model terms (times :data:`SAFETY_CORNERS`); the table
and its reasons: docs/identification.md, "The plant".  The box is the tightest
axis-aligned box of the strips' intersection (2P linear programs,
:func:`.identify_box.strip_box`), over windows of several lengths; the estimate is a
weighted least-squares fit with the model's estimate of the trapezoid error removed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .identify_box import BoxError, strip_box
from .plants import Plant

__all__ = ["DEFAULT_WINDOWS", "MIN_SAMPLES", "PlantIdentification", "PlantIdentifyError",
           "identify_plant", "model_terms"]

#: Window lengths (in samples) of the strips.
DEFAULT_WINDOWS: tuple[int, ...] = (1, 4, 16, 64, 256)
#: Fewest samples a record must have.
MIN_SAMPLES = 10
#: Safety factor on the model's |x_i'''| between samples (the truncation bound).
SAFETY_JERK = 4.0
#: Safety factor on the corner deviations of the model terms (exact to first order).
SAFETY_CORNERS = 2.0
#: Parameters' magnitudes in the error terms: this times the larger of the fit and the
#: prior box's extreme |p̂| + rho.
PRIOR_FACTOR = 1.5
#: Relative rounding allowance of each strip (cumulative sums over the record).
_ROUND = 1e-12


class PlantIdentifyError(ValueError):
    """The record cannot give the plant's parameters; the message names the rule."""


@dataclass
class PlantIdentification:
    """What :func:`identify_plant` found.

    ``fit`` is the weighted least-squares estimate; ``box`` (with noise bounds)
    ``{name: (low, high)}``; :attr:`estimate` the box centre, or the fit without a box.
    ``budget`` is the largest contribution of each error term to a strip's half width
    (end points, truncation, model terms), ``jerk_bound`` the largest J per equation,
    ``magnitude`` the parameters' magnitudes the error terms assumed.
    """

    names: tuple[str, ...]
    fit: dict[str, float]
    box: dict[str, tuple[float, float]] | None
    windows: tuple[int, ...]
    strips: int
    constraints: int
    residual_rms: float
    noise: dict[str, float] | None
    jerk_bound: dict[str, float]
    budget: dict[str, float]
    magnitude: dict[str, float]
    notes: list[str] = field(default_factory=list)

    @property
    def estimate(self) -> dict[str, float]:
        if self.box is None:
            return dict(self.fit)
        return {k: 0.5 * (lo + hi) for k, (lo, hi) in self.box.items()}

    def half_widths(self) -> dict[str, float]:
        if self.box is None:
            raise PlantIdentifyError("no box: identify_plant was run without noise bounds")
        return {k: 0.5 * (hi - lo) for k, (lo, hi) in self.box.items()}

    def contains(self, params: Mapping[str, float]) -> bool:
        """Whether every parameter of ``params`` is inside the box."""
        if self.box is None:
            return False
        return all(lo <= float(params[k]) <= hi for k, (lo, hi) in self.box.items())


# ---------------------------------------------------------------- model terms
def _hg(plant: Plant) -> Callable[[float, float], tuple[float, float, float, float]]:
    hg2 = getattr(plant, "hg2", None)
    if hg2 is not None:
        return hg2

    def hg(x1: float, x2: float) -> tuple[float, float, float, float]:
        x = np.array([x1, x2])
        h, g = plant.h(x), plant.g(x)
        return float(h[0]), float(h[1]), float(g[0]), float(g[1])

    return hg


def model_terms(plant: Plant, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(h0, g, Φ) at each state of ``x`` (K, 2): shapes (K, 2), (K, 2), (K, 2, P).

    h0 = h - Φ p with p the parameters of ``plant``: the drift without its uncertain
    part (zero for this package's plants).
    """
    hg = _hg(plant)
    p = np.array(list(plant.params().values()), dtype=float)
    k = len(x)
    phi = np.empty((k, 2, len(p)))
    hgs = np.empty((k, 4))
    for j in range(k):
        x1, x2 = float(x[j, 0]), float(x[j, 1])
        phi[j] = plant.regressor(np.array([x1, x2]))
        hgs[j] = hg(x1, x2)
    h0 = hgs[:, :2] - phi @ p
    return h0, hgs[:, 2:], phi


def _deviation(plant: Plant, x: np.ndarray, dx: tuple[float, float],
               terms: tuple[np.ndarray, np.ndarray, np.ndarray]
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Largest |change| of h0, g, Φ over the error box x ± dx of each sample (its four
    corners, times :data:`SAFETY_CORNERS`; the corners are exact to first order)."""
    h0, g, phi = terms
    d_h0, d_g, d_phi = np.zeros_like(h0), np.zeros_like(g), np.zeros_like(phi)
    for s1 in (-1.0, 1.0):
        for s2 in (-1.0, 1.0):
            c_h0, c_g, c_phi = model_terms(plant, x + np.array([s1 * dx[0], s2 * dx[1]]))
            d_h0 = np.maximum(d_h0, np.abs(c_h0 - h0))
            d_g = np.maximum(d_g, np.abs(c_g - g))
            d_phi = np.maximum(d_phi, np.abs(c_phi - phi))
    return SAFETY_CORNERS * d_h0, SAFETY_CORNERS * d_g, SAFETY_CORNERS * d_phi


def _along_model(plant: Plant, params: Mapping[str, float], t: np.ndarray, x: np.ndarray,
                 u: np.ndarray, eqs: Sequence[int] = (0, 1)
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Per interval and state (K - 1, 2): the largest third derivative of x_i the model
    with ``params`` shows in the interval, and its trapezoid error (Simpson - trapezoid).

    On each interval the model is integrated from x_j with u_j (RK4, four steps) and
    x_i' = f_i sampled at 0, T/4, ..., T: its second differences over quarter intervals
    are the third derivative of x_i at T/4, T/2, 3T/4; Simpson's rule on 0, T/2, T minus
    the trapezoid rule on 0, T is the trapezoid rule's error to O(T^5).  Only the
    states ``eqs`` are filled (the others are 0).
    """
    model = plant.with_params(**params)
    rhs = model.two_state_rhs()
    if rhs is None:
        def rhs(x1: float, x2: float, uu: float) -> tuple[float, float]:
            f = model.f(np.array([x1, x2]), uu)
            return float(f[0]), float(f[1])

    n = len(u)
    jerk = np.zeros((n, 2))
    corr = np.zeros((n, 2))
    for j in range(n):
        period = float(t[j + 1] - t[j])
        h = 0.25 * period
        hh, h6 = 0.5 * h, h / 6.0
        uj = float(u[j])
        y1, y2 = float(x[j, 0]), float(x[j, 1])
        f = [rhs(y1, y2, uj)]
        for _ in range(4):
            a1, b1 = f[-1]
            a2, b2 = rhs(y1 + hh * a1, y2 + hh * b1, uj)
            a3, b3 = rhs(y1 + hh * a2, y2 + hh * b2, uj)
            a4, b4 = rhs(y1 + h * a3, y2 + h * b3, uj)
            y1 += h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            y2 += h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
            f.append(rhs(y1, y2, uj))
        for i in eqs:
            g0, g1, g2, g3, g4 = f[0][i], f[1][i], f[2][i], f[3][i], f[4][i]
            jerk[j, i] = max(abs(g0 - 2 * g1 + g2), abs(g1 - 2 * g2 + g3),
                             abs(g2 - 2 * g3 + g4)) / (h * h)
            corr[j, i] = period / 6 * (g0 + 4 * g2 + g4) - period / 2 * (g0 + g4)
    if not (np.all(np.isfinite(jerk)) and np.all(np.isfinite(corr))):
        raise PlantIdentifyError("the model diverges along the record (the fitted "
                                 "parameters do not reproduce the data)")
    return jerk, corr


# ---------------------------------------------------------------- strips
def _windows(xi: np.ndarray, b: np.ndarray, a: np.ndarray, e: np.ndarray, delta: float,
             lengths: Sequence[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(y, A, E) of every window of every length over per-interval terms (module doc)."""
    cb = np.concatenate(([0.0], np.cumsum(b)))
    ca = np.vstack([np.zeros((1, a.shape[1])), np.cumsum(a, axis=0)])
    ce = np.concatenate(([0.0], np.cumsum(e)))
    n = len(b)
    scale = float(np.max(np.abs(xi)) + np.sum(np.abs(b)) + np.sum(np.abs(a)))
    ys, as_, es = [], [], []
    for m in lengths:
        if m > n:
            continue
        k0, k1 = np.arange(0, n - m + 1), np.arange(m, n + 1)
        ys.append(xi[k1] - xi[k0] - (cb[k1] - cb[k0]))
        as_.append(ca[k1] - ca[k0])
        es.append(2.0 * delta + (ce[k1] - ce[k0]) + _ROUND * scale)
    return np.concatenate(ys), np.vstack(as_), np.concatenate(es)


def _window_max(e: np.ndarray, m: int) -> float:
    c = np.concatenate(([0.0], np.cumsum(e)))
    m = min(m, len(e))
    return float(np.max(c[m:] - c[:-m]))


def _check_excitation(a: np.ndarray, names: Sequence[str]) -> None:
    """Refuse a record that leaves a direction of parameter space unseen."""
    norms = np.linalg.norm(a, axis=0)
    for n, v in zip(names, norms, strict=True):
        if not v > 0:
            raise PlantIdentifyError(f"parameter {n} is not excited: its regressor is zero "
                                     f"over the whole record (the plant must move through "
                                     f"states where {n} acts)")
    sv, vt = np.linalg.svd(a / norms, full_matrices=False)[1:]
    if sv[-1] < 1e-8 * sv[0]:
        top = np.argsort(-np.abs(vt[-1]))[:2]
        raise PlantIdentifyError(
            f"parameters {' and '.join(names[i] for i in sorted(top))} cannot be told "
            f"apart: their regressors are proportional over the record (condition "
            f"{sv[0] / sv[-1]:.2g}); the record needs motion that excites them differently")


def _validate(plant: Plant, t: Any, x: Any, u: Any
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if plant.n != 2:
        raise PlantIdentifyError(f"only 2-state plants are supported, got {plant.n} states")
    t = np.asarray(t, dtype=float).ravel()
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float).ravel()
    k = len(t)
    if k < MIN_SAMPLES:
        raise PlantIdentifyError(f"at least {MIN_SAMPLES} samples are needed, got {k}")
    if x.shape != (k, 2):
        raise PlantIdentifyError(f"x must have shape ({k}, 2), got {x.shape}")
    if len(u) not in (k - 1, k):
        raise PlantIdentifyError(f"u must have {k - 1} or {k} samples, got {len(u)}")
    u = u[: k - 1]
    for name, arr in (("t", t), ("x", x), ("u", u)):
        if not np.all(np.isfinite(arr)):
            raise PlantIdentifyError(f"{name} must be finite")
    if not np.all(np.diff(t) > 0):
        raise PlantIdentifyError("t must increase strictly")
    return t, x, u


def identify_plant(plant: Plant, t: Any, x: Any, u: Any, *,
                   noise_x: tuple[float, float] | None = None, noise_u: float = 0.0,
                   prior_rho: Mapping[str, float] | None = None,
                   windows: Sequence[int] = DEFAULT_WINDOWS,
                   jerk_bound: float | None = None) -> PlantIdentification:
    """Estimate the parameters of ``plant``'s model from a record (module docstring).

    Parameters
    ----------
    plant : Plant
        The model (2 states) at its nominal (prior) parameters; known constants (e.g. a
        mass) are taken from it.
    t : array_like
        (K,) sample times [s], strictly increasing.
    x : array_like
        (K, 2) measured states x1, x2.
    u : array_like
        (K - 1,) or (K,) inputs; u_k is held from t_k to t_(k+1) (a last one is unused).
    noise_x, noise_u : optional
        Bounds on |measurement error| of x1, x2 and of u; with ``noise_x`` the box.
    prior_rho : mapping, optional
        The prior box's half widths ``rho.<name>`` around ``plant``'s values (missing:
        0); it bounds the parameters' magnitudes in the error terms.
    windows : sequence of int
        Window lengths in samples.
    jerk_bound : float, optional
        A bound on the third derivative of every state between samples, instead of
        :data:`SAFETY_JERK` times the largest the fitted model shows in each interval.

    Raises
    ------
    PlantIdentifyError
        Too few samples, non-finite values, t not increasing, a parameter the record
        does not excite, no parameter consistent with the bounds.
    """
    t, x, u = _validate(plant, t, x, u)
    d1, d2 = (float(noise_x[0]), float(noise_x[1])) if noise_x is not None else (0.0, 0.0)
    du = float(noise_u)
    for name, d in (("x1", d1), ("x2", d2), ("u", du)):
        if not (math.isfinite(d) and d >= 0):
            raise PlantIdentifyError(f"the noise bound of {name} must be finite and >= 0, "
                                     f"got {d}")
    lengths = tuple(sorted({int(m) for m in windows}))
    if not lengths or lengths[0] < 1:
        raise PlantIdentifyError(f"window lengths must be integers >= 1, got {lengths}")
    if lengths[0] > len(t) - 1:  # a window of m samples spans m intervals of the record
        raise PlantIdentifyError(f"every window is longer than the record: the shortest "
                                 f"is {lengths[0]:,} samples, the record has "
                                 f"{len(t) - 1:,} intervals")
    names = plant.param_names
    p_nom = np.array([getattr(plant, n) for n in names], dtype=float)
    period = np.diff(t)
    half = 0.5 * period
    terms = model_terms(plant, x)
    h0, g, phi = terms
    # the equations with parameters (x1' = x2 has none here); at rest, the last one, so
    # that the excitation check names the parameter
    eqs = [i for i in range(2) if np.any(phi[:, i, :] != 0.0)] or [1]
    deltas = (d1, d2)
    parts = {i: (half * (h0[:-1, i] + h0[1:, i] + (g[:-1, i] + g[1:, i]) * u),
                 half[:, None] * (phi[:-1, i, :] + phi[1:, i, :])) for i in eqs}

    def fit_once(corr: np.ndarray | None) -> tuple[np.ndarray, float]:
        ys, as_, ws = [], [], []
        for i in eqs:
            b, a = parts[i]
            b = b if corr is None else b + corr[:, i]
            y, aa, e = _windows(x[:, i], b, a, np.zeros(len(b)), deltas[i], lengths)
            ys.append(y)
            as_.append(aa)
            ws.append(e)
        y, aa, e_all = np.concatenate(ys), np.vstack(as_), np.concatenate(ws)
        w = np.min(e_all) / np.maximum(e_all, 1e-300)  # relative weights: no underflow
        _check_excitation(aa * w[:, None], names)
        p, *_ = np.linalg.lstsq(aa * w[:, None], y * w, rcond=None)
        return p, float(np.sqrt(np.mean((y - aa @ p) ** 2)))

    # 1. the fit, then again with the model's estimate of the trapezoid error removed
    p_fit, _ = fit_once(None)
    jerk, corr = _along_model(plant, dict(zip(names, p_fit.tolist(), strict=True)), t, x, u,
                              eqs)
    p_fit, res_rms = fit_once(corr)
    fit = {n: float(v) for n, v in zip(names, p_fit, strict=True)}
    rho = np.array([float((prior_rho or {}).get(n, 0.0)) for n in names])
    mag = PRIOR_FACTOR * np.maximum(np.abs(p_fit), np.abs(p_nom) + rho)
    if jerk_bound is None:
        # the interval's own largest value, and its neighbours' (a sign change inside)
        jerk = SAFETY_JERK * np.maximum(jerk, np.maximum(np.roll(jerk, 1, 0),
                                                         np.roll(jerk, -1, 0)))
    else:
        jerk = np.full_like(jerk, float(jerk_bound))
    info = {f"x{i + 1}": float(np.max(jerk[:, i])) for i in eqs}
    magnitude = dict(zip(names, mag.tolist(), strict=True))
    if noise_x is None:
        return PlantIdentification(names, fit, None, lengths, 0, 0, res_rms, None, info,
                                   {}, magnitude)
    # 2. the strips with their bounds, 3. the box
    for name, d, series in (("x1", d1, x[:, 0]), ("x2", d2, x[:, 1]), ("u", du, u)):
        if d > 0 and d >= np.ptp(series):
            raise PlantIdentifyError(f"the noise bound of {name} ({d:g}) is not below the "
                                     f"range of {name} over the record ({np.ptp(series):g}):"
                                     f" the record cannot bound anything")
    if d1 > 0 or d2 > 0:
        d_h0, d_g, d_phi = _deviation(plant, x, (d1, d2), terms)
    else:
        d_h0, d_g, d_phi = np.zeros_like(h0), np.zeros_like(g), np.zeros_like(phi)
    def solve(mag: np.ndarray) -> tuple[list[tuple[float, float]], int, int,
                                        dict[str, float]]:
        budget = {"end_points": 0.0, "truncation": 0.0, "model_terms": 0.0}
        ys, as_, es = [], [], []
        for i in eqs:
            b, a = parts[i]
            trunc = period ** 3 / 12.0 * jerk[:, i]
            model = half * (d_h0[:-1, i] + d_h0[1:, i]
                            + (d_g[:-1, i] + d_g[1:, i]) * (np.abs(u) + du)
                            + (np.abs(g[:-1, i]) + np.abs(g[1:, i])) * du
                            + (d_phi[:-1, i, :] + d_phi[1:, i, :]) @ mag)
            y, aa, e = _windows(x[:, i], b, a, trunc + model, deltas[i], lengths)
            ys.append(y)
            as_.append(aa)
            es.append(e)
            budget["end_points"] = max(budget["end_points"], 2 * deltas[i])
            budget["truncation"] = max(budget["truncation"], _window_max(trunc, lengths[-1]))
            budget["model_terms"] = max(budget["model_terms"],
                                        _window_max(model, lengths[-1]))
        y_all, a_all, e_all = np.concatenate(ys), np.vstack(as_), np.concatenate(es)
        try:
            bounds, constraints = strip_box(a_all, y_all, e_all)
        except BoxError as err:
            raise PlantIdentifyError(
                f"no plant parameters are consistent with every window of the record "
                f"within the stated bounds ({err}): the noise bounds are too small, u is "
                f"not held between samples, or the data are not this plant model") from None
        return bounds, constraints, len(y_all), budget

    # a box guaranteed under the magnitudes `mag` bounds |p| again: the strips are
    # recomputed with the smaller magnitudes while that tightens them (each box holds
    # the truth if the one before did)
    bounds, constraints, strips, budget = solve(mag)
    notes: list[str] = []
    for _ in range(3):
        reach = np.array([max(abs(lo), abs(hi)) for lo, hi in bounds])
        if not (np.all(np.isfinite(reach)) and np.all(reach <= mag)):
            break
        if np.all(reach >= 0.95 * mag):
            break
        mag = np.minimum(mag, reach)
        bounds, constraints, strips, budget = solve(mag)
    box: dict[str, tuple[float, float]] = {}
    for n, (lo, hi), m in zip(names, bounds, mag, strict=True):
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise PlantIdentifyError(f"parameter {n} is not bounded by the record: its "
                                     f"regressor is not excited enough")
        box[n] = (lo, hi)
        if max(abs(lo), abs(hi)) > m:
            notes.append(f"the box of {n} reaches beyond the magnitude {m:.4g} its error "
                         f"terms assumed: widen the prior box (rho.{n})")
    magnitude = dict(zip(names, mag.tolist(), strict=True))
    return PlantIdentification(names, fit, box, lengths, strips, constraints, res_rms,
                               {"x1": d1, "x2": d2, "u": du}, info, budget, magnitude, notes)
