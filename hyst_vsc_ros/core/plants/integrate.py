"""Fixed-step integration of a plant with its input held (zero-order hold), RK4.

:func:`rk4` is the one RK4 (ZOH) period of a 2-state plant, in scalar Python that numba
compiles: a model's compiled right-hand side ``rhs(p, x1, x2, u)`` runs through it for
one plant or N (:func:`rk4_all`, inlined into the model's own ``advance`` kernel, see
:class:`~.base.Plant`); its Python form is :func:`rk4_two_state`.  :func:`rk4_step` and
:func:`integrate_zoh` are the n-state reference on numpy arrays; :func:`make_zoh` gives
the fastest of these integrators for a plant, with the same numbers.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..kernels import jit
from .base import Plant, PlantError, TwoStateRhs

__all__ = ["integrate_zoh", "make_zoh", "plan", "rk4", "rk4_all", "rk4_step", "rk4_two_state",
           "substeps"]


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


def plan(steps: Sequence[float]) -> np.ndarray:
    """The sub-steps as :func:`rk4` reads them: rows (h, h/2, h/6)."""
    return np.array([(h, 0.5 * h, h / 6.0) for h in steps], dtype=float).reshape(-1, 3)


@jit(inline=True)
def rk4(rhs: Any, p: Any, x1: float, x2: float, u: float, steps: Any) -> tuple[float, float]:
    """Classic RK4 of x' = rhs(p, x, u) over the sub-steps (rows (h, h/2, h/6) of
    :func:`plan`) with u held: one control period of the zero-order hold."""
    for j in range(len(steps)):
        h, hh, h6 = steps[j][0], steps[j][1], steps[j][2]
        a1, b1 = rhs(p, x1, x2, u)
        a2, b2 = rhs(p, x1 + hh * a1, x2 + hh * b1, u)
        a3, b3 = rhs(p, x1 + hh * a2, x2 + hh * b2, u)
        a4, b4 = rhs(p, x1 + h * a3, x2 + h * b3, u)
        x1 = x1 + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        x2 = x2 + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
    return x1, x2


@jit(inline=True)
def rk4_all(rhs: Any, table: np.ndarray, x1: np.ndarray, x2: np.ndarray, u: np.ndarray,
            steps: np.ndarray, o1: np.ndarray, o2: np.ndarray) -> None:
    """:func:`rk4` of plant ``table[i]`` from (x1[i], x2[i]) with u[i], into o1, o2."""
    for i in range(x1.shape[0]):
        o1[i], o2[i] = rk4(rhs, table[i], x1[i], x2[i], u[i], steps)


def _call(rhs: TwoStateRhs, x1: float, x2: float, u: float) -> tuple[float, float]:
    return rhs(x1, x2, u)


def rk4_two_state(rhs: TwoStateRhs, x1: float, x2: float, u: float,
                  steps: Sequence[float]) -> tuple[float, float]:
    """:func:`rk4` of a scalar ``rhs(x1, x2, u)`` over the sub-steps ``steps``: compiled
    for a model's :meth:`Plant.two_state_rhs` with a kernel, else in Python."""
    rows = [(h, 0.5 * h, h / 6.0) for h in steps]
    compiled = getattr(rhs, "advance", None)
    if compiled is not None:
        return compiled(x1, x2, u, np.array(rows, dtype=float).reshape(-1, 3))
    return rk4.py_func(_call, rhs, x1, x2, u, rows)


def make_zoh(plant: Plant, period: float, dt: float
             ) -> Callable[[tuple[float, ...], float], tuple[float, ...]]:
    """Fast ZOH integrator ``advance(x, u) -> x_next`` over one period (tuples of floats).

    Same scheme as :func:`integrate_zoh`: :meth:`Plant.zoh_kernel` if the plant has one
    (a model's compiled ``advance``), else :func:`rk4_two_state` on
    :meth:`Plant.two_state_rhs`, else :meth:`Plant.f`.  Parameters are bound when
    called: build a new one if the plant's parameters change.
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
