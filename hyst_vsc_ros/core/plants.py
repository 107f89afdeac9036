"""Plant models x' = h(x) + Δh(x) + g(x) u (eq. 1) and a fixed-step RK4 integrator.

A :class:`Plant` instance carries ONE parameter set: used with the nominal values it is
the controller's model (h, g of eq. 1); used with perturbed values it is the "true"
plant of a simulation.  The uncertainty Δh of eq. (1) is the difference of two
instances, and :meth:`Plant.delta_bound` is the bound ρ(x) of Assumption 2.2::

    |ds/dx (f_true(x, u) - f_nominal(x, u))| <= ρ(x)
    for every true parameter set with |p_true - p_nominal| <= rho[p].

Plants here are linear in their uncertain parameters p and have a known input map g
(Assumption 2.2 puts the uncertainty in h only)::

    h(x) = h0(x) + Φ(x) p,          Φ = :meth:`Plant.regressor`  (n × P)

so Δf = Φ(x) Δp does not depend on u and the supremum over the box is attained at a
vertex: ρ(x) = Σ_i rho_i |ds/dx Φ_i(x)|, which :meth:`Plant.delta_bound` returns (exact,
not only an upper bound).  An exogenous disturbance d(x) of eq. (1) is not modelled.

Integration: :func:`rk4_step` (classic 4th-order Runge-Kutta) and :func:`integrate_zoh`
(u held constant over one control period, fixed sub-step dt, the last sub-step
shortened to land on the period).  :func:`make_zoh` returns the same integrator in pure
scalar Python for the simulation loop (a 2-state plant with numpy arrays is dominated
by array overhead; scalar math is ~15-20x faster).
"""

from __future__ import annotations

import copy
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence

import numpy as np

__all__ = [
    "MassSpringDamper",
    "OneLinkRobot",
    "Plant",
    "PlantError",
    "integrate_zoh",
    "make_zoh",
    "rk4_step",
    "substeps",
]

#: Scalar right-hand side of a 2-state plant: (x1, x2, u) -> (x1', x2').
TwoStateRhs = Callable[[float, float, float], tuple[float, float]]


class PlantError(ValueError):
    """Invalid plant parameters or arguments."""


class Plant(ABC):
    """Abstract plant x' = f(x, u) = h(x) + g(x) u with this instance's parameters.

    Subclasses set the class attributes ``n``, ``state_names`` and ``param_names`` (the
    uncertain parameters, stored as float attributes of the same names), and implement
    :meth:`h`, :meth:`g` and :meth:`regressor`.  Known constants (not uncertain) are plain
    attributes and are carried over by :meth:`with_params` and :meth:`perturbed`.
    """

    n: int = 0
    state_names: tuple[str, ...] = ()
    param_names: tuple[str, ...] = ()

    # ------------------------------------------------------------ parameters
    def _set_params(self, values: Mapping[str, float]) -> None:
        for name in self.param_names:
            if name not in values:
                raise PlantError(f"{type(self).__name__}: missing parameter {name!r}")
        unknown = sorted(set(values) - set(self.param_names))
        if unknown:
            raise PlantError(f"{type(self).__name__}: unknown parameters {unknown}; "
                             f"expected {list(self.param_names)}")
        for name in self.param_names:
            value = float(values[name])
            if not math.isfinite(value):
                raise PlantError(f"{type(self).__name__}: {name} must be finite, got {value}")
            setattr(self, name, value)

    def params(self) -> dict[str, float]:
        """The uncertain parameters of this instance, ``{name: value}``."""
        return {name: float(getattr(self, name)) for name in self.param_names}

    def with_params(self, **p: float) -> Plant:
        """A copy with some parameters changed (known constants kept)."""
        new = copy.copy(self)
        new._set_params({**self.params(), **p})
        return new

    def relative_bounds(self, rel: float | Mapping[str, float]) -> dict[str, float]:
        """Absolute bounds ``{p: rel_p · |p|}`` from relative ones (a float or per parameter)."""
        rels = _rel_map(self.param_names, rel)
        return {k: rels[k] * abs(getattr(self, k)) for k in self.param_names}

    def perturbed(self, rng: np.random.Generator | int | None,
                  rel: float | Mapping[str, float]) -> Plant:
        """A "true" instance: each parameter uniform in [p̂ - rel·|p̂|, p̂ + rel·|p̂|].

        ``rng`` is a numpy Generator or a seed; ``rel`` a float or a mapping per
        parameter (missing keys: not perturbed).  Parameters are drawn in
        ``param_names`` order, one uniform each.
        """
        rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        bounds = self.relative_bounds(rel)
        values = {}
        for k in self.param_names:
            values[k] = getattr(self, k) + bounds[k] * rng.uniform(-1.0, 1.0)
        return self.with_params(**values)

    # ------------------------------------------------------------ dynamics
    @abstractmethod
    def h(self, x: np.ndarray) -> np.ndarray:
        """Drift h(x) of eq. (1) with this instance's parameters, shape (n,)."""

    @abstractmethod
    def g(self, x: np.ndarray) -> np.ndarray:
        """Input map g(x) of eq. (1), shape (n,) (known: no uncertain parameter)."""

    @abstractmethod
    def regressor(self, x: np.ndarray) -> np.ndarray:
        """Φ(x), shape (n, P): h(x) = h0(x) + Φ(x) p with p in ``param_names`` order."""

    def f(self, x: np.ndarray, u: float) -> np.ndarray:
        """x' = h(x) + g(x) u."""
        x = np.asarray(x, dtype=float)
        return self.h(x) + self.g(x) * float(u)

    def delta_bound(self, x: np.ndarray, ds_dx: np.ndarray,
                    rho: Mapping[str, float]) -> float:
        """ρ(x) of Assumption 2.2: sup of |ds/dx (f_true - f_nominal)| over the box.

        ``self`` is the nominal plant, ``rho[p]`` >= 0 the absolute bound of parameter p
        (missing keys: p is known exactly; unknown keys raise).  Because h is affine in
        the parameters and g is known, Δf(x, u) = Φ(x) Δp for every u and the supremum
        is Σ_p rho[p] |ds/dx · Φ_p(x)|.
        """
        bounds = np.array(self._bounds_vector(rho))
        phi = self.regressor(np.asarray(x, dtype=float))
        proj = np.asarray(ds_dx, dtype=float) @ phi
        return float(np.abs(proj) @ bounds)

    def _bounds_vector(self, rho: Mapping[str, float]) -> tuple[float, ...]:
        """Validated bounds in ``param_names`` order (pure Python: called every step)."""
        names = self.param_names
        if len(rho) and not rho.keys() <= set(names):
            unknown = sorted(set(rho) - set(names))
            raise PlantError(f"{type(self).__name__}: bounds for unknown parameters {unknown}")
        out = tuple(float(rho.get(k, 0.0)) for k in names)
        for k, b in zip(names, out, strict=True):
            if not 0.0 <= b < math.inf:
                raise PlantError(f"bound of {k} must be finite and >= 0, got {b}")
        return out

    # ------------------------------------------------------------ fast paths
    # A 2-state plant may define ``hg2(x1, x2) -> (h1, h2, g1, g2)``: h and g in scalar
    # math, the same floats as :meth:`h` and :meth:`g`; the control law then takes its
    # scalar path every step (``SlidingModeLaw.compute``).

    def two_state_rhs(self) -> TwoStateRhs | None:
        """Scalar (x1, x2, u) -> (x1', x2') for a 2-state plant, or None (use :meth:`f`).

        The closure binds the current parameter values: call it again after changing them.
        """
        return None

    def zoh_kernel(self, steps: Sequence[float]
                   ) -> Callable[[tuple[float, ...], float], tuple[float, ...]] | None:
        """Optional plant-specific ZOH integrator over the given RK4 sub-steps, or None.

        Must compute exactly the scheme of :func:`integrate_zoh`; used by :func:`make_zoh`.
        """
        return None

    def __repr__(self) -> str:
        inner = ", ".join(f"{k}={v:.6g}" for k, v in self.params().items())
        return f"{type(self).__name__}({inner})"


def _rel_map(names: Sequence[str], rel: float | Mapping[str, float]) -> dict[str, float]:
    if isinstance(rel, Mapping):
        unknown = sorted(set(rel) - set(names))
        if unknown:
            raise PlantError(f"relative bounds for unknown parameters {unknown}")
        out = {k: float(rel.get(k, 0.0)) for k in names}
    else:
        out = {k: float(rel) for k in names}
    for k, r in out.items():
        if not (math.isfinite(r) and r >= 0):
            raise PlantError(f"relative bound of {k} must be finite and >= 0, got {r}")
    return out


class OneLinkRobot(Plant):
    """The one-link robot of Section 5, eq. (11)::

        x1' = x2
        x2' = -α1 x2 + α2 x2² cos x1 - α3 sin x1 + u

    with α̂1 = 1/T, α̂2 = m a, α̂3 = m g a (:meth:`section5`).  In the form of eq. (1):
    h(x) = [x2, -α1 x2 + α2 x2² cos x1 - α3 sin x1], g = [0, 1], and Φ(x) = [[0, 0, 0],
    [-x2, x2² cos x1, -sin x1]], so for any surface (Assumption 2.2)::

        ρ(x) = |∂s/∂x2| (ρ1 |x2| + ρ2 x2² |cos x1| + ρ3 |sin x1|).
    """

    n = 2
    state_names = ("x1", "x2")
    param_names = ("alpha1", "alpha2", "alpha3")

    def __init__(self, alpha1: float, alpha2: float, alpha3: float) -> None:
        self._set_params({"alpha1": alpha1, "alpha2": alpha2, "alpha3": alpha3})

    @classmethod
    def section5(cls, T: float = 1.0, m: float = 1.0, a: float = 3.5,
                 g: float = 9.81) -> OneLinkRobot:
        """Nominal plant of Section 5: α̂ = (1/T, m a, m g a) = (1, 3.5, 34.335)."""
        if not T > 0:
            raise PlantError(f"motor time constant T must be > 0, got {T}")
        return cls(alpha1=1.0 / T, alpha2=m * a, alpha3=m * g * a)

    def h(self, x: np.ndarray) -> np.ndarray:
        return np.array(self.hg2(float(x[0]), float(x[1]))[:2])

    def g(self, x: np.ndarray) -> np.ndarray:
        return np.array([0.0, 1.0])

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


class MassSpringDamper(Plant):
    """Linear mass-spring-damper with known mass m and uncertain k, c::

        x1' = x2
        x2' = -(k/m) x1 - (c/m) x2 + u/m

    h(x) = A x with A = [[0, 1], [-k/m, -c/m]], g = [0, 1/m], Φ(x) = [[0, 0],
    [-x1/m, -x2/m]]; ρ(x) = |∂s/∂x2| (ρ_k |x1| + ρ_c |x2|) / m.
    """

    n = 2
    state_names = ("position", "velocity")
    param_names = ("k", "c")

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

    def h(self, x: np.ndarray) -> np.ndarray:
        return np.array(self.hg2(float(x[0]), float(x[1]))[:2])

    def g(self, x: np.ndarray) -> np.ndarray:
        return self.B()

    def hg2(self, x1: float, x2: float) -> tuple[float, float, float, float]:
        """h and g in scalar math (see :class:`Plant`, fast paths)."""
        return x2, (-self.k * x1 - self.c * x2) / self.m, 0.0, 1.0 / self.m

    def regressor(self, x: np.ndarray) -> np.ndarray:
        x1, x2 = float(x[0]), float(x[1])
        return np.array([[0.0, 0.0], [-x1 / self.m, -x2 / self.m]])

    def two_state_rhs(self) -> TwoStateRhs:
        k, c, inv_m = self.k, self.c, 1.0 / self.m

        def rhs(x1: float, x2: float, u: float) -> tuple[float, float]:
            return x2, (u - k * x1 - c * x2) * inv_m

        return rhs


# ---------------------------------------------------------------- integration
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
