"""The "extended" hysteresis actuator of Section 2.1 (eqs. 3-6), scalar form.

Six lines in the (v, u) plane (eq. 3)::

    r: u = m_r (v - c_r)      t: u = m_t v + c_t      s: u = m_s v + c_s   (v >= v3)
    l: u = m_l (v - c_l)      b: u = m_b v + c_b      i: u = m_i v + c_i   (v <= v4)

with corners v1..v4 and derived offsets c_s = u3 - m_s v3, c_i = u4 - m_i v4.  On
[v4, v3] the ascending boundary is L(v) = max(b(v), r(v)), the descending one
U(v) = min(l(v), t(v)); the states Sigma_B are the band L <= u <= U and the half lines
s, i beyond.  The map Phi_h (eqs. 4-6) for a monotone move of the input from v0 to v
is exact, corners included::

    rising  (v > v0):  u(v) = clip(u0 + m_b (v - v0), L(v), U(v))  for v <= v3, s(v) beyond
    falling (v < v0):  u(v) = clip(u0 + m_t (v - v0), L(v), U(v))  for v >= v4, i(v) beyond

It is rate independent, so a sampled input is simulated exactly.  Initial states
outside Sigma_B are rejected or projected (``project=True``: u moved to the nearest
point of Sigma_B at that v).  docs/paper-and-code.md, section 1 derives the corners,
the loop and the clip (with the sign of v_h corrected).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass, fields, replace

import numpy as np

from .kernels import lower as _lower_kernel
from .kernels import move
from .kernels import upper as _upper_kernel

__all__ = [
    "PARAM_NAMES",
    "SEGMENTS",
    "ExtendedHysteresis",
    "HysteresisError",
    "HysteresisParams",
]

#: Names of the ten free parameters, in a fixed order used by arrays and configs.
PARAM_NAMES: tuple[str, ...] = (
    "m_r", "m_l", "m_t", "m_b", "m_s", "m_i", "c_r", "c_t", "c_l", "c_b",
)

#: The six lines of eq. (3).
SEGMENTS: tuple[str, ...] = ("i", "b", "r", "s", "t", "l")

#: Relative tolerance used when deciding whether a state lies in Sigma_B.
_STATE_TOL = 1e-9


class HysteresisError(ValueError):
    """Invalid hysteresis parameters, state or input; the message names the condition."""


@dataclass(frozen=True)
class HysteresisParams:
    """The ten parameters of the extended hysteresis, eq. (3), validated on construction.

    Parameters
    ----------
    m_r, m_l, m_t, m_b, m_s, m_i : float
        Slopes of the right, left, top, bottom, upper (s) and lower (i) lines.
        Assumption 2.1: m_t, m_b >= 0; m_s, m_i > 0.  A loop also needs m_r, m_l > 0,
        m_r > max(m_t, m_b) and m_l > max(m_t, m_b) (the corners P1..P4 exist and the
        ascending boundary lies below the descending one).
    c_r, c_l : float
        Abscissas where r and l cross u = 0.
    c_t, c_b : float
        Ordinates at v = 0 of the top and bottom lines.

    Raises
    ------
    HysteresisError
        If a value is not finite, a slope condition fails, or the corners are not in
        the order v4 <= v1 <= v3 and v4 <= v2 <= v3 that makes the six lines a loop.
        Degenerate loops (a dead zone: the loop collapses onto a segment) are legal.
    """

    m_r: float
    m_l: float
    m_t: float
    m_b: float
    m_s: float
    m_i: float
    c_r: float
    c_t: float
    c_l: float
    c_b: float

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise HysteresisError(f"{f.name} must be a real number, got {value!r}") from None
            if not math.isfinite(value):
                raise HysteresisError(f"{f.name} must be finite, got {value}")
            object.__setattr__(self, f.name, value)
        problem = geometry_problem(self)
        if problem:
            raise HysteresisError(problem)

    # ------------------------------------------------------------------ builders
    @classmethod
    def from_mapping(cls, values: dict[str, float]) -> HysteresisParams:
        """Build from a mapping with exactly the keys of :data:`PARAM_NAMES`."""
        missing = [k for k in PARAM_NAMES if k not in values]
        extra = [k for k in values if k not in PARAM_NAMES]
        if missing or extra:
            raise HysteresisError(
                f"hysteresis parameters: missing {missing or 'none'}, unknown {extra or 'none'}"
            )
        return cls(**{k: values[k] for k in PARAM_NAMES})

    @classmethod
    def section5(cls, m_s: float = 1.0, m_i: float = 1.0) -> HysteresisParams:
        """Nominal values of Section 5: m_r=5, m_l=8, m_t=0.7, m_b=0.5, c_r=c_t=1, c_l=c_b=-1.

        The paper does not give m_s and m_i (docs/paper-and-code.md); 1.0 is this package's choice.
        """
        return cls(m_r=5.0, m_l=8.0, m_t=0.7, m_b=0.5, m_s=m_s, m_i=m_i,
                   c_r=1.0, c_t=1.0, c_l=-1.0, c_b=-1.0)

    @classmethod
    def backlash(cls, m: float, c_l: float, c_r: float, u_max: float = 1e3) -> HysteresisParams:
        """Backlash (play operator) of slope ``m`` and dead band [c_l, c_r], Remark 2.1.

        m_t = m_b = 0, m_r = m_l = m_s = m_i = m, c_t = u_max, c_b = -u_max.  The model
        equals the classic backlash while |u| stays below ``u_max`` ("c_t and c_b
        sufficiently large", i.e. beyond the operating range).
        """
        if not c_l <= c_r:
            raise HysteresisError(f"backlash needs c_l <= c_r, got c_l={c_l}, c_r={c_r}")
        return cls(m_r=m, m_l=m, m_t=0.0, m_b=0.0, m_s=m, m_i=m,
                   c_r=c_r, c_t=u_max, c_l=c_l, c_b=-u_max)

    @classmethod
    def dead_zone(cls, m_s: float, m_i: float, c_l: float, c_r: float,
                  m_r: float | None = None, m_l: float | None = None) -> HysteresisParams:
        """Dead zone of Remark 2.1: c_t = c_b = m_t = m_b = 0.

        The loop collapses onto u = 0 for v in [c_l, c_r]; outside, u = m_s (v - c_r) and
        u = m_i (v - c_l).  m_r and m_l only fix zero-length corner segments; by default
        they equal m_s and m_i.
        """
        return cls(m_r=m_s if m_r is None else m_r, m_l=m_i if m_l is None else m_l,
                   m_t=0.0, m_b=0.0, m_s=m_s, m_i=m_i, c_r=c_r, c_t=0.0, c_l=c_l, c_b=0.0)

    def replace(self, **changes: float) -> HysteresisParams:
        """A validated copy with some parameters changed."""
        return replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        return asdict(self)

    def as_array(self) -> np.ndarray:
        """The parameters as a float array in :data:`PARAM_NAMES` order."""
        return np.array([getattr(self, k) for k in PARAM_NAMES], dtype=float)

    # ------------------------------------------------------------------ corners
    @property
    def v1(self) -> float:
        """P1 = l ∩ t (upper left)."""
        return (self.m_l * self.c_l + self.c_t) / (self.m_l - self.m_t)

    @property
    def v2(self) -> float:
        """P2 = r ∩ b (lower right)."""
        return (self.m_r * self.c_r + self.c_b) / (self.m_r - self.m_b)

    @property
    def v3(self) -> float:
        """P3 = r ∩ t (upper right)."""
        return (self.m_r * self.c_r + self.c_t) / (self.m_r - self.m_t)

    @property
    def v4(self) -> float:
        """P4 = l ∩ b (lower left)."""
        return (self.m_l * self.c_l + self.c_b) / (self.m_l - self.m_b)

    @property
    def u1(self) -> float:
        return self.m_t * self.v1 + self.c_t

    @property
    def u2(self) -> float:
        return self.m_b * self.v2 + self.c_b

    @property
    def u3(self) -> float:
        return self.m_t * self.v3 + self.c_t

    @property
    def u4(self) -> float:
        return self.m_b * self.v4 + self.c_b

    @property
    def c_s(self) -> float:
        """c_s = u3 - m_s v3 (Section 2.1)."""
        return self.u3 - self.m_s * self.v3

    @property
    def c_i(self) -> float:
        """c_i = u4 - m_i v4 (Section 2.1)."""
        return self.u4 - self.m_i * self.v4

    def corners(self) -> dict[str, tuple[float, float]]:
        """The four corners as ``{"P1": (v1, u1), ...}``."""
        return {"P1": (self.v1, self.u1), "P2": (self.v2, self.u2),
                "P3": (self.v3, self.u3), "P4": (self.v4, self.u4)}

    # ------------------------------------------------------------------ lines
    def line(self, segment: str, v: float) -> float:
        """u on line ``segment`` (one of :data:`SEGMENTS`) at input v, eq. (3)."""
        m, c = self.slope_offset(segment)
        return m * v + c

    def slope_offset(self, segment: str) -> tuple[float, float]:
        """(m, c) with the line written u = m v + c."""
        if segment == "r":
            return self.m_r, -self.m_r * self.c_r
        if segment == "l":
            return self.m_l, -self.m_l * self.c_l
        if segment == "t":
            return self.m_t, self.c_t
        if segment == "b":
            return self.m_b, self.c_b
        if segment == "s":
            return self.m_s, self.c_s
        if segment == "i":
            return self.m_i, self.c_i
        raise KeyError(f"unknown segment {segment!r}; expected one of {SEGMENTS}")

    def lower(self, v: float) -> float:
        """Ascending boundary of Sigma_B: i, b, r, s from left to right
        (the kernel :func:`.kernels.lower`)."""
        return _lower(self, v)

    def upper(self, v: float) -> float:
        """Descending boundary of Sigma_B: i, l, t, s from left to right
        (the kernel :func:`.kernels.upper`)."""
        return _upper(self, v)


def geometry_problem(p: HysteresisParams) -> str:
    """The first violated loop condition of ``p`` as a sentence, or ``""`` if valid."""
    for name in ("m_t", "m_b"):
        if getattr(p, name) < 0:
            return f"{name} must be >= 0 (Assumption 2.1), got {getattr(p, name)}"
    for name in ("m_s", "m_i", "m_r", "m_l"):
        if getattr(p, name) <= 0:
            return f"{name} must be > 0 (Assumption 2.1), got {getattr(p, name)}"
    top = max(p.m_t, p.m_b)
    if not p.m_r > top:
        return (f"m_r must exceed m_t and m_b so that r meets t and b (corners P2, P3): "
                f"m_r={p.m_r}, m_t={p.m_t}, m_b={p.m_b}")
    if not p.m_l > top:
        return (f"m_l must exceed m_t and m_b so that l meets t and b (corners P1, P4): "
                f"m_l={p.m_l}, m_t={p.m_t}, m_b={p.m_b}")
    v1, v2, v3, v4 = p.v1, p.v2, p.v3, p.v4
    tol = _STATE_TOL * (1.0 + max(abs(v1), abs(v2), abs(v3), abs(v4)))
    checks = (
        (v4 <= v1 + tol, "v4 <= v1 (segment l from P4 up to P1)"),
        (v1 <= v3 + tol, "v1 <= v3 (segment t from P1 to P3)"),
        (v4 <= v2 + tol, "v4 <= v2 (segment b from P4 to P2)"),
        (v2 <= v3 + tol, "v2 <= v3 (segment r from P2 up to P3)"),
    )
    for ok, what in checks:
        if not ok:
            return (f"corner order violated, need {what}: v1={v1:.6g}, v2={v2:.6g}, "
                    f"v3={v3:.6g}, v4={v4:.6g}; the six lines do not form a hysteresis loop")
    return ""


class ExtendedHysteresis:
    """Scalar extended-hysteresis actuator with memory, eqs. (4)-(6).

    Parameters
    ----------
    params : HysteresisParams
        The (true) parameters of this actuator.
    v0 : float
        Initial input.
    u0 : float, optional
        Initial output; default: the midpoint of Sigma_B at ``v0``.
    project : bool
        If the initial state is outside Sigma_B, project it (True) or raise (False).

    Examples
    --------
    >>> act = ExtendedHysteresis(HysteresisParams.section5(), v0=0.0)
    >>> round(act.step(3.0), 6)  # far right: on the s half-line
    3.581395
    """

    def __init__(self, params: HysteresisParams, v0: float = 0.0, u0: float | None = None,
                 *, project: bool = False) -> None:
        self.params = params
        self.v = 0.0
        self.u = 0.0
        self.reset(v0, u0, project=project)

    def reset(self, v0: float, u0: float | None = None, *, project: bool = False) -> None:
        """Set the state (v0, u0); see the module docstring for the projection rule."""
        p = self.params
        v0 = float(v0)
        if not math.isfinite(v0) or (u0 is not None and not math.isfinite(float(u0))):
            raise HysteresisError(f"initial state must be finite, got v0={v0}, u0={u0}")
        lo, hi = p.lower(v0), p.upper(v0)
        if u0 is None:
            u0 = 0.5 * (lo + hi)
        u0 = float(u0)
        tol = _STATE_TOL * (1.0 + abs(lo) + abs(hi))
        if not lo - tol <= u0 <= hi + tol:
            if not project:
                raise HysteresisError(
                    f"initial state (v={v0}, u={u0}) is outside Sigma_B: at v={v0} the "
                    f"output must lie in [{lo:.6g}, {hi:.6g}]"
                )
        self.v, self.u = v0, min(max(u0, lo), hi)

    @property
    def state(self) -> tuple[float, float]:
        return self.v, self.u

    def step(self, v: float) -> float:
        """Move the input monotonically from the current v to ``v``; return the new u.

        A non-finite ``v`` raises :class:`HysteresisError` and leaves the state unchanged.
        """
        v = float(v)
        if not math.isfinite(v):
            raise HysteresisError(f"hysteresis input must be finite, got {v}")
        self.u = _move(self.params, self.v, self.u, v)
        self.v = v
        return self.u

    def run(self, vs: Iterable[float]) -> np.ndarray:
        """Apply a sequence of inputs; return the outputs as an array."""
        return np.fromiter((self.step(v) for v in vs), dtype=float)

    def region(self) -> str:
        """Where the working point is: one of the segments, or ``"interior"`` (Lambda)."""
        return classify(self.params, self.v, self.u)

    def rising_hit(self) -> float:
        """Abscissa at which a rising input reaches the ascending boundary (i, b, r, s).

        Equals v if the state is already on it; the inner line of slope m_b meets r at
        v_u = v + (u - r(v)) / (m_r - m_b), and P3 is reached at v3 at the latest.
        """
        return _rising_hit(self.params, self.v, self.u)

    def falling_hit(self) -> float:
        """Abscissa at which a falling input reaches the descending boundary (s, t, l, i)."""
        return _falling_hit(self.params, self.v, self.u)


#: The exact map of one monotone move (eqs. 4-6): the kernel :func:`.kernels.move`, whose
#: Python form reads a HysteresisParams by name (one sample: no compiled call needed).
_move = move.py_func
_lower, _upper = _lower_kernel.py_func, _upper_kernel.py_func


def _rising_hit(p: HysteresisParams, v: float, u: float) -> float:
    if v >= p.v3 or v <= p.v4:
        return v
    if u <= p.lower(v) + _STATE_TOL * (1.0 + abs(u)):
        return v
    v_u = v + (u - p.m_r * (v - p.c_r)) / (p.m_r - p.m_b)
    return min(v_u, p.v3)


def _falling_hit(p: HysteresisParams, v: float, u: float) -> float:
    if v >= p.v3 or v <= p.v4:
        return v
    if u >= p.upper(v) - _STATE_TOL * (1.0 + abs(u)):
        return v
    v_d = v - (p.m_l * (v - p.c_l) - u) / (p.m_l - p.m_t)
    return max(v_d, p.v4)


def classify(p: HysteresisParams, v: float, u: float) -> str:
    """Segment of Sigma_B's boundary that (v, u) lies on, or ``"interior"``."""
    if v >= p.v3:
        return "s"
    if v <= p.v4:
        return "i"
    tol = 1e-7 * (1.0 + abs(u))
    if abs(u - p.lower(v)) <= tol:
        return "b" if v < p.v2 else "r"
    if abs(u - p.upper(v)) <= tol:
        return "l" if v < p.v1 else "t"
    return "interior"
