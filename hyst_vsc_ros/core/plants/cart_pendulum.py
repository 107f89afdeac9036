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
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..kernels import jit
from .base import Plant, PlantError, PlantParam
from .integrate import rk4_all

__all__ = ["CartPendulum", "advance", "rhs"]


@jit
def rhs(p: Any, x1: float, x2: float, u: float) -> tuple[float, float]:
    """h(x) + g(x) u, the parameters by name."""
    return x2 + 0.0 * u, p.omega2 * math.sin(x1) - p.beta * x2 + p.kappa * math.cos(x1) * u


@jit
def advance(table: np.ndarray, x1: np.ndarray, x2: np.ndarray, u: np.ndarray,
            steps: np.ndarray, o1: np.ndarray, o2: np.ndarray) -> None:
    """One control period of every plant of ``table`` (:func:`.integrate.rk4_all`)."""
    rk4_all(rhs, table, x1, x2, u, steps, o1, o2)


class CartPendulum(Plant):
    """h(x) = [x2, ω² sin x1 - β x2], g(x) = [0, κ cos x1], Φ(x) = [[0, 0], [sin x1, -x2]],
    so ρ(x) = |∂s/∂x2| (ρ_ω² |sin x1| + ρ_β |x2|).  Default: a 1 m rod (ω² = 14.715 1/s²,
    κ = 1.5 1/m), β = 0.2 1/s."""

    model = "cart_pendulum"
    description = "cart_pendulum"
    rhs_kernel, advance_kernel = rhs, advance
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
        """h and g of the pendulum in scalar math."""
        return x2, self.omega2 * math.sin(x1) - self.beta * x2, 0.0, self.kappa * math.cos(x1)

    def regressor(self, x: np.ndarray) -> np.ndarray:
        x1, x2 = float(x[0]), float(x[1])
        return np.array([[0.0, 0.0], [math.sin(x1), -x2]])

    def delta_bound(self, x: np.ndarray, ds_dx: np.ndarray,
                    rho: Mapping[str, float]) -> float:
        """ρ(x) = |∂s/∂x2| (ρ_ω² |sin x1| + ρ_β |x2|) (closed form of the regressor bound)."""
        r_w, r_b = self._bounds_vector(rho)
        x1, x2 = float(x[0]), float(x[1])
        return abs(float(ds_dx[1])) * (r_w * abs(math.sin(x1)) + r_b * abs(x2))
