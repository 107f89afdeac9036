"""The one-link robot of Section 5, eq. (11) (``plant.model: one_link``)."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from .base import Plant, PlantError, PlantParam, TwoStateRhs

__all__ = ["OneLinkRobot"]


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

    def two_state_rhs(self) -> TwoStateRhs:
        a1, a2, a3 = self.alpha1, self.alpha2, self.alpha3
        cos, sin = math.cos, math.sin

        def rhs(x1: float, x2: float, u: float) -> tuple[float, float]:
            return x2, -a1 * x2 + a2 * x2 * x2 * cos(x1) - a3 * sin(x1) + u

        return rhs

    def zoh_kernel(self, steps: Sequence[float]
                   ) -> Callable[[tuple[float, ...], float], tuple[float, float]]:
        """RK4 over ``steps`` with eq. (11) written inline (no calls per stage: ~20 % faster)."""
        a1, a2, a3 = self.alpha1, self.alpha2, self.alpha3
        cos, sin = math.cos, math.sin
        plan = tuple((h, 0.5 * h, h / 6.0) for h in steps)

        def advance(x: tuple[float, ...], u: float) -> tuple[float, float]:
            x1, x2 = x[0], x[1]
            for h, hh, h6 in plan:
                b1 = -a1 * x2 + a2 * x2 * x2 * cos(x1) - a3 * sin(x1) + u
                y1, y2 = x1 + hh * x2, x2 + hh * b1
                b2 = -a1 * y2 + a2 * y2 * y2 * cos(y1) - a3 * sin(y1) + u
                z1, z2 = x1 + hh * y2, x2 + hh * b2
                b3 = -a1 * z2 + a2 * z2 * z2 * cos(z1) - a3 * sin(z1) + u
                w1, w2 = x1 + h * z2, x2 + h * b3
                b4 = -a1 * w2 + a2 * w2 * w2 * cos(w1) - a3 * sin(w1) + u
                x1 += h6 * (x2 + 2.0 * y2 + 2.0 * z2 + w2)
                x2 += h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
            return x1, x2

        return advance

    # ------------------------------------------------------------ batch forms
    @classmethod
    def batch_zoh(cls, plants: Sequence[OneLinkRobot], steps: Sequence[float]
                  ) -> Callable[..., tuple[np.ndarray, np.ndarray]]:
        """:meth:`zoh_kernel` for N plants at once, element by element (the
        compiled :func:`~hyst_vsc_ros.core.batch_kernels.rk4_one_link`)."""
        a1 = np.array([p.alpha1 for p in plants], dtype=float)
        a2 = np.array([p.alpha2 for p in plants], dtype=float)
        a3 = np.array([p.alpha3 for p in plants], dtype=float)
        plan_arr = np.array([(h, 0.5 * h, h / 6.0) for h in steps], dtype=float)
        from ..batch_kernels import rk4_one_link

        def advance(x1: np.ndarray, x2: np.ndarray, u: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
            o1, o2 = np.empty_like(x1), np.empty_like(x2)
            rk4_one_link(a1, a2, a3, plan_arr, x1, x2, u, o1, o2)
            return o1, o2

        return advance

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

