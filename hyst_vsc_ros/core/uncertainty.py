"""Assumption 2.1: uncertain hysteresis parameters inside a known box.

m_j = m̂_j + Δm_j with |Δm_j| <= rho_mj, j in {t, l, r, b, s, i};
c_j = ĉ_j + Δc_j with |Δc_j| <= rho_cj, j in {t, l, r, b}.

c_s and c_i are derived (c_s = u3 - m_s v3, c_i = u4 - m_i v4), so their bounds follow
from the box: :meth:`UncertaintyBox.offset_bound` returns for s and i the largest deviation of
the derived offset from its nominal value over the box.

Worst-case corners (the barred and underlined v_j of Section 2.1) are the largest and
smallest corner abscissas over the box.  Each corner (and each derived offset) is, in
every single parameter with the others fixed, affine (the c's) or a ratio of affine
functions with no pole in the box (the m's), hence monotone; the extremes over the box
are therefore attained at its vertices, and :meth:`UncertaintyBox.corner_bounds`
computes them exactly by enumerating the 2^4 (2^5 for c_s, c_i) vertices that matter.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .hysteresis import PARAM_NAMES, HysteresisError, HysteresisParams

__all__ = ["OFFSET_KEYS", "SLOPE_KEYS", "UncertaintyBox", "UncertaintyError"]

#: Segments with an uncertain slope m_j and with an uncertain offset c_j (Assumption 2.1).
SLOPE_KEYS: tuple[str, ...] = ("t", "l", "r", "b", "s", "i")
OFFSET_KEYS: tuple[str, ...] = ("t", "l", "r", "b")

# parameters each derived quantity depends on
_DEPENDS = {
    "v1": ("m_l", "c_l", "m_t", "c_t"),
    "v2": ("m_r", "c_r", "m_b", "c_b"),
    "v3": ("m_r", "c_r", "m_t", "c_t"),
    "v4": ("m_l", "c_l", "m_b", "c_b"),
    "c_s": ("m_r", "c_r", "m_t", "c_t", "m_s"),
    "c_i": ("m_l", "c_l", "m_b", "c_b", "m_i"),
}


class UncertaintyError(ValueError):
    """An uncertainty box, or a parameter set checked against it, is invalid."""


def _derived(name: str, q: Mapping[str, np.ndarray]) -> np.ndarray:
    if name == "v1":
        return (q["m_l"] * q["c_l"] + q["c_t"]) / (q["m_l"] - q["m_t"])
    if name == "v2":
        return (q["m_r"] * q["c_r"] + q["c_b"]) / (q["m_r"] - q["m_b"])
    if name == "v3":
        return (q["m_r"] * q["c_r"] + q["c_t"]) / (q["m_r"] - q["m_t"])
    if name == "v4":
        return (q["m_l"] * q["c_l"] + q["c_b"]) / (q["m_l"] - q["m_b"])
    if name == "c_s":
        v3 = _derived("v3", q)  # same expression as HysteresisParams.c_s = u3 - m_s v3
        return (q["m_t"] * v3 + q["c_t"]) - q["m_s"] * v3
    if name == "c_i":
        v4 = _derived("v4", q)
        return (q["m_b"] * v4 + q["c_b"]) - q["m_i"] * v4
    raise KeyError(name)


@dataclass(frozen=True)
class UncertaintyBox:
    """Nominal hysteresis parameters and the bounds of Assumption 2.1.

    Parameters
    ----------
    nominal : HysteresisParams
        The nominal values m̂_j, ĉ_j.
    rho_m : mapping j -> rho_mj for j in :data:`SLOPE_KEYS` (missing keys mean 0).
    rho_c : mapping j -> rho_cj for j in :data:`OFFSET_KEYS` (missing keys mean 0).

    Raises
    ------
    UncertaintyError
        A bound is negative or not finite; m̂_j - rho_mj <= 0 for j in s, i, r, l (the
        law divides by it, f̄_j of Section 3); m̂_j - rho_mj < 0 for t, b (slopes must be
        nonnegative); or min m_r, min m_l do not exceed max m_t, max m_b over the box
        (then a corner can disappear inside the box).
    """

    nominal: HysteresisParams
    rho_m: Mapping[str, float] = field(default_factory=dict)
    rho_c: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        rm = {j: float(self.rho_m.get(j, 0.0)) for j in SLOPE_KEYS}
        rc = {j: float(self.rho_c.get(j, 0.0)) for j in OFFSET_KEYS}
        unknown = sorted(set(self.rho_m) - set(SLOPE_KEYS)) + sorted(
            set(self.rho_c) - set(OFFSET_KEYS))
        if unknown:
            raise UncertaintyError(f"unknown uncertainty keys {unknown}")
        object.__setattr__(self, "rho_m", rm)
        object.__setattr__(self, "rho_c", rc)
        problem = self.problem()
        if problem:
            raise UncertaintyError(problem)

    @classmethod
    def relative(cls, nominal: HysteresisParams, rel_m: float = 0.15,
                 rel_c: float = 0.35) -> UncertaintyBox:
        """Bounds as fractions of the nominal values (Section 5: 15% on m_j, 35% on c_j)."""
        return cls(nominal,
                   {j: rel_m * abs(getattr(nominal, f"m_{j}")) for j in SLOPE_KEYS},
                   {j: rel_c * abs(getattr(nominal, f"c_{j}")) for j in OFFSET_KEYS})

    # ------------------------------------------------------------ validation
    def problem(self) -> str:
        """The first violated condition as a sentence, or ``""``."""
        for kind, table in (("rho_m", self.rho_m), ("rho_c", self.rho_c)):
            for j, rho in table.items():
                if not math.isfinite(rho) or rho < 0:
                    return f"{kind}_{j} must be finite and >= 0, got {rho}"
        n = self.nominal
        for j in ("s", "i", "r", "l"):
            m_hat = getattr(n, f"m_{j}")
            if not m_hat - self.rho_m[j] > 0:
                return (f"need m̂_{j} - rho_m{j} > 0 (f̄_{j} of Section 3 divides by it): "
                        f"m̂_{j}={m_hat}, rho_m{j}={self.rho_m[j]}")
        for j in ("t", "b"):
            m_hat = getattr(n, f"m_{j}")
            if m_hat - self.rho_m[j] < 0:
                return (f"need m̂_{j} - rho_m{j} >= 0 (slopes are nonnegative, Assumption "
                        f"2.1): m̂_{j}={m_hat}, rho_m{j}={self.rho_m[j]}")
        lo, hi = self.interval
        flat = max(hi["m_t"], hi["m_b"])
        for j in ("r", "l"):
            if not lo[f"m_{j}"] > flat:
                return (f"need min m_{j} > max(m_t, m_b) over the box so that the corners "
                        f"exist for every parameter set: min m_{j}={lo[f'm_{j}']:.6g}, "
                        f"max m_t={hi['m_t']:.6g}, max m_b={hi['m_b']:.6g}")
        return ""

    def law_segment_usable(self, segment: str) -> bool:
        """Whether f̄_j of Section 3 exists: m̂_j - rho_mj > 0 (false for t, b of a backlash)."""
        return getattr(self.nominal, f"m_{segment}") - self.rho_m[segment] > 0

    # ------------------------------------------------------------ intervals
    @property
    def interval(self) -> tuple[dict[str, float], dict[str, float]]:
        """(lower, upper) value of every free parameter over the box."""
        lo, hi = {}, {}
        for name in PARAM_NAMES:
            j = name[2:]
            rho = (self.rho_m if name.startswith("m_") else self.rho_c).get(j, 0.0)
            x = getattr(self.nominal, name)
            lo[name], hi[name] = x - rho, x + rho
        return lo, hi

    def _vertex_values(self, name: str) -> np.ndarray:
        lo, hi = self.interval
        deps = _DEPENDS[name]
        grid = np.array(list(itertools.product((0, 1), repeat=len(deps))), dtype=bool)
        q = {}
        for k, dep in enumerate(deps):
            q[dep] = np.where(grid[:, k], hi[dep], lo[dep])
        return _derived(name, q)

    def bounds(self, name: str) -> tuple[float, float]:
        """Exact (min, max) of a derived quantity (v1..v4, c_s, c_i) over the box."""
        values = self._vertex_values(name)
        return float(values.min()), float(values.max())

    def corner_bounds(self) -> dict[str, tuple[float, float]]:
        """``{"v1": (v̲1, v̄1), ..., "v4": (v̲4, v̄4)}``: worst-case corners, Section 2.1."""
        return {k: self.bounds(k) for k in ("v1", "v2", "v3", "v4")}

    def offset_bound(self, segment: str) -> float:
        """rho_cj = max |c_j - ĉ_j| over the box (for s, i: induced by the derived offset)."""
        if segment in OFFSET_KEYS:
            return self.rho_c[segment]
        if segment in ("s", "i"):
            lo, hi = self.bounds(f"c_{segment}")
            c_hat = getattr(self.nominal, f"c_{segment}")
            return max(hi - c_hat, c_hat - lo)
        raise KeyError(segment)

    def slope_bound(self, segment: str) -> float:
        """rho_mj."""
        return self.rho_m[segment]

    # ------------------------------------------------------------ membership, draws
    def check(self, params: HysteresisParams, tol: float = 1e-12) -> None:
        """Raise :class:`UncertaintyError` naming the first parameter outside the box."""
        lo, hi = self.interval
        for name in PARAM_NAMES:
            x = getattr(params, name)
            scale = tol * (1.0 + abs(x))
            if not lo[name] - scale <= x <= hi[name] + scale:
                raise UncertaintyError(f"true {name}={x} is outside the uncertainty box "
                                       f"[{lo[name]:.6g}, {hi[name]:.6g}]")

    def contains(self, params: HysteresisParams) -> bool:
        try:
            self.check(params)
        except UncertaintyError:
            return False
        return True

    def sample(self, n: int, seed: int | np.random.Generator | None = 0,
               max_tries: int = 100) -> list[HysteresisParams]:
        """Draw ``n`` "true" parameter sets uniformly from the box.

        Draws whose geometry is not a hysteresis loop are redrawn (rejection sampling);
        :class:`UncertaintyError` after ``max_tries`` consecutive rejections.
        """
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        lo, hi = self.interval
        out: list[HysteresisParams] = []
        while len(out) < n:
            for _ in range(max_tries):
                values = {k: rng.uniform(lo[k], hi[k]) if hi[k] > lo[k] else lo[k]
                          for k in PARAM_NAMES}
                try:
                    out.append(HysteresisParams(**values))
                    break
                except HysteresisError:
                    continue
            else:
                raise UncertaintyError(
                    f"{max_tries} consecutive draws from the box gave no valid loop")
        return out

    def vertices(self, n: int,
                 seed: int | np.random.Generator | None = 0) -> list[HysteresisParams]:
        """``n`` distinct valid random vertices of the box (all parameters at a bound)."""
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        lo, hi = self.interval
        seen: set[tuple[bool, ...]] = set()
        out: list[HysteresisParams] = []
        limit = 2 ** len(PARAM_NAMES)
        while len(out) < n and len(seen) < limit:
            pick = tuple(bool(b) for b in rng.integers(0, 2, len(PARAM_NAMES)))
            if pick in seen:
                continue
            seen.add(pick)
            values = {k: hi[k] if b else lo[k] for k, b in zip(PARAM_NAMES, pick, strict=True)}
            try:
                out.append(HysteresisParams(**values))
            except HysteresisError:
                continue
        return out
