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
]

UP_SEGMENTS: tuple[str, ...] = ("i", "b", "r", "s")
DOWN_SEGMENTS: tuple[str, ...] = ("s", "t", "l", "i")

#: Numeric codes of the segments for numeric diagnostics topics and logs.
SEGMENT_CODES: dict[str, int] = {
    "i": 0, "b": 1, "r": 2, "s": 3, "t": 4, "l": 5,
    "blend": 6, "hold": 7, "pd": 8, "smc": 9,
}

_F_MIN = 1e-12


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
class _Segment:
    name: str
    m_hat: float
    c_hat: float
    rho_m: float
    rho_c: float
    kind: str  # "affine": u = m v + c ; "shifted": u = m (v - c)
    usable: bool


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
        self.set_box(self.box)
        self._last_v = float(self.v0)

    @classmethod
    def lemma(cls, **kwargs: object) -> SlidingModeLaw:
        """Lemma 3.1, eqs. (9)-(10): only the half lines s (s < 0) and i (s > 0)."""
        return cls(segments_up=("s",), segments_down=("i",), **kwargs)  # type: ignore[arg-type]

    # ------------------------------------------------------------------ setup
    def set_box(self, box: UncertaintyBox) -> None:
        """Use new uncertainty bounds from the next step on (rebuilds the estimator)."""
        n = box.nominal
        segs = {}
        for j in ("s", "i", "b", "t", "r", "l"):
            m_hat, c_aff = n.slope_offset(j)
            kind = "shifted" if j in ("r", "l") else "affine"
            c_hat = getattr(n, f"c_{j}") if kind == "shifted" else c_aff
            segs[j] = _Segment(j, m_hat, c_hat, box.slope_bound(j), box.offset_bound(j),
                               kind, box.law_segment_usable(j))
        self._segs = segs
        self._corners = box.corner_bounds()
        self._limit_table = self._limit_table_of(self._corners)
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
        sg = self._segs[j]
        if sg.kind == "affine":
            v_e = -sg.c_hat / sg.m_hat - w / (r * sg.m_hat)
            num = rho + r * sg.rho_c + r * sg.rho_m * abs(v_e)
        else:
            v_e = sg.c_hat - w / (r * sg.m_hat)
            num = rho + r * (sg.m_hat + sg.rho_m) * sg.rho_c + r * sg.rho_m * abs(sg.c_hat - v_e)
        return v_e, num / (r * (sg.m_hat - sg.rho_m))

    def _limits(self, j: str) -> tuple[float, float]:
        """Robust abscissa range of segment j: (largest lower corner, smallest upper corner)."""
        return self._limit_table[j]

    @staticmethod
    def _limit_table_of(c: Mapping[str, tuple[float, float]]) -> dict[str, tuple[float, float]]:
        """:meth:`_limits` of every segment from the box's corner bounds (once per box)."""
        inf = math.inf
        return {
            "i": (-inf, c["v4"][0]),
            "b": (c["v4"][1], c["v2"][0]),
            "r": (c["v2"][1], c["v3"][0]),
            "s": (c["v3"][1], inf),
            "t": (c["v1"][1], c["v3"][0]),
            "l": (c["v4"][1], c["v1"][0]),
        }

    def branch(self, up: bool, w: float, r: float, rho: float, v_r_max: float,
               v_l_min: float) -> tuple[float, str, float, str]:
        """(v, segment, Θ, why) of the s < 0 (``up``) or s > 0 branch.

        The first feasible segment of the theorem's order is used; ``why`` is empty then,
        and otherwise says why each segment was infeasible (segment ``"hold"``).
        """
        order = self.segments_up if up else self.segments_down
        skipped = []
        for j in order:
            sg = self._segs[j]
            if not sg.usable:
                skipped.append((j, "m̂ - rho_m <= 0", 0.0, 0.0))
                continue
            v_e, f_bar = self.v_e_and_f_bar(j, w, r, rho)
            f_bar = max(f_bar, _F_MIN)
            corner_lo, corner_hi = self._limits(j)
            if up:
                lo = max(v_e + f_bar, v_r_max, corner_lo)
                hi = corner_hi
            else:
                lo = corner_lo
                hi = min(v_e - f_bar, v_l_min, corner_hi)
            if not (math.isfinite(v_e) and math.isfinite(f_bar)):
                skipped.append((j, "non-finite v_e or f̄", lo, hi))
                continue
            if not lo < hi:
                skipped.append((j, "empty interval", lo, hi))
                continue
            if up:
                th_lo = (lo - v_e) / f_bar
                th_hi = (hi - v_e) / f_bar
                theta = self.theta.pick(th_lo, th_hi)
                v = v_e + theta * f_bar
            else:
                th_lo = (v_e - hi) / f_bar
                th_hi = (v_e - lo) / f_bar
                theta = self.theta.pick(th_lo, th_hi)
                v = v_e - theta * f_bar
            return v, j, theta, ""
        why = ", ".join(f"{j}: {what} ({lo:.4g}, {hi:.4g})" for j, what, lo, hi in skipped)
        return math.nan, "hold", math.nan, why or "no segment"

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
        """The command v for state x (Theorem 3.1), without :meth:`commit`'s bookkeeping.

        A finite v comes with a segment other than ``"hold"``; otherwise the output is the
        fallback (:meth:`_hold`).
        """
        scalar = self._scalar and len(x) == 2
        x = (float(x[0]), float(x[1])) if scalar else np.asarray(x, dtype=float)
        s = self.surface.value(x)
        v_r_max = self.estimator.v_r_max()
        v_l_min = self.estimator.v_l_min()
        if not (all(math.isfinite(a) for a in x) and math.isfinite(s)):
            return self._hold(s, v_r_max, v_l_min, "non-finite state")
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
        if not (math.isfinite(r) and r > 0):
            return self._hold(s, v_r_max, v_l_min, f"r(x) = ds/dx g(x) = {r} is not > 0")
        rho = float(self.plant.delta_bound(x, ds, self.rho_plant)) + self.rho_d * abs(ds[-1])
        eps = self.epsilon
        sigma = (s / eps if eps > 0 else math.copysign(1.0, s) if s != 0 else 0.0)
        sigma = min(1.0, max(-1.0, sigma))
        need_up, need_down = sigma < 1.0, sigma > -1.0
        v_up = v_down = math.nan
        seg_up = seg_down = ""
        th_up = th_down = math.nan
        why = []
        if need_up:
            v_up, seg_up, th_up, why_up = self.branch(True, w, r, rho, v_r_max, v_l_min)
            if why_up:
                why.append(f"s<0 branch infeasible: {why_up}")
        if need_down:
            v_down, seg_down, th_down, why_dn = self.branch(False, w, r, rho, v_r_max, v_l_min)
            if why_dn:
                why.append(f"s>0 branch infeasible: {why_dn}")
        if sigma <= -1.0:
            v, seg, theta = v_up, seg_up, th_up
        elif sigma >= 1.0:
            v, seg, theta = v_down, seg_down, th_down
        else:
            v = v_up * (1.0 - sigma) / 2.0 + v_down * (1.0 + sigma) / 2.0
            seg, theta = "blend", math.nan
        if not math.isfinite(v):
            out = self._hold(s, v_r_max, v_l_min, "; ".join(why) or "non-finite command")
            out.segment_up, out.segment_down, out.sigma = seg_up, seg_down, sigma
            return out
        feasible = seg != "hold" and "hold" not in (seg_up, seg_down)
        return LawOutput(v=v, s=s, segment=seg, theta=theta, feasible=feasible,
                         reason="; ".join(why), v_r_max=v_r_max, v_l_min=v_l_min,
                         segment_up=seg_up, segment_down=seg_down, sigma=sigma)

    def _hold(self, s: float, v_r_max: float, v_l_min: float, reason: str) -> LawOutput:
        """Safe fallback: keep the last command (the actuator then does not move)."""
        return LawOutput(v=self._last_v, s=s, segment="hold", theta=math.nan, feasible=False,
                         reason=f"fallback, holding v={self._last_v:.6g}: {reason}",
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

