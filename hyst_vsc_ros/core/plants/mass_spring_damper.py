"""A linear mass-spring-damper (``plant.model: mass_spring_damper``)."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ..kernels import jit
from .base import Plant, PlantError, PlantParam
from .integrate import rk4_all

__all__ = ["MassSpringDamper", "advance", "rhs"]


@jit
def rhs(p: Any, x1: float, x2: float, u: float) -> tuple[float, float]:
    """x1' = x2, x2' = (u - k x1 - c x2) / m, the parameters by name (inv_m = 1/m)."""
    return x2, (u - p.k * x1 - p.c * x2) * p.inv_m


@jit
def advance(table: np.ndarray, x1: np.ndarray, x2: np.ndarray, u: np.ndarray,
            steps: np.ndarray, o1: np.ndarray, o2: np.ndarray) -> None:
    """One control period of every plant of ``table`` (:func:`.integrate.rk4_all`)."""
    rk4_all(rhs, table, x1, x2, u, steps, o1, o2)


class MassSpringDamper(Plant):
    """Linear mass-spring-damper with known mass m and uncertain k, c::

        x1' = x2
        x2' = -(k/m) x1 - (c/m) x2 + u/m

    h(x) = A x with A = [[0, 1], [-k/m, -c/m]], g = [0, 1/m], Φ(x) = [[0, 0],
    [-x1/m, -x2/m]]; ρ(x) = |∂s/∂x2| (ρ_k |x1| + ρ_c |x2|) / m.
    """

    model = "mass_spring_damper"
    description = "mass_spring_damper"
    rhs_kernel, advance_kernel = rhs, advance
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
        """h and g in scalar math (see :class:`Plant`, fast paths)."""
        return x2, (-self.k * x1 - self.c * x2) / self.m, 0.0, 1.0 / self.m

    def regressor(self, x: np.ndarray) -> np.ndarray:
        x1, x2 = float(x[0]), float(x[1])
        return np.array([[0.0, 0.0], [-x1 / self.m, -x2 / self.m]])

    def kernel_params(self) -> dict[str, float]:
        return {"k": self.k, "c": self.c, "inv_m": 1.0 / self.m}

    # ------------------------------------------------------------ batch forms
    @classmethod
    def batch_terms(cls, plants: Sequence[MassSpringDamper],
                    rho: Sequence[Mapping[str, float]], lam: np.ndarray
                    ) -> Callable[..., tuple[np.ndarray, ...]]:
        """(w, r, ρ) of N nominal plants for s = x2 + λ (x1 - x_ref): the scalar law's
        h, g = B and the regressor bound, element by element."""
        k = np.array([p.k for p in plants], dtype=float)
        c = np.array([p.c for p in plants], dtype=float)
        m = np.array([p.m for p in plants], dtype=float)
        bounds = [p._bounds_vector(b) for p, b in zip(plants, rho, strict=True)]
        r1, r2 = (np.array(col, dtype=float) for col in zip(*bounds, strict=True))

        def terms(x1: np.ndarray, x2: np.ndarray) -> tuple[np.ndarray, ...]:
            h2 = (-k * x1 - c * x2) / m
            return lam * x2 + h2, 1.0 / m, np.abs(-x1 / m) * r1 + np.abs(-x2 / m) * r2

        return terms

