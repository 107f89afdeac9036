"""The robust sliding-mode laws of Section 3: Lemma 3.1 (eqs. 9-10) and Theorem 3.1.

For the surface s(x) and the nominal plant x' = h(x) + g(x) u, w = ds/dx h,
r = ds/dx g > 0 and rho(x) bounds |ds/dx (Δh + d)| (Assumption 2.2).  For each segment
j of the nominal characteristic, v_e^(j) gives the equivalent control u = -w/r on it
(eq. 8) and f̄_j bounds the effect of the uncertainties; the law is::

    v = v_e^(j) + Θ_j f̄_j   (s < 0, first feasible j of i, b, r, s)
    v = v_e^(j) - Θ_j f̄_j   (s > 0, first feasible j of s, t, l, i)

with Θ_j inside its admissible open interval (the working-point bound v_r^max or
v_l^min and the robust corners of the box), chosen by the Θ rule.  Lemma 3.1 is the
same law on the half lines s and i only.  For |s| < ε (the boundary layer) the two
branches are blended linearly in s/ε; ε = 0 is pure switching (sign(0) = 0).

docs/paper-and-code.md, section 3 gives the formulas, the table of admissible
intervals and two corrections to the printed paper (the bound f̄_k for k = r, l; the
robust corner limits); section 4 the Θ rules (``fraction``, ``margin``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from .kernels import jit
from .uncertainty import UncertaintyBox
from .working_point import make_estimator

__all__ = [
    "LawOutput",
    "Controller",
    "SlidingSurface",
    "ThetaRule",
    "SlidingModeLaw",
    "UP_SEGMENTS",
    "DOWN_SEGMENTS",
    "SEGMENT_CODES",
    "decide",
    "decide_all",
    "law_table",
]

UP_SEGMENTS: tuple[str, ...] = ("i", "b", "r", "s")
DOWN_SEGMENTS: tuple[str, ...] = ("s", "t", "l", "i")

#: Numeric codes of the segments for numeric diagnostics topics and logs.
SEGMENT_CODES: dict[str, int] = {
    "i": 0, "b": 1, "r": 2, "s": 3, "t": 4, "l": 5,
    "blend": 6, "hold": 7, "pd": 8, "smc": 9,
}

_F_MIN = 1e-12
_HOLD, _BLEND, _NONE = SEGMENT_CODES["hold"], SEGMENT_CODES["blend"], -1
_SEGS = ("i", "b", "r", "s", "t", "l")  # codes 0..5 of SEGMENT_CODES
_NAMES = {**{c: n for n, c in SEGMENT_CODES.items()}, _NONE: ""}
_WHY = {1: "m̂ - rho_m <= 0", 2: "non-finite v_e or f̄", 3: "empty interval"}

#: One sliding-mode law's parameter set as the kernels read it (a row of
#: :func:`law_table`): the surface (λ, x_ref), ρ_d, ε, the Θ rule, per segment code j
#: (``_SEGS``) m̂, ĉ, ρ_m, ρ_c, its robust corner range and kind, and the orders tried
#: (segment codes, -1 after the last).
LAW_DTYPE = np.dtype([
    ("lam", "f8"), ("x_ref", "f8"), ("rho_d", "f8"), ("eps", "f8"),
    ("margin_rule", "i8"), ("fraction", "f8"), ("offset", "f8"),
    *((name, "f8", (6,)) for name in ("m_hat", "c_hat", "rho_m", "rho_c", "corner_lo",
                                      "corner_hi")),
    ("shifted", "i8", (6,)), ("usable", "i8", (6,)), ("up", "i8", (6,)), ("down", "i8", (6,)),
])


def law_table(laws: Any) -> np.ndarray:
    """The :data:`LAW_DTYPE` rows of the sliding-mode laws, one per law (N,)."""
    return np.concatenate([law.table for law in laws])


@jit
def v_e_f_bar(p: Any, j: int, w: float, r: float, rho: float) -> tuple[float, float]:
    """v_e^(j), eq. (8), and f̄_j (corrected for k = r, l) of segment code j."""
    m_hat, c_hat, rho_m, rho_c = p.m_hat[j], p.c_hat[j], p.rho_m[j], p.rho_c[j]
    if p.shifted[j]:
        v_e = c_hat - w / (r * m_hat)
        num = rho + r * (m_hat + rho_m) * rho_c + r * rho_m * abs(c_hat - v_e)
    else:
        v_e = -c_hat / m_hat - w / (r * m_hat)
        num = rho + r * rho_c + r * rho_m * abs(v_e)
    return v_e, num / (r * (m_hat - rho_m))


@jit
def branch(p: Any, up: bool, w: float, r: float, rho: float, v_r_max: float,
           v_l_min: float, why: np.ndarray) -> tuple[float, int, float]:
    """(v, segment code, Θ) of the s < 0 (``up``) or s > 0 branch: the first feasible
    segment of the theorem's order, Θ by the Θ rule; (nan, hold, nan) if none, and then
    ``why[pos]`` = (reason code of ``_WHY``, lo, hi) of each segment tried."""
    order = p.up if up else p.down
    for pos in range(order.shape[0]):
        j = order[pos]
        if j < 0:
            break
        if not p.usable[j]:
            why[pos, 0], why[pos, 1], why[pos, 2] = 1.0, 0.0, 0.0
            continue
        v_e, f_bar = v_e_f_bar(p, j, w, r, rho)
        f_bar = max(f_bar, _F_MIN)
        if up:
            lo, hi = max(max(v_e + f_bar, v_r_max), p.corner_lo[j]), p.corner_hi[j]
        else:
            lo, hi = p.corner_lo[j], min(min(v_e - f_bar, v_l_min), p.corner_hi[j])
        if not (math.isfinite(v_e) and math.isfinite(f_bar)):
            why[pos, 0], why[pos, 1], why[pos, 2] = 2.0, lo, hi
            continue
        if not lo < hi:
            why[pos, 0], why[pos, 1], why[pos, 2] = 3.0, lo, hi
            continue
        if up:
            th_lo, th_hi = (lo - v_e) / f_bar, (hi - v_e) / f_bar
        else:
            th_lo, th_hi = (v_e - hi) / f_bar, (v_e - lo) / f_bar
        if math.isinf(th_hi):  # the Θ rule (ThetaRule.pick)
            theta = th_lo + p.offset
        else:
            theta = th_lo + p.fraction * (th_hi - th_lo)
            if p.margin_rule:
                theta = min(th_lo + p.offset, theta)
        return (v_e + theta * f_bar if up else v_e - theta * f_bar), j, theta
    return math.nan, _HOLD, math.nan


@jit
def decide(table: np.ndarray, i: int, s: float, w: float, r: float, rho: float,
           ds2: float, v_r_max: float, v_l_min: float, why: np.ndarray
           ) -> tuple[float, int, float, bool, int, int, float, int]:
    """Theorem 3.1 of law ``table[i]`` at one state: (v, code, Θ, feasible, code_up,
    code_down, σ, held).

    ``s`` the surface value, ``w``, ``r``, ``rho`` = ds/dx h, ds/dx g, ρ(x) of the
    nominal plant, ``ds2`` = ∂s/∂x2 (ρ_d's weight).  ``held``: 0 a command; 1 s not
    finite, 2 r not > 0, 3 no finite command (``why`` of each held branch: [0] s < 0,
    [1] s > 0); then v = nan.
    """
    nan, p = math.nan, table[i]
    if not math.isfinite(s):
        return nan, _HOLD, nan, False, _NONE, _NONE, nan, 1
    if not (math.isfinite(r) and r > 0):
        return nan, _HOLD, nan, False, _NONE, _NONE, nan, 2
    rho = rho + p.rho_d * abs(ds2)
    eps = p.eps
    sigma = s / eps if eps > 0 else math.copysign(1.0, s) if s != 0 else 0.0
    sigma = min(1.0, max(-1.0, sigma))
    v_up, c_up, th_up = nan, _NONE, nan
    v_dn, c_dn, th_dn = nan, _NONE, nan
    if sigma < 1.0:
        v_up, c_up, th_up = branch(p, True, w, r, rho, v_r_max, v_l_min, why[0])
    if sigma > -1.0:
        v_dn, c_dn, th_dn = branch(p, False, w, r, rho, v_r_max, v_l_min, why[1])
    if sigma <= -1.0:
        v, code, theta = v_up, c_up, th_up
    elif sigma >= 1.0:
        v, code, theta = v_dn, c_dn, th_dn
    else:
        v = v_up * (1.0 - sigma) / 2.0 + v_dn * (1.0 + sigma) / 2.0
        code, theta = _BLEND, nan
    if not math.isfinite(v):
        return nan, _HOLD, nan, False, c_up, c_dn, sigma, 3
    feasible = code != _HOLD and c_up != _HOLD and c_dn != _HOLD
    return v, code, theta, feasible, c_up, c_dn, sigma, 0


@jit
def decide_all(table: np.ndarray, x1: np.ndarray, x2: np.ndarray, w: np.ndarray,
               r: np.ndarray, rho: np.ndarray, v_r_max: np.ndarray, v_l_min: np.ndarray,
               last_v: np.ndarray, out_v: np.ndarray, out_s: np.ndarray,
               out_seg: np.ndarray, out_theta: np.ndarray, out_feas: np.ndarray) -> None:
    """:func:`decide` for N laws (rows of ``table``) on s = x2 + λ (x1 - x_ref); a held
    law gives its ``last_v`` (updated in place with every command)."""
    why = np.empty((2, 6, 3))
    for i in range(x1.shape[0]):
        s = x2[i] + table[i].lam * (x1[i] - table[i].x_ref)
        v, code, theta, feasible, _, _, _, held = decide(table, i, s, w[i], r[i], rho[i], 1.0,
                                                         v_r_max[i], v_l_min[i], why)
        if held:
            v = last_v[i]
        last_v[i] = v
        out_s[i], out_v[i], out_seg[i], out_theta[i], out_feas[i] = s, v, code, theta, feasible


@dataclass
class LawOutput:
    """One control step: the command and what the law did to compute it."""

    v: float
    s: float
    segment: str
    theta: float
    feasible: bool
    reason: str
    v_r_max: float
    v_l_min: float
    segment_up: str = ""
    segment_down: str = ""
    sigma: float = float("nan")


class Controller(Protocol):
    """What the simulator and the controller node need of a control law."""

    def reset(self, v0: float = 0.0) -> None: ...

    def compute(self, x: np.ndarray) -> LawOutput: ...


@dataclass
class SlidingSurface:
    """s(x) = x2 + λ (x1 - x_ref): the Section 5 surface on error variables (Conclusions).

    ``lam`` is λ > 0; ``x_ref`` the set point of x1 (0: stabilisation).
    """

    lam: float
    x_ref: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lam) and self.lam > 0):
            raise ValueError(f"lambda must be finite and > 0, got {self.lam}")
        if not math.isfinite(self.x_ref):
            raise ValueError(f"x_ref must be finite, got {self.x_ref}")

    def value(self, x: np.ndarray) -> float:
        return float(x[1] + self.lam * (x[0] - self.x_ref))

    def grad(self, x: np.ndarray) -> np.ndarray:
        """ds/dx = [λ, 1]."""
        return np.array([self.lam, 1.0])


@dataclass
class ThetaRule:
    """Where Θ_j is chosen inside its open interval (see module docstring)."""

    rule: str = "fraction"
    fraction: float = 0.5
    offset: float = 0.1

    def __post_init__(self) -> None:
        if self.rule not in ("fraction", "margin"):
            raise ValueError(f"theta_rule must be 'fraction' or 'margin', got {self.rule!r}")
        if not 0.0 < self.fraction < 1.0:
            raise ValueError(f"theta_fraction must lie in (0, 1), got {self.fraction}")
        if not (math.isfinite(self.offset) and self.offset > 0):
            raise ValueError(f"theta_offset must be finite and > 0, got {self.offset}")

    def pick(self, lo: float, hi: float) -> float:
        """Θ in the open interval (lo, hi); hi may be +inf."""
        if math.isinf(hi):
            return lo + self.offset
        inner = lo + self.fraction * (hi - lo)
        if self.rule == "margin":
            return min(lo + self.offset, inner)
        return inner


@dataclass
class SlidingModeLaw:
    """Theorem 3.1 (default segments) or Lemma 3.1 (``lemma()``), with a boundary layer.

    Parameters
    ----------
    plant : Plant
        Nominal plant model (``h``, ``g``, ``delta_bound``), see :mod:`.plants`.
    rho_plant : mapping
        Absolute bounds of the plant parameters (for rho(x), Assumption 2.2).
    box : UncertaintyBox
        Nominal hysteresis and its bounds (Assumption 2.1).
    surface : SlidingSurface
    epsilon : float
        Boundary-layer half width ε >= 0.
    theta : ThetaRule
    segments_up, segments_down : tuple of str
        Segments tried for s < 0 and s > 0, in the theorem's order.
    rho_d : float
        Bound on |ds/dx d(x)| (exogenous disturbance), added to rho(x).
    wp_method : str
        Working-point estimator: ``bound`` (guaranteed over the box, the default) or
        ``bank`` (see :mod:`.working_point`).
    bank_size, bank_seed, margin : working-point estimator settings.
    """

    plant: object
    rho_plant: Mapping[str, float]
    box: UncertaintyBox
    surface: SlidingSurface
    epsilon: float = 0.0
    theta: ThetaRule = field(default_factory=ThetaRule)
    segments_up: tuple[str, ...] = UP_SEGMENTS
    segments_down: tuple[str, ...] = DOWN_SEGMENTS
    rho_d: float = 0.0
    bank_size: int = 32
    bank_seed: int = 0
    margin: float = 0.0
    v0: float = 0.0
    wp_method: str = "bound"

    def __post_init__(self) -> None:
        # scalar path of compute(): the surface's gradient is (λ, 1) and the plant gives
        # h and g as floats, ``hg2`` (the same floats as the array path, without arrays)
        self._scalar = (type(self.surface) is SlidingSurface
                        and callable(getattr(self.plant, "hg2", None)))
        if not (math.isfinite(self.epsilon) and self.epsilon >= 0):
            raise ValueError(f"epsilon must be finite and >= 0, got {self.epsilon}")
        if not (math.isfinite(self.rho_d) and self.rho_d >= 0):
            raise ValueError(f"rho_d must be finite and >= 0, got {self.rho_d}")
        for name, bound in self.rho_plant.items():
            if not (math.isfinite(bound) and bound >= 0):
                raise ValueError(f"plant bound rho_{name} must be finite and >= 0, got {bound}")
        for seg in (*self.segments_up, *self.segments_down):
            if seg not in SEGMENT_CODES or SEGMENT_CODES[seg] > 5:
                raise ValueError(f"unknown segment {seg!r}")
        if max(len(self.segments_up), len(self.segments_down)) > len(_SEGS):
            raise ValueError(f"at most {len(_SEGS)} segments are tried per branch")
        self.set_box(self.box)
        self._last_v = float(self.v0)

    @classmethod
    def lemma(cls, **kwargs: object) -> SlidingModeLaw:
        """Lemma 3.1, eqs. (9)-(10): only the half lines s (s < 0) and i (s > 0)."""
        return cls(segments_up=("s",), segments_down=("i",), **kwargs)  # type: ignore[arg-type]

    # ------------------------------------------------------------------ setup
    def set_box(self, box: UncertaintyBox) -> None:
        """Use new uncertainty bounds from the next step on (rebuilds the estimator)."""
        n, c = box.nominal, box.corner_bounds()
        inf = math.inf
        corners = {"i": (-inf, c["v4"][0]), "b": (c["v4"][1], c["v2"][0]),
                   "r": (c["v2"][1], c["v3"][0]), "s": (c["v3"][1], inf),
                   "t": (c["v1"][1], c["v3"][0]), "l": (c["v4"][1], c["v1"][0])}
        table = np.zeros(1, dtype=LAW_DTYPE)
        row = table[0]
        surf = self.surface
        row["lam"], row["x_ref"] = getattr(surf, "lam", math.nan), getattr(surf, "x_ref", 0.0)
        row["rho_d"], row["eps"] = self.rho_d, self.epsilon
        row["margin_rule"] = self.theta.rule == "margin"
        row["fraction"], row["offset"] = self.theta.fraction, self.theta.offset
        for j, name in enumerate(_SEGS):
            m_hat, c_aff = n.slope_offset(name)
            shifted = name in ("r", "l")
            row["m_hat"][j] = m_hat
            row["c_hat"][j] = getattr(n, f"c_{name}") if shifted else c_aff
            row["rho_m"][j], row["rho_c"][j] = box.slope_bound(name), box.offset_bound(name)
            row["corner_lo"][j], row["corner_hi"][j] = corners[name]
            row["shifted"][j], row["usable"][j] = shifted, box.law_segment_usable(name)
        for key, order in (("up", self.segments_up), ("down", self.segments_down)):
            row[key] = [SEGMENT_CODES[j] for j in order] + [_NONE] * (6 - len(order))
        self.table = table
        self._why = np.zeros((2, 6, 3))
        v_now = getattr(self, "_last_v", self.v0)
        self.box = box
        self.estimator = make_estimator(self.wp_method, box, bank_size=self.bank_size,
                                        bank_seed=self.bank_seed, margin=self.margin,
                                        v0=v_now)

    def reset(self, v0: float = 0.0) -> None:
        self._last_v = float(v0)
        self.estimator.reset(v0)

    @property
    def last_v(self) -> float:
        """The last command this law gave (what its fallback holds)."""
        return self._last_v

    def carry_state_from(self, old: object) -> None:
        """Take over what ``old`` (the law this one replaces) knows of the actuator.

        For a live retune: the last command is kept; the working-point estimator is
        carried over as it is when the hysteresis box, the estimator method and the bank
        are unchanged (only the margin is this law's), otherwise it restarts at the last
        command with the whole loop possible (conservative, see :mod:`.working_point`).
        From a law of another kind only its last finite command is kept.
        """
        if isinstance(old, SlidingModeLaw):
            self._last_v = old._last_v
            if (self.box == old.box and self.bank_size == old.bank_size
                    and self.wp_method == old.wp_method):
                self.estimator = old.estimator
                self.estimator.margin = self.margin
            else:
                self.estimator.reset(old._last_v)
            return
        last = getattr(old, "last_v", None)
        if last is not None and math.isfinite(last):
            self.reset(last)

    # ------------------------------------------------------------------ pieces
    def v_e_and_f_bar(self, j: str, w: float, r: float, rho: float) -> tuple[float, float]:
        """v_e^(j), eq. (8), and f̄_j (corrected for k = r, l) at the current state."""
        return v_e_f_bar(self.table[0], SEGMENT_CODES[j], w, r, rho)

    def branch(self, up: bool, w: float, r: float, rho: float, v_r_max: float,
               v_l_min: float) -> tuple[float, str, float, str]:
        """(v, segment, Θ, why) of the s < 0 (``up``) or s > 0 branch (:func:`branch`):
        ``why`` is empty when a segment is feasible, else says why each was not."""
        v, code, theta = branch(self.table[0], up, w, r, rho, v_r_max, v_l_min, self._why[0])
        return v, _NAMES[code], theta, self._why_text(self._why, 0, up) if code == _HOLD else ""

    def _why_text(self, why: np.ndarray, k: int, up: bool) -> str:
        order = self.segments_up if up else self.segments_down
        return ", ".join(f"{j}: {_WHY[int(what)]} ({lo:.4g}, {hi:.4g})" for j, (what, lo, hi)
                         in zip(order, why[k], strict=False)) or "no segment"

    # ------------------------------------------------------------------ step
    def compute(self, x: np.ndarray) -> LawOutput:
        """The command v for state x; the working-point estimator is driven with it.

        :meth:`decide` then :meth:`commit`: a caller that sends v in between (the
        controller node, through :meth:`ControlStep.update`'s ``send``) gives the same
        outputs and the same estimator states as one that does not.
        """
        out = self.decide(x)
        self.commit(out)
        return out

    def commit(self, out: LawOutput) -> None:
        """Account for the command of :meth:`decide`'s ``out``, once it is sent: it is
        the last command, and the working-point estimator is driven with it.  A hold
        (segment ``"hold"``, v the last command) changes nothing."""
        if out.segment != "hold":
            self._last_v = out.v
            self.estimator.update(out.v)

    def decide(self, x: np.ndarray) -> LawOutput:
        """The command v for state x (Theorem 3.1, the kernel :func:`decide`), without
        :meth:`commit`'s bookkeeping.

        A finite v comes with a segment other than ``"hold"``; otherwise the output is the
        fallback (:meth:`_hold`).
        """
        return self.decide_at(x, self.estimator.v_r_max(), self.estimator.v_l_min(),
                              self._last_v, self._why)

    def decide_at(self, x: np.ndarray, v_r_max: float, v_l_min: float, last_v: float,
                  why: np.ndarray) -> LawOutput:
        """:meth:`decide` with the estimator's limits and the last command given (the
        simulator rebuilds a hold's reason with it); ``why`` (2, 6, 3) is scratch."""
        scalar = self._scalar and len(x) == 2
        x = (float(x[0]), float(x[1])) if scalar else np.asarray(x, dtype=float)
        s = self.surface.value(x)
        if not all(math.isfinite(a) for a in x):
            return self._hold(s, v_r_max, v_l_min, "non-finite state", last_v)
        if scalar:
            h1, h2, g1, g2 = self.plant.hg2(*x)
            lam = self.surface.lam
            ds: Any = (lam, 1.0)  # SlidingSurface.grad
            w = lam * h1 + 1.0 * h2  # ds @ h: two products, one sum (as numpy computes it)
            r = lam * g1 + 1.0 * g2
        else:
            ds = self.surface.grad(x)
            w = float(ds @ self.plant.h(x))
            r = float(ds @ self.plant.g(x))
        rho = float(self.plant.delta_bound(x, ds, self.rho_plant))
        v, code, theta, feasible, c_up, c_dn, sigma, held = decide(
            self.table, 0, s, w, r, rho, float(ds[-1]), v_r_max, v_l_min, why)
        if held == 1:
            return self._hold(s, v_r_max, v_l_min, "non-finite state", last_v)
        if held == 2:
            return self._hold(s, v_r_max, v_l_min, f"r(x) = ds/dx g(x) = {r} is not > 0",
                              last_v)
        seg_up, seg_down = _NAMES[c_up], _NAMES[c_dn]
        if held:
            text = [f"s{'<' if k == 0 else '>'}0 branch infeasible: "
                    f"{self._why_text(why, k, k == 0)}"
                    for k, code_k in enumerate((c_up, c_dn)) if code_k == _HOLD]
            out = self._hold(s, v_r_max, v_l_min, "; ".join(text) or "non-finite command",
                             last_v)
            out.segment_up, out.segment_down, out.sigma = seg_up, seg_down, sigma
            return out
        return LawOutput(v=v, s=s, segment=_NAMES[code], theta=theta, feasible=feasible,
                         reason="", v_r_max=v_r_max, v_l_min=v_l_min,
                         segment_up=seg_up, segment_down=seg_down, sigma=sigma)

    @staticmethod
    def _hold(s: float, v_r_max: float, v_l_min: float, reason: str, last_v: float
              ) -> LawOutput:
        """Safe fallback: keep the last command (the actuator then does not move)."""
        return LawOutput(v=last_v, s=s, segment="hold", theta=math.nan, feasible=False,
                         reason=f"fallback, holding v={last_v:.6g}: {reason}",
                         v_r_max=v_r_max, v_l_min=v_l_min)


# ---------------------------------------------------------------- the law registry
@dataclass(frozen=True)
class LawContext:
    """What a law is built from: the controller's NOMINAL plant and its bounds, the
    surface, the hysteresis box (built on demand) and ``value(name)``, the checked value
    of any other parameter of the parameter table."""

    plant: Any
    rho_plant: Mapping[str, float]
    surface: SlidingSurface
    box: Callable[[], UncertaintyBox]
    value: Callable[[str], Any]


@dataclass(frozen=True)
class LawKind:
    """A law selectable by the ``law`` parameter: its name, what it is (for the
    parameter's description) and its builder."""

    name: str
    description: str
    build: Callable[[LawContext], Controller]


#: Every law by the value of ``law``, in the order registered.
LAWS: dict[str, LawKind] = {}


def register_law(kind: LawKind) -> LawKind:
    """Add ``kind`` to :data:`LAWS` (a name may be registered once)."""
    if kind.name in LAWS and LAWS[kind.name] is not kind:
        raise ValueError(f"law {kind.name!r} is registered twice")
    LAWS[kind.name] = kind
    return kind


def _sliding(ctx: LawContext, lemma: bool) -> SlidingModeLaw:
    v = ctx.value
    kwargs: dict[str, Any] = dict(
        plant=ctx.plant, rho_plant=ctx.rho_plant, box=ctx.box(), surface=ctx.surface,
        epsilon=v("epsilon"), theta=ThetaRule(v("theta_rule"), v("theta_fraction"),
                                              v("theta_offset")),
        rho_d=v("rho.d"), bank_size=v("working_point.bank_size"),
        margin=v("working_point.margin"), v0=v("initial.v"),
        wp_method=v("working_point.method"))
    return SlidingModeLaw.lemma(**kwargs) if lemma else SlidingModeLaw(**kwargs)


register_law(LawKind("theorem", "Th. 3.1", lambda ctx: _sliding(ctx, lemma=False)))
register_law(LawKind("lemma", "Lemma 3.1", lambda ctx: _sliding(ctx, lemma=True)))

