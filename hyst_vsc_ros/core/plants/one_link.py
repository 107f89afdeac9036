"""The one-link robot of Section 5, eq. (11) (``plant.model: one_link``)."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ..kernels import jit
from .base import Plant, PlantError, PlantParam
from .integrate import rk4_all

__all__ = ["OneLinkRobot", "advance", "rhs"]


@jit
def rhs(p: Any, x1: float, x2: float, u: float) -> tuple[float, float]:
    """x' of eq. (11), the parameters by name."""
    return x2, -p.alpha1 * x2 + p.alpha2 * x2 * x2 * math.cos(x1) - p.alpha3 * math.sin(x1) + u


@jit
def advance(table: np.ndarray, x1: np.ndarray, x2: np.ndarray, u: np.ndarray,
            steps: np.ndarray, o1: np.ndarray, o2: np.ndarray) -> None:
    """One control period of every plant of ``table`` (:func:`.integrate.rk4_all`)."""
    rk4_all(rhs, table, x1, x2, u, steps, o1, o2)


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
    rhs_kernel, advance_kernel = rhs, advance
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
        """h and g of eq. (11) in scalar math (see :class:`Plant`, fast paths)."""
        return (x2, -self.alpha1 * x2 + self.alpha2 * x2 * x2 * math.cos(x1)
                - self.alpha3 * math.sin(x1), 0.0, 1.0)

    def regressor(self, x: np.ndarray) -> np.ndarray:
        x1, x2 = float(x[0]), float(x[1])
        return np.array([[0.0, 0.0, 0.0], [-x2, x2 * x2 * math.cos(x1), -math.sin(x1)]])

    def delta_bound(self, x: np.ndarray, ds_dx: np.ndarray,
                    rho: Mapping[str, float]) -> float:
        """ρ(x) = |∂s/∂x2| (ρ1|x2| + ρ2 x2²|cos x1| + ρ3|sin x1|) (closed form of eq. 11)."""
        r1, r2, r3 = self._bounds_vector(rho)
        x1, x2 = float(x[0]), float(x[1])
        return abs(float(ds_dx[1])) * (r1 * abs(x2) + r2 * x2 * x2 * abs(math.cos(x1))
                                       + r3 * abs(math.sin(x1)))

    # ------------------------------------------------------------ batch forms
    @classmethod
    def batch_terms(cls, plants: Sequence[OneLinkRobot], rho: Sequence[Mapping[str, float]],
                    lam: np.ndarray) -> Callable[..., tuple[np.ndarray, ...]]:
        """(w, r, ρ) of N nominal plants for s = x2 + λ (x1 - x_ref): the scalar law's
        h, g and :meth:`delta_bound`, element by element."""
        a1 = np.array([p.alpha1 for p in plants], dtype=float)
        a2 = np.array([p.alpha2 for p in plants], dtype=float)
        a3 = np.array([p.alpha3 for p in plants], dtype=float)
        bounds = [p._bounds_vector(b) for p, b in zip(plants, rho, strict=True)]
        r1, r2, r3 = (np.array(c, dtype=float) for c in zip(*bounds, strict=True))

        def terms(x1: np.ndarray, x2: np.ndarray) -> tuple[np.ndarray, ...]:
            cos1, sin1 = np.cos(x1), np.sin(x1)
            h2 = -a1 * x2 + a2 * x2 * x2 * cos1 - a3 * sin1
            rho_x = r1 * np.abs(x2) + r2 * x2 * x2 * np.abs(cos1) + r3 * np.abs(sin1)
            return lam * x2 + h2, np.ones_like(x1), rho_x

        return terms

