"""An inverted pendulum on a cart, driven by the cart's acceleration (``cart_pendulum``).

A uniform rod of length l on a pivot carried by a cart; the cart's own servo loop
makes its acceleration follow the actuator output, so the hysteresis sits in that
drive (a belt or a gear with backlash).  With θ the angle from upright and u the cart's
acceleration (positive to the side that raises the rod)::

    x1' = x2
    x2' = ω² sin x1 - β x2 + κ cos x1 · u

with ω² = 3 g / (2 l) and κ = 3 / (2 l) for a uniform rod, β the pivot's viscous
friction over the inertia.  ω² and β are uncertain (Assumption 2.2), κ is a known
constant (the input map g is known).  r(x) = κ cos x1 > 0 only for |x1| < π/2: the law
holds its command beyond, where the cart cannot raise the rod.  The cart's position is
not a state here (its servo loop keeps it in range).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .. import closed_loop as _loop
from ..kernels import jit
from .base import Plant, PlantError, PlantParam
from .integrate import rk4_all

__all__ = ["CartPendulum", "advance", "hg", "loop", "rho", "rhs"]


@jit
def rhs(p: Any, x1: float, x2: float, u: float) -> tuple[float, float]:
    """h(x) + g(x) u, the parameters by name."""
    return x2 + 0.0 * u, p.omega2 * math.sin(x1) - p.beta * x2 + p.kappa * math.cos(x1) * u


@jit
def advance(table: np.ndarray, x1: np.ndarray, x2: np.ndarray, u: np.ndarray,
            steps: np.ndarray, o1: np.ndarray, o2: np.ndarray) -> None:
    """One control period of every plant of ``table`` (:func:`.integrate.rk4_all`)."""
    rk4_all(rhs, table, x1, x2, u, steps, o1, o2)


@jit
def hg(p: Any, x1: float, x2: float) -> tuple[float, float, float, float]:
    """h and g of the pendulum."""
    return x2, p.omega2 * math.sin(x1) - p.beta * x2, 0.0, p.kappa * math.cos(x1)


@jit
def rho(p: Any, b: Any, x1: float, x2: float, ds1: float, ds2: float) -> float:
    """ρ(x) = |∂s/∂x2| (ρ_ω² |sin x1| + ρ_β |x2|) (closed form of the regressor bound)."""
    return abs(ds2) * (b[0] * abs(math.sin(x1)) + b[1] * abs(x2))


@jit
def loop(setup: Any, state: Any, rec: Any, k0: int, k1: int) -> None:
    """The whole-run closed loop of this model (:func:`~..closed_loop.run_loop`)."""
    _loop.run_loop(rhs, hg, rho, setup, state, rec, k0, k1)


class CartPendulum(Plant):
    """h(x) = [x2, ω² sin x1 - β x2], g(x) = [0, κ cos x1], Φ(x) = [[0, 0], [sin x1, -x2]],
    so ρ(x) = |∂s/∂x2| (ρ_ω² |sin x1| + ρ_β |x2|).  Default: a 1 m rod (ω² = 14.715 1/s²,
    κ = 1.5 1/m), β = 0.2 1/s."""

    model = "cart_pendulum"
    description = "cart_pendulum"
    rhs_kernel, advance_kernel, loop_kernel = rhs, advance, loop
    hg_kernel, rho_kernel = hg, rho
    state_names = ("angle", "angular_velocity")
    parameters = (
        PlantParam("omega2", 14.715, "cart_pendulum: ω² = 3 g / (2 l) [1/s²]"),
        PlantParam("beta", 0.2, "cart_pendulum: pivot friction / inertia [1/s]"),
    )

    def __init__(self, omega2: float, beta: float, kappa: float = 1.5) -> None:
        kappa = float(kappa)
        if not (math.isfinite(kappa) and kappa > 0):
            raise PlantError(f"input gain kappa must be finite and > 0, got {kappa}")
        self.kappa = kappa
        self._set_params({"omega2": omega2, "beta": beta})

    def kernel_params(self) -> dict[str, float]:
        return {**self.params(), "kappa": self.kappa}

    def hg2(self, x1: float, x2: float) -> tuple[float, float, float, float]:
        """h and g of the pendulum in scalar math (the kernel :func:`hg`)."""
        return hg.py_func(self, x1, x2)

    def regressor(self, x: np.ndarray) -> np.ndarray:
        x1, x2 = float(x[0]), float(x[1])
        return np.array([[0.0, 0.0], [math.sin(x1), -x2]])
