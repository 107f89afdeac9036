"""A linear mass-spring-damper (``plant.model: mass_spring_damper``)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .. import closed_loop as _loop
from ..kernels import jit
from .base import Plant, PlantError, PlantParam
from .integrate import rk4_all

__all__ = ["MassSpringDamper", "advance", "hg", "loop", "rho", "rhs"]


@jit
def rhs(p: Any, x1: float, x2: float, u: float) -> tuple[float, float]:
    """x1' = x2, x2' = (u - k x1 - c x2) / m, the parameters by name (inv_m = 1/m)."""
    return x2, (u - p.k * x1 - p.c * x2) * p.inv_m


@jit
def advance(table: np.ndarray, x1: np.ndarray, x2: np.ndarray, u: np.ndarray,
            steps: np.ndarray, o1: np.ndarray, o2: np.ndarray) -> None:
    """One control period of every plant of ``table`` (:func:`.integrate.rk4_all`)."""
    rk4_all(rhs, table, x1, x2, u, steps, o1, o2)


@jit
def hg(p: Any, x1: float, x2: float) -> tuple[float, float, float, float]:
    """h = A x and g = B of the linear plant."""
    return x2, (-p.k * x1 - p.c * x2) / p.m, 0.0, 1.0 / p.m


@jit
def rho(p: Any, b: Any, x1: float, x2: float, ds1: float, ds2: float) -> float:
    """ρ(x) = |∂s/∂x2| (ρ_k |x1| + ρ_c |x2|) / m (closed form of the regressor bound)."""
    return abs(ds2) * (b[0] * abs(x1) + b[1] * abs(x2)) / p.m


@jit
def loop(setup: Any, state: Any, rec: Any, k0: int, k1: int) -> None:
    """The whole-run closed loop of this model (:func:`~..closed_loop.run_loop`)."""
    _loop.run_loop(rhs, hg, rho, setup, state, rec, k0, k1)


class MassSpringDamper(Plant):
    """Linear mass-spring-damper with known mass m and uncertain k, c::

        x1' = x2
        x2' = -(k/m) x1 - (c/m) x2 + u/m

    h(x) = A x with A = [[0, 1], [-k/m, -c/m]], g = [0, 1/m], Φ(x) = [[0, 0],
    [-x1/m, -x2/m]]; ρ(x) = |∂s/∂x2| (ρ_k |x1| + ρ_c |x2|) / m.
    """

    model = "mass_spring_damper"
    description = "mass_spring_damper"
    rhs_kernel, advance_kernel, loop_kernel = rhs, advance, loop
    hg_kernel, rho_kernel = hg, rho
    state_names = ("position", "velocity")
    parameters = (
        PlantParam("k", 4.0, "mass_spring_damper: x2' = -(k x1 + c x2)/m + u/m, m = 1"),
        PlantParam("c", 0.5, "mass_spring_damper: x2' = -(k x1 + c x2)/m + u/m, m = 1"),
    )

    def __init__(self, k: float, c: float, m: float = 1.0) -> None:
        m = float(m)
        if not (math.isfinite(m) and m > 0):
            raise PlantError(f"mass m must be finite and > 0, got {m}")
        self.m = m
        self._set_params({"k": k, "c": c})

    def A(self) -> np.ndarray:
        """State matrix of the linear plant."""
        return np.array([[0.0, 1.0], [-self.k / self.m, -self.c / self.m]])

    def B(self) -> np.ndarray:
        """Input vector of the linear plant (equals g)."""
        return np.array([0.0, 1.0 / self.m])

    def hg2(self, x1: float, x2: float) -> tuple[float, float, float, float]:
        """h and g in scalar math (the kernel :func:`hg`)."""
        return hg.py_func(self, x1, x2)

    def regressor(self, x: np.ndarray) -> np.ndarray:
        x1, x2 = float(x[0]), float(x[1])
        return np.array([[0.0, 0.0], [-x1 / self.m, -x2 / self.m]])

    def kernel_params(self) -> dict[str, float]:
        return {"k": self.k, "c": self.c, "m": self.m, "inv_m": 1.0 / self.m}
