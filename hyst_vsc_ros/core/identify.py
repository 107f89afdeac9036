"""Identify the ten hysteresis parameters, and a guaranteed box, from a record (v_k, u_k).

Steps (docs/identification.md, "What each step does"): an initial estimate from the
record alone (s and i where u is single valued at the ends, the envelopes between them
fitted as two lines each); classification of each sample by the segment of the record
simulated with the estimate (:mod:`.identify_path`), leaving out samples within
``margin`` of a change of segment; line fits, repeated with the new estimate; the
output-error refinement of the exact map (``scipy.optimize.least_squares``); with a
noise bound, the box: each line's (slope, intercept) set by strips and LPs
(:mod:`.identify_box`), the parameters by interval arithmetic, the margin widened until
it covers three times the box's corner uncertainty.

A line the record does not visit (too few samples away from its corners) is an
:class:`IdentifyError` naming the line and the v range it needs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .hysteresis import PARAM_NAMES, HysteresisError, HysteresisParams
from .identify_box import BoxError, LineSet, line_set, parameter_box
from .identify_path import (
    SEGMENT_LABELS,
    corners,
    directions,
    geometry_ok,
    labels,
    runs,
    simulate_path,
)
from .uncertainty import UncertaintyBox, UncertaintyError

__all__ = ["LINES", "IdentifyError", "Identification", "identify", "initial_estimate",
           "line_requirement"]

#: The six lines, in the order they are reported.
LINES: tuple[str, ...] = ("r", "l", "t", "b", "s", "i")
#: Fewest samples a line needs (away from its corners) to be fitted.
MIN_LINE_SAMPLES = 5
_INTERIOR = SEGMENT_LABELS.index("interior")
_CODE = {name: SEGMENT_LABELS.index(name) for name in LINES}


class IdentifyError(ValueError):
    """The record cannot give the parameters; the message names the rule or the line."""


def line_requirement(line: str, p: HysteresisParams | None) -> str:
    """What input visits ``line``: the direction and the v range (corners of ``p``)."""
    if p is None:
        return {"r": "rising inputs from below v2 up to v3",
                "l": "falling inputs from above v1 down to v4",
                "t": "falling inputs from beyond v3 down through [v1, v3]",
                "b": "rising inputs from below v4 up through [v4, v2]",
                "s": "inputs above v3", "i": "inputs below v4"}[line]
    g = "{:.4g}"
    ranges = {
        "r": f"rising inputs through v in [{g.format(p.v2)}, {g.format(p.v3)}] (r from P2 "
             f"to P3)",
        "l": f"falling inputs through v in [{g.format(p.v4)}, {g.format(p.v1)}] (l from P1 "
             f"to P4)",
        "t": f"falling inputs from above {g.format(p.v3)} through v in [{g.format(p.v1)}, "
             f"{g.format(p.v3)}] (t from P3 to P1)",
        "b": f"rising inputs from below {g.format(p.v4)} through v in [{g.format(p.v4)}, "
             f"{g.format(p.v2)}] (b from P4 to P2)",
        "s": f"inputs above v3 = {g.format(p.v3)} (s beyond P3)",
        "i": f"inputs below v4 = {g.format(p.v4)} (i beyond P4)",
    }
    return ranges[line]


# ---------------------------------------------------------------- step 1
def _lstsq(v: np.ndarray, u: np.ndarray) -> tuple[float, float, float]:
    """(m, c, rms) of the least-squares line u = m v + c."""
    a = np.column_stack([v, np.ones_like(v)])
    (m, c), *_ = np.linalg.lstsq(a, u, rcond=None)
    rms = float(np.sqrt(np.mean((a @ np.array([m, c]) - u) ** 2)))
    return float(m), float(c), rms


def _two_lines(v: np.ndarray, u: np.ndarray) -> tuple[tuple[float, float],
                                                       tuple[float, float]]:
    """Best split of sorted points into a left and a right line (least squares)."""
    n = len(v)
    best = (math.inf, 2)
    for j in range(2, n - 1):
        left = _lstsq(v[:j], u[:j])
        right = _lstsq(v[j:], u[j:])
        sse = left[2] ** 2 * j + right[2] ** 2 * (n - j)
        if sse < best[0]:
            best = (sse, j)
    j = best[1]
    left, right = _lstsq(v[:j], u[:j]), _lstsq(v[j:], u[j:])
    return left[:2], right[:2]


def initial_estimate(v: np.ndarray, u: np.ndarray, bins: int = 200,
                     prior: HysteresisParams | None = None,
                     noise: float | None = None) -> np.ndarray:
    """A first parameter vector from the envelopes of the samples (step 1 above).

    Raises
    ------
    IdentifyError
        The record has no single-valued end (s or i not visited) or too little of the
        loop between them.
    """
    v_lo, v_hi = float(v.min()), float(v.max())
    if not v_hi > v_lo:
        raise IdentifyError(f"v is constant ({v_lo:g}): no line is visited")
    bins = int(max(8, min(bins, len(v) // 5)))
    edges = np.linspace(v_lo, v_hi, bins + 1)
    idx = np.clip(np.searchsorted(edges, v, side="right") - 1, 0, bins - 1)
    d = directions(v, float(v[0]))
    rise, fall = d > 0, d < 0
    has_r = np.bincount(idx[rise], minlength=bins) > 0
    has_f = np.bincount(idx[fall], minlength=bins) > 0
    top = np.full(bins, -np.inf)  # descending boundary: the highest falling sample
    bot = np.full(bins, np.inf)   # ascending boundary: the lowest rising sample
    np.maximum.at(top, idx[fall], u[fall])
    np.minimum.at(bot, idx[rise], u[rise])
    occupied = np.flatnonzero(has_r | has_f)
    both = has_r & has_f
    if not both.any():
        raise IdentifyError("the input never turns back over the same v (no rising and "
                            "falling samples at the same v): no loop is visited; need "
                            "sweeps up and down from below v4 to above v3")
    # spread of u about one straight line per bin: ~0 where u is single valued (s, i),
    # about the loop's height where rising and falling samples are on different lines
    n = np.bincount(idx, minlength=bins).astype(float)
    sx, sy = np.bincount(idx, v, bins), np.bincount(idx, u, bins)
    sxx, sxy = np.bincount(idx, v * v, bins), np.bincount(idx, v * u, bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        den = n * sxx - sx * sx
        slope = np.where(np.abs(den) > 1e-300, (n * sxy - sx * sy) / den, 0.0)
        icpt = (sy - slope * sx) / np.maximum(n, 1)
    res = u - (slope[idx] * v + icpt[idx])
    r_hi = np.full(bins, -np.inf)
    r_lo = np.full(bins, np.inf)
    np.maximum.at(r_hi, idx, res)
    np.minimum.at(r_lo, idx, res)
    gap = np.where(both, r_hi - r_lo, np.nan)
    widest = float(np.nanmax(gap))
    if widest <= max(1e-3 * float(np.ptp(u)), 4.0 * (noise or 0.0)):
        raise IdentifyError("the record shows no loop: u is a single-valued function of v "
                            "over all of it (one line visited), so lines r, l, t, b are "
                            f"not; need {line_requirement('l', prior)} and "
                            f"{line_requirement('r', prior)}")
    single = both & (gap <= 0.1 * widest)

    def end_run(order: np.ndarray) -> np.ndarray:
        out = []
        for k in order:
            if not single[k]:
                break
            out.append(k)
        return np.asarray(out, dtype=int)

    hi_bins = end_run(occupied[::-1])
    lo_bins = end_run(occupied)
    if len(hi_bins) == len(occupied):
        raise IdentifyError("the record shows no loop between s and i: lines r, l, t, b "
                            f"are not visited; need {line_requirement('l', prior)} and "
                            f"{line_requirement('r', prior)}")
    for name, found in (("s", hi_bins), ("i", lo_bins)):
        if len(found) < 2:
            raise IdentifyError(f"line {name} is not visited: need "
                                f"{line_requirement(name, prior)}, and back")
    # the line fits of s and i leave out the bin next to the loop (its corner)
    s_mask = np.isin(idx, hi_bins[:-1])
    i_mask = np.isin(idx, lo_bins[:-1])
    m_s, _c_s, _ = _lstsq(v[s_mask], u[s_mask])
    m_i, _c_i, _ = _lstsq(v[i_mask], u[i_mask])
    inner = occupied[(occupied > lo_bins.max()) & (occupied < hi_bins.min())]
    if len(inner) < 6:
        raise IdentifyError("too little of the loop between i and s is visited to tell "
                            "r, l, t, b apart: need full sweeps from above v3 to below v4 "
                            "and back")
    for names, has, way in ((("t", "l"), has_f, "falling"), (("b", "r"), has_r, "rising")):
        if has[inner].mean() < 0.8:
            a, b = names
            raise IdentifyError(
                f"lines {a} and {b} are not visited: {way} samples cover "
                f"{100 * has[inner].mean():.0f} % of the loop's v range; need "
                f"{line_requirement(a, prior)} and {line_requirement(b, prior)}")

    def envelope(sel: np.ndarray, highest: bool) -> tuple[np.ndarray, np.ndarray]:
        """The sample of each inner bin with the highest (lowest) u, at its own v."""
        keep = sel & np.isin(idx, inner)
        vi, ui, bi = v[keep], u[keep], idx[keep]
        order = np.lexsort((ui, bi))
        vi, ui, bi = vi[order], ui[order], bi[order]
        first = np.r_[0, np.flatnonzero(np.diff(bi)) + 1]
        pick = np.r_[first[1:] - 1, len(bi) - 1] if highest else first
        return vi[pick], ui[pick]

    (m_l, c_ll), (m_t, c_t) = _two_lines(*envelope(fall, True))
    (m_b, c_b), (m_r, c_rl) = _two_lines(*envelope(rise, False))
    m_r, m_l = max(m_r, 1e-9), max(m_l, 1e-9)
    theta = np.array([m_r, m_l, max(m_t, 0.0), max(m_b, 0.0), m_s, m_i,
                      -c_rl / m_r, c_t, -c_ll / m_l, c_b])
    return theta


# ---------------------------------------------------------------- step 2, 3
def _initial_state(theta: np.ndarray, v0: float, u0: float) -> tuple[float, float]:
    """(v0, u0) moved onto Sigma_B of theta at the same v (the projection of hysteresis.py)."""
    m_r, m_l, m_t, m_b, m_s, m_i, c_r, c_t, c_l, c_b = theta
    c = corners(theta)
    if v0 >= c["v3"]:
        return v0, m_s * v0 + c["c_s"]
    if v0 <= c["v4"]:
        return v0, m_i * v0 + c["c_i"]
    lo = max(m_b * v0 + c_b, m_r * (v0 - c_r))
    hi = min(m_t * v0 + c_t, m_l * (v0 - c_l))
    return v0, min(max(u0, lo), hi)


def classify(theta: np.ndarray, v: np.ndarray, u0: float, margin: float
             ) -> tuple[np.ndarray, np.ndarray]:
    """Segment codes of the path of ``theta`` and the mask of samples kept for the lines.

    A sample is kept when it is on a line and no change of segment of the simulated
    path lies within ``margin`` of its v (either way along the record, up to the next
    reversal-free stretch); see the module docstring.
    """
    v0, u0 = _initial_state(theta, float(v[0]), u0)
    path = simulate_path(theta, v, v0, u0)
    lab = labels(theta, v, path, tol=1e-9)
    keep = lab != _INTERIOR
    change = np.flatnonzero(lab[1:] != lab[:-1]) + 1
    if change.size:
        step = np.abs(np.diff(v))
        where = 0.5 * (v[change] + v[change - 1])
        reach = margin + 0.5 * step[change - 1]
        # exclusion window: indices around each change whose v is within reach of it
        n = len(v)
        for k, vc, r in zip(change.tolist(), where.tolist(), reach.tolist(), strict=True):
            j = k - 1
            while j >= 0 and abs(v[j] - vc) <= r:
                keep[j] = False
                j -= 1
            j = k
            while j < n and abs(v[j] - vc) <= r:
                keep[j] = False
                j += 1
    return lab, keep


def _fit_lines(v: np.ndarray, u: np.ndarray, lab: np.ndarray, keep: np.ndarray,
               prior: HysteresisParams | None) -> dict[str, tuple[float, float]]:
    out = {}
    for name in LINES:
        sel = keep & (lab == _CODE[name])
        if sel.sum() < MIN_LINE_SAMPLES or np.ptp(v[sel]) <= 0:
            raise IdentifyError(
                f"line {name} is not visited ({int(sel.sum())} samples on it away from its "
                f"corners, need {MIN_LINE_SAMPLES}): the record needs "
                f"{line_requirement(name, prior)}")
        m, c, _ = _lstsq(v[sel], u[sel])
        out[name] = (m, c)
    return out


def _theta_from_lines(lines: dict[str, tuple[float, float]]) -> np.ndarray:
    (m_r, cr), (m_l, cl) = lines["r"], lines["l"]
    return np.array([m_r, m_l, lines["t"][0], lines["b"][0], lines["s"][0], lines["i"][0],
                     -cr / m_r, lines["t"][1], -cl / m_l, lines["b"][1]])


def _params(theta: np.ndarray, what: str) -> HysteresisParams:
    try:
        return HysteresisParams(**dict(zip(PARAM_NAMES, map(float, theta), strict=True)))
    except HysteresisError as err:
        raise IdentifyError(f"the {what} is not a hysteresis loop: {err}") from None


# ---------------------------------------------------------------- step 4
def _refine(theta: np.ndarray, v: np.ndarray, u: np.ndarray
            ) -> tuple[np.ndarray, float, Any]:
    """Output-error least squares over the ten parameters and the initial output.

    The initial output is free too: taking the first (noisy) sample as the state would
    shift the whole first inner line by its error, and the parameters with it.
    """
    from scipy.optimize import least_squares

    big = 10.0 * (float(np.ptp(u)) + 1.0)
    starts = runs(v, float(v[0]))  # the state's v is v[0] for every probe

    def residual(x: np.ndarray) -> np.ndarray:
        th = x[:10]
        if not geometry_ok(th):
            return np.full(len(u), big)
        v0, u0 = _initial_state(th, float(v[0]), float(x[10]))
        return simulate_path(th, v, v0, u0, starts) - u

    x0 = np.append(theta, _initial_state(theta, float(v[0]), float(u[0]))[1])
    scale = np.maximum(np.abs(x0), 1e-3)
    res = least_squares(residual, x0, x_scale=scale, method="lm", xtol=1e-15,
                        ftol=1e-15, gtol=1e-15, max_nfev=300)
    start_cost = 0.5 * float(np.sum(residual(x0) ** 2))
    if not geometry_ok(res.x[:10]) or res.cost > start_cost:
        return theta, float(x0[10]), res
    return res.x[:10], float(_initial_state(res.x[:10], float(v[0]), float(res.x[10]))[1]), res


# ---------------------------------------------------------------- result
@dataclass
class Identification:
    """What :func:`identify` found.

    ``params`` is the refined least-squares fit, ``params_lines`` the line fits before
    the refinement, :attr:`estimate` the box centre (with a box) or ``params``;
    ``segment`` (K,) the segment code of each sample (``SEGMENT_LABELS``) on the path of
    ``params`` and ``used`` (K,) whether the sample was used for the line it is on;
    ``residual`` u - the simulated output of the fit; ``box`` the parameter
    intervals (with a noise bound) and ``line_sets`` the (m, c) intervals per line.
    """

    params: HysteresisParams
    params_lines: HysteresisParams
    segment: np.ndarray
    used: np.ndarray
    residual: np.ndarray
    margin: float
    noise: float | None = None
    box: dict[str, tuple[float, float]] | None = None
    line_sets: dict[str, LineSet] | None = None
    refine: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def estimate(self) -> HysteresisParams:
        """The box centre with a box (its error is at most the half widths, and much
        smaller than the least-squares fit's under bounded noise), else ``params``."""
        return self.uncertainty_box().nominal if self.box is not None else self.params

    def samples(self, line: str) -> np.ndarray:
        """Indices of the samples used for ``line``."""
        return np.flatnonzero(self.used & (self.segment == _CODE[line]))

    def uncertainty_box(self) -> UncertaintyBox:
        """The box as Assumption 2.1 states it: nominal = centre, rho = half widths."""
        if self.box is None:
            raise IdentifyError("no box: identify was run without a noise bound")
        centre = {k: 0.5 * (lo + hi) for k, (lo, hi) in self.box.items()}
        half = {k: 0.5 * (hi - lo) for k, (lo, hi) in self.box.items()}
        nominal = _params(np.array([centre[k] for k in PARAM_NAMES]), "box centre")
        try:
            return UncertaintyBox(nominal, {j: half[f"m_{j}"] for j in LINES},
                                  {j: half[f"c_{j}"] for j in ("t", "l", "r", "b")})
        except UncertaintyError as err:
            raise IdentifyError(f"the identified box is not usable by the law: {err}") from None

    def contains(self, p: HysteresisParams) -> bool:
        """Whether every parameter of ``p`` is inside the box."""
        if self.box is None:
            return False
        return all(lo <= getattr(p, k) <= hi for k, (lo, hi) in self.box.items())


#: The lines that meet at each corner (Section 2.1).
_CORNER_LINES = {"v1": ("l", "t"), "v2": ("r", "b"), "v3": ("r", "t"), "v4": ("l", "b")}


def _margin_for(sets: dict[str, LineSet], theta: np.ndarray, floor: float) -> float:
    """Three times the largest uncertainty of a corner's abscissa over the line sets.

    A corner of lines j, k at v* moves by at most (spread_j(v*) + spread_k(v*)) / |m_j -
    m_k| (first order), the spreads being the exact ranges of each line's value at v*
    over its feasible polygon.
    """
    c = corners(theta)
    worst = 0.0
    for name, (j, k) in _CORNER_LINES.items():
        vc = c[name]
        spread = 0.0
        for line in (j, k):
            lo, hi = sets[line].value_range(vc)
            spread += hi - lo
        slopes = abs(theta[PARAM_NAMES.index(f"m_{j}")] - theta[PARAM_NAMES.index(f"m_{k}")])
        worst = max(worst, 0.5 * spread / slopes)
    return max(floor, 3.0 * worst)


def identify(v: Any, u: Any, *, noise: float | None = None,
             prior: HysteresisParams | None = None, refine: bool = True,
             margin: float | None = None) -> Identification:
    """Estimate the hysteresis from inputs ``v`` and measured outputs ``u`` (module docstring).

    Parameters
    ----------
    v, u : array_like
        (K,) inputs and outputs, in time order, finite; K >= 10.
    noise : float, optional
        A bound delta on |measurement error of u|; with it, the guaranteed box.
    prior : HysteresisParams, optional
        Only used to name the v ranges in the message when a line is not visited.
    refine : bool
        Run the output-error refinement (step 4).
    margin : float, optional
        Smallest exclusion margin around changes of segment [v units]; default
        0.005 x the v range + the largest input step.

    Raises
    ------
    IdentifyError
        Too few samples, non-finite values, a line not visited, no consistent box.
    """
    v = np.asarray(v, dtype=float).ravel()
    u = np.asarray(u, dtype=float).ravel()
    if len(v) != len(u):
        raise IdentifyError(f"v and u differ in length ({len(v)} and {len(u)})")
    if len(v) < 10:
        raise IdentifyError(f"at least 10 samples are needed, got {len(v)}")
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(u))):
        raise IdentifyError("v and u must be finite")
    if noise is not None and not (math.isfinite(noise) and noise > 0):
        raise IdentifyError(f"the noise bound must be a finite number > 0, got {noise}")
    span = float(np.ptp(v))
    floor = (0.005 * span + float(np.max(np.abs(np.diff(v))))) if margin is None else margin
    theta = initial_estimate(v, u, prior=prior, noise=noise)
    notes: list[str] = []
    # classification and line fits, from a wide margin to the floor
    for frac in (0.02, 0.01, 0.0):
        if not geometry_ok(theta):
            raise IdentifyError("the estimate is not a hysteresis loop (" +
                                ", ".join(f"{k}={x:.4g}" for k, x in zip(PARAM_NAMES, theta,
                                                                          strict=True)) +
                                "); the record does not show a loop of this model")
        c = corners(theta)
        narrowest = min(c["v1"] - c["v4"], c["v3"] - c["v2"], c["v2"] - c["v4"],
                        c["v3"] - c["v1"])
        mu = max(floor, min(frac * span, 0.2 * narrowest))
        lab, keep = classify(theta, v, float(u[0]), mu)
        theta = _theta_from_lines(_fit_lines(v, u, lab, keep, prior))
    theta_lines = theta.copy()
    info: dict[str, Any] = {}
    u_first = float(u[0])
    if refine:
        theta, u_first, res = _refine(theta, v, u)
        info = {"evaluations": int(res.nfev), "status": int(res.status),
                "message": str(res.message), "cost": float(res.cost)}
    params = _params(theta, "estimate")
    lab, keep = classify(theta, v, u_first, floor)
    v0, u0 = _initial_state(theta, float(v[0]), u_first)
    residual = u - simulate_path(theta, v, v0, u0)
    result = Identification(params=params, params_lines=_params(theta_lines, "line fit"),
                            segment=lab, used=keep & (lab != _INTERIOR), residual=residual,
                            margin=floor, noise=noise, refine=info, notes=notes)
    if noise is None:
        return result
    mu = floor
    found: tuple[Any, ...] | None = None
    for _ in range(6):
        lab, keep = classify(theta, v, u_first, mu)
        counts = {name: int((keep & (lab == _CODE[name])).sum()) for name in LINES}
        short = [name for name, n in counts.items() if n < MIN_LINE_SAMPLES]
        if short and found is not None:
            # the margin the box asks for leaves a line without samples: keep the last box
            notes.append(f"the margin {mu:.4g} v the box asks for would leave line "
                         f"{short[0]} without samples; kept margin {found[4]:.4g} v")
            break
        if short:
            name = short[0]
            raise IdentifyError(f"line {name}: only {counts[name]} samples are unambiguous "
                                f"at margin {mu:.3g}; the record needs more of "
                                f"{line_requirement(name, params)}")
        sets = {}
        for name in LINES:
            sel = keep & (lab == _CODE[name])
            try:
                sets[name] = line_set(v[sel], u[sel], noise, name)
            except BoxError as err:
                raise IdentifyError(str(err)) from None
        found = (lab, keep, parameter_box(sets), sets, mu)
        try:
            need = _margin_for(sets, theta, floor)
        except BoxError:
            need = mu
        if need <= mu:
            break
        mu = need
    else:
        notes.append(f"the margin did not settle; last margin {mu:.4g} v")
    assert found is not None
    lab, keep, box, sets, mu = found
    result.segment, result.used = lab, keep & (lab != _INTERIOR)
    result.margin, result.box, result.line_sets = mu, box, sets
    return result
