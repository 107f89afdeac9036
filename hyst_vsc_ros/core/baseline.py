"""Baseline controllers that ignore the hysteresis (they assume the actuator is u = v).

Both implement the :class:`~hyst_vsc_ros.core.laws.Controller` protocol (``reset``,
``compute``) and return :class:`~hyst_vsc_ros.core.laws.LawOutput`, so the simulator,
the metrics and the controller node treat them like the paper's laws.

* :class:`PDController`:  v = v_bias - k_p (x1 - x_ref) - k_d x2          (segment ``'pd'``)
* :class:`ClassicSMC`:    v = -(w(x) + (ρ(x) + η) sat(s/ε)) / (r(x) k_a)  (segment ``'smc'``)

with, as in Section 3, w = ds/dx h(x), r = ds/dx g(x) of the NOMINAL plant and ρ(x) of
Assumption 2.2 (:meth:`Plant.delta_bound`).  The classic sliding-mode law makes
s s' <= -η |s| outside the boundary layer if u = k_a v exactly; with a hysteresis in
between, that guarantee is lost, which is what the comparison shows.  ε = 0 gives the
discontinuous sign law (sign(0) = 0).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from .kernels import jit
from .laws import LawKind, LawOutput, SlidingSurface, register_law

if TYPE_CHECKING:
    from .plants.base import Plant

__all__ = ["ClassicSMC", "PDController", "Surface", "pd_command", "smc_command"]

_NAN = float("nan")


class Surface(Protocol):
    """What the baselines need of a sliding surface (e.g. ``laws.SlidingSurface``)."""

    def value(self, x: np.ndarray) -> float: ...

    def grad(self, x: np.ndarray) -> np.ndarray: ...


@jit
def saturate(v: float, v_max: float) -> float:
    """v clipped to [-v_max, v_max] (v_max = inf: v itself, nan included)."""
    if v_max == math.inf:
        return v
    return min(v_max, max(-v_max, v))


@jit
def pd_command(kp: float, kd: float, x_ref: float, v_bias: float, v_max: float, x1: float,
               x2: float) -> float:
    """The PD command v_bias - k_p (x1 - x_ref) - k_d x2, saturated (inf: none)."""
    return saturate(v_bias - kp * (x1 - x_ref) - kd * x2, v_max)


@jit
def smc_command(eta: float, epsilon: float, gain: float, v_max: float, s: float, w: float,
                r: float, rho: float) -> float:
    """The classic SMC command -(w + (ρ + η) sat(s/ε)) / (r k_a), saturated (inf: none)."""
    if epsilon > 0:
        sat = min(1.0, max(-1.0, s / epsilon))
    else:
        sat = math.copysign(1.0, s) if s != 0 else 0.0
    return saturate(-(w + (rho + eta) * sat) / (r * gain), v_max)


def _limit(v_max: float | None) -> float:
    return math.inf if v_max is None else v_max


class PDController:
    """v = v_bias - k_p (x1 - x_ref) - k_d x2, optionally clipped to [-v_max, v_max].

    ``surface`` (optional, with ``value(x)``) is only used to report s; otherwise s is nan.
    """

    def __init__(self, kp: float, kd: float, x_ref: float = 0.0, v_bias: float = 0.0,
                 v_max: float | None = None, surface: Surface | None = None) -> None:
        for name, val in (("kp", kp), ("kd", kd), ("x_ref", x_ref), ("v_bias", v_bias)):
            if not math.isfinite(float(val)):
                raise ValueError(f"{name} must be finite, got {val}")
        if v_max is not None and not float(v_max) > 0:
            raise ValueError(f"v_max must be > 0 or None, got {v_max}")
        self.kp, self.kd = float(kp), float(kd)
        self.x_ref, self.v_bias = float(x_ref), float(v_bias)
        self.v_max = None if v_max is None else float(v_max)
        self.surface = surface
        self.last_v = 0.0

    def reset(self, v0: float = 0.0) -> None:
        self.last_v = float(v0)

    def compute(self, x: np.ndarray) -> LawOutput:
        x1, x2 = float(x[0]), float(x[1])
        v = _pd(self.kp, self.kd, self.x_ref, self.v_bias, _limit(self.v_max), x1, x2)
        s = float(self.surface.value(x)) if self.surface is not None else _NAN
        self.last_v = v
        return LawOutput(v=v, s=s, segment="pd", theta=_NAN, feasible=True, reason="",
                         v_r_max=_NAN, v_l_min=_NAN)


class ClassicSMC:
    """Classic sliding-mode law on the nominal plant, assuming u = k_a v (no hysteresis).

    Parameters
    ----------
    plant : Plant
        Nominal model (h, g, delta_bound).
    surface : Surface
        s(x) with ``value`` and ``grad``.
    rho_plant : mapping
        Absolute bounds of the plant parameters (ρ(x) of Assumption 2.2).
    eta : float
        Reaching margin η > 0.
    epsilon : float
        Boundary-layer half width ε >= 0; sat(s/ε) for ε > 0, sign(s) for ε = 0.
    actuator_gain : float
        The assumed static actuator gain k_a > 0 (default 1: u = v).
    v_max : float, optional
        Clip the command to [-v_max, v_max].
    """

    def __init__(self, plant: Plant, surface: Surface, rho_plant: Mapping[str, float],
                 eta: float = 0.5, epsilon: float = 0.05, actuator_gain: float = 1.0,
                 v_max: float | None = None) -> None:
        if not (math.isfinite(eta) and eta > 0):
            raise ValueError(f"eta must be finite and > 0, got {eta}")
        if not (math.isfinite(epsilon) and epsilon >= 0):
            raise ValueError(f"epsilon must be finite and >= 0, got {epsilon}")
        if not (math.isfinite(actuator_gain) and actuator_gain > 0):
            raise ValueError(f"actuator_gain must be finite and > 0, got {actuator_gain}")
        if v_max is not None and not float(v_max) > 0:
            raise ValueError(f"v_max must be > 0 or None, got {v_max}")
        self.plant, self.surface = plant, surface
        self.rho_plant = dict(rho_plant)
        plant.delta_bound(np.zeros(plant.n), np.ones(plant.n), self.rho_plant)  # validates
        self.eta, self.epsilon = float(eta), float(epsilon)
        self.actuator_gain = float(actuator_gain)
        self.v_max = None if v_max is None else float(v_max)
        self.last_v = 0.0

    def reset(self, v0: float = 0.0) -> None:
        self.last_v = float(v0)

    def compute(self, x: np.ndarray) -> LawOutput:
        out = self.evaluate(x, self.last_v)
        if out.segment != "hold":
            self.last_v = out.v
        return out

    def evaluate(self, x: np.ndarray, last_v: float) -> LawOutput:
        """:meth:`compute` without its bookkeeping: the output at x, ``last_v`` the
        command a hold keeps (the kernel :func:`smc_command`)."""
        surf = self.surface
        if type(surf) is SlidingSurface and callable(getattr(self.plant, "hg2", None)):
            x1, x2 = float(x[0]), float(x[1])
            s = surf.value((x1, x2))
            if not (math.isfinite(x1) and math.isfinite(x2) and math.isfinite(s)):
                return self._hold(s, "non-finite state", last_v)
            h1, h2, g1, g2 = self.plant.hg2(x1, x2)
            lam = surf.lam
            ds: Any = (lam, 1.0)
            w, r = lam * h1 + 1.0 * h2, lam * g1 + 1.0 * g2
        else:
            x = np.asarray(x, dtype=float)
            s = float(surf.value(x))
            if not (np.all(np.isfinite(x)) and math.isfinite(s)):
                return self._hold(s, "non-finite state", last_v)
            ds = np.asarray(surf.grad(x), dtype=float)
            w = float(ds @ self.plant.h(x))
            r = float(ds @ self.plant.g(x))
        if not (math.isfinite(r) and r > 0):
            return self._hold(s, f"r(x) = ds/dx g(x) = {r} is not > 0", last_v)
        rho = self.plant.delta_bound(x, ds, self.rho_plant)
        v = _smc(self.eta, self.epsilon, self.actuator_gain, _limit(self.v_max), s, w, r, rho)
        return LawOutput(v=v, s=s, segment="smc", theta=_NAN, feasible=True, reason="",
                         v_r_max=_NAN, v_l_min=_NAN)

    @staticmethod
    def _hold(s: float, reason: str, last_v: float) -> LawOutput:
        return LawOutput(v=last_v, s=s, segment="hold", theta=_NAN, feasible=False,
                         reason=f"fallback, holding v={last_v:.6g}: {reason}",
                         v_r_max=_NAN, v_l_min=_NAN)


#: The kernels' Python forms: one sample from Python costs less than a compiled call.
_pd, _smc = pd_command.py_func, smc_command.py_func


register_law(LawKind("smc", "classic SMC assuming u = v", lambda ctx: ClassicSMC(
    plant=ctx.plant, rho_plant=ctx.rho_plant, surface=ctx.surface,
    epsilon=ctx.value("epsilon"), eta=ctx.value("baseline.eta"))))
register_law(LawKind("pd", "", lambda ctx: PDController(
    kp=ctx.value("baseline.kp"), kd=ctx.value("baseline.kd"), x_ref=ctx.value("x_ref"))))

