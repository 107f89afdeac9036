"""The one-link robot of Section 5, eq. (11) (``plant.model: one_link``)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .. import closed_loop as _loop
from ..kernels import jit
from .base import Plant, PlantError, PlantParam
from .integrate import rk4_all

__all__ = ["OneLinkRobot", "advance", "hg", "loop", "rho", "rhs"]


@jit
def rhs(p: Any, x1: float, x2: float, u: float) -> tuple[float, float]:
    """x' of eq. (11), the parameters by name."""
    return x2, -p.alpha1 * x2 + p.alpha2 * x2 * x2 * math.cos(x1) - p.alpha3 * math.sin(x1) + u


@jit
def advance(table: np.ndarray, x1: np.ndarray, x2: np.ndarray, u: np.ndarray,
            steps: np.ndarray, o1: np.ndarray, o2: np.ndarray) -> None:
    """One control period of every plant of ``table`` (:func:`.integrate.rk4_all`)."""
    rk4_all(rhs, table, x1, x2, u, steps, o1, o2)


@jit
def hg(p: Any, x1: float, x2: float) -> tuple[float, float, float, float]:
    """h and g of eq. (11)."""
    return (x2, -p.alpha1 * x2 + p.alpha2 * x2 * x2 * math.cos(x1) - p.alpha3 * math.sin(x1),
            0.0, 1.0)


@jit
def rho(p: Any, b: Any, x1: float, x2: float, ds1: float, ds2: float) -> float:
    """ρ(x) = |∂s/∂x2| (ρ1|x2| + ρ2 x2²|cos x1| + ρ3|sin x1|) (closed form of eq. 11)."""
    return abs(ds2) * (b[0] * abs(x2) + b[1] * x2 * x2 * abs(math.cos(x1))
                       + b[2] * abs(math.sin(x1)))


@jit
def loop(setup: Any, state: Any, rec: Any, k0: int, k1: int) -> None:
    """The whole-run closed loop of this model (:func:`~..closed_loop.run_loop`)."""
    _loop.run_loop(rhs, hg, rho, setup, state, rec, k0, k1)


class OneLinkRobot(Plant):
    """The one-link robot of Section 5, eq. (11)::

        x1' = x2
        x2' = -α1 x2 + α2 x2² cos x1 - α3 sin x1 + u

    with α̂1 = 1/T, α̂2 = m a, α̂3 = m g a (:meth:`section5`).  In the form of eq. (1):
    h(x) = [x2, -α1 x2 + α2 x2² cos x1 - α3 sin x1], g = [0, 1], and Φ(x) = [[0, 0, 0],
    [-x2, x2² cos x1, -sin x1]], so for any surface (Assumption 2.2)::

        ρ(x) = |∂s/∂x2| (ρ1 |x2| + ρ2 x2² |cos x1| + ρ3 |sin x1|).
    """

    model = "one_link"
    description = "one_link (eq. 11)"
    rhs_kernel, advance_kernel, loop_kernel = rhs, advance, loop
    hg_kernel, rho_kernel = hg, rho
    state_names = ("x1", "x2")
    parameters = (
        PlantParam("alpha1", 1.0, "one_link, eq. 11: α̂ = (1/T, m a, m g a)"),
        PlantParam("alpha2", 3.5, "one_link, eq. 11: α̂ = (1/T, m a, m g a)"),
        PlantParam("alpha3", 34.335, "one_link, eq. 11: α̂ = (1/T, m a, m g a)"),
    )

    def __init__(self, alpha1: float, alpha2: float, alpha3: float) -> None:
        self._set_params({"alpha1": alpha1, "alpha2": alpha2, "alpha3": alpha3})

    @classmethod
    def section5(cls, T: float = 1.0, m: float = 1.0, a: float = 3.5,
                 g: float = 9.81) -> OneLinkRobot:
        """Nominal plant of Section 5: α̂ = (1/T, m a, m g a) = (1, 3.5, 34.335)."""
        if not T > 0:
            raise PlantError(f"motor time constant T must be > 0, got {T}")
        return cls(alpha1=1.0 / T, alpha2=m * a, alpha3=m * g * a)

    def hg2(self, x1: float, x2: float) -> tuple[float, float, float, float]:
        """h and g of eq. (11) in scalar math (the kernel :func:`hg`)."""
        return hg.py_func(self, x1, x2)

    def regressor(self, x: np.ndarray) -> np.ndarray:
        x1, x2 = float(x[0]), float(x[1])
        return np.array([[0.0, 0.0, 0.0], [-x2, x2 * x2 * math.cos(x1), -math.sin(x1)]])
