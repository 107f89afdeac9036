"""Fixed-step integration of a plant with its input held (zero-order hold), RK4.

:func:`rk4_step` is the classic 4th-order Runge-Kutta step; :func:`integrate_zoh` holds u
over one control period in sub-steps of dt (the last one shortened to land on the
period, :func:`substeps`).  :func:`make_zoh` returns the same integrator in scalar
Python for the simulation loop (a 2-state plant on numpy arrays is dominated by array
overhead; scalar math is ~15-20x faster), :func:`rk4_two_state` its 2-state form.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from .base import Plant, PlantError, TwoStateRhs

__all__ = ["integrate_zoh", "make_zoh", "rk4_step", "rk4_two_state", "substeps"]


def rk4_step(f: Callable[[np.ndarray, float], np.ndarray], x: np.ndarray, u: float,
             dt: float) -> np.ndarray:
    """One classic Runge-Kutta step of x' = f(x, u) with u constant; local error O(dt⁵)."""
    x = np.asarray(x, dtype=float)
    k1 = f(x, u)
    k2 = f(x + 0.5 * dt * k1, u)
    k3 = f(x + 0.5 * dt * k2, u)
    k4 = f(x + dt * k3, u)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def substeps(period: float, dt: float) -> list[float]:
    """Sub-step sizes covering ``period``: full steps of ``dt``, the last one shortened.

    The count is ceil(period/dt) with a relative tolerance of 1e-9, so a period that is
    a multiple of dt up to rounding does not get a spurious tiny last step; the sizes
    sum to ``period`` up to rounding.
    """
    period, dt = float(period), float(dt)
    if not (math.isfinite(period) and period > 0):
        raise PlantError(f"period must be finite and > 0, got {period}")
    if not (math.isfinite(dt) and dt > 0):
        raise PlantError(f"dt must be finite and > 0, got {dt}")
    count = max(1, math.ceil(period / dt * (1.0 - 1e-9)))
    return [dt] * (count - 1) + [period - (count - 1) * dt]


def integrate_zoh(plant: Plant, x: np.ndarray, u: float, period: float,
                  dt: float) -> np.ndarray:
    """State after one control period with u held (zero-order hold), fixed-step RK4.

    Reference implementation on :meth:`Plant.f` (numpy); :func:`make_zoh` is the fast
    equivalent used by the simulator.
    """
    x = np.asarray(x, dtype=float).copy()
    for h in substeps(period, dt):
        x = rk4_step(plant.f, x, u, h)
    return x


def make_zoh(plant: Plant, period: float, dt: float
             ) -> Callable[[tuple[float, ...], float], tuple[float, ...]]:
    """Fast ZOH integrator ``advance(x, u) -> x_next`` over one period (tuples of floats).

    Same scheme as :func:`integrate_zoh`; uses :meth:`Plant.zoh_kernel` if the plant has
    one, else :meth:`Plant.two_state_rhs` for 2-state plants (scalar math, no arrays), else
    :meth:`Plant.f`.  Parameters are
    bound when called: build a new one if the plant's parameters change.
    """
    steps = substeps(period, dt)
    kernel = plant.zoh_kernel(steps)
    if kernel is not None:
        return kernel
    rhs = plant.two_state_rhs() if plant.n == 2 else None
    if rhs is None:
        f = plant.f

        def advance_generic(x: tuple[float, ...], u: float) -> tuple[float, ...]:
            y = np.array(x, dtype=float)
            for h in steps:
                y = rk4_step(f, y, u, h)
            return tuple(float(v) for v in y)

        return advance_generic

    def advance2(x: tuple[float, ...], u: float) -> tuple[float, float]:
        return rk4_two_state(rhs, x[0], x[1], u, steps)

    return advance2


def rk4_two_state(rhs: TwoStateRhs, x1: float, x2: float, u: float,
                  steps: Sequence[float]) -> tuple[float, float]:
    """Classic RK4 of a 2-state plant over the sub-steps ``steps`` with u held (scalar math).

    The fast path shared by the simulator (:func:`make_zoh`) and the plant node.
    """
    for h in steps:
        hh = 0.5 * h
        a1, b1 = rhs(x1, x2, u)
        a2, b2 = rhs(x1 + hh * a1, x2 + hh * b1, u)
        a3, b3 = rhs(x1 + hh * a2, x2 + hh * b2, u)
        a4, b4 = rhs(x1 + h * a3, x2 + h * b3, u)
        h6 = h / 6.0
        x1 += h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        x2 += h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
    return x1, x2
