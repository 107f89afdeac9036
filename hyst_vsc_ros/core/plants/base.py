"""The plant interface of eq. (1) and the registry every plant model joins by name.

A :class:`Plant` instance carries ONE parameter set: with the nominal values it is the
controller's model (h, g of eq. 1); with perturbed values the "true" plant of a
simulation.  The uncertainty Δh is the difference of two instances, and
:meth:`Plant.delta_bound` is the bound ρ(x) of Assumption 2.2::

    |ds/dx (f_true(x, u) - f_nominal(x, u))| <= ρ(x)   for |p_true - p_nominal| <= rho[p]

Plants are linear in their uncertain parameters p with a known input map g, so
h(x) = h0(x) + Φ(x) p (Φ = :meth:`Plant.regressor`) and the supremum is attained at a
vertex: ρ(x) = Σ_i rho_i |ds/dx Φ_i(x)| (exact).  A model is declared once, in one
class: ``model`` (its registry name, the value of ``plant.model``), ``parameters``
(:class:`PlantParam`: name, nominal default, meaning, default relative bound),
``hg2`` (h and g of a 2-state plant in scalar math: the right-hand side),
``regressor`` and, optionally, a closed-form ``delta_bound``.  :data:`PLANTS` maps
names to classes; the parameter table, the builders, the simulators and the nodes
read it, so a new model needs no edit anywhere else.
"""

from __future__ import annotations

import copy
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any, ClassVar

import numpy as np

__all__ = ["PLANTS", "Plant", "PlantError", "PlantParam", "TwoStateRhs", "plant_class"]

#: Scalar right-hand side of a 2-state plant: (x1, x2, u) -> (x1', x2').
TwoStateRhs = Callable[[float, float, float], tuple[float, float]]


class PlantError(ValueError):
    """Invalid plant parameters or arguments."""


@dataclass(frozen=True)
class PlantParam:
    """One uncertain plant parameter: its name (``plant.<name>``, ``rho.<name>``), its
    nominal default, what it means (with its unit) and the default bound ``rho.<name>``
    as a fraction of |default|."""

    name: str
    default: float
    meaning: str
    rel_bound: float = 0.25


#: Every plant model by its ``model`` name, in the order declared.
PLANTS: dict[str, type[Plant]] = {}


def plant_class(model: str) -> type[Plant]:
    """The registered class of ``plant.model`` = ``model``."""
    try:
        return PLANTS[model]
    except KeyError:
        raise PlantError(f"unknown plant model {model!r}; known: {', '.join(PLANTS)}") from None


class Plant(ABC):
    """Abstract plant x' = f(x, u) = h(x) + g(x) u with this instance's parameters.

    A model class sets ``model``, ``state_names`` and ``parameters`` (the uncertain
    parameters, stored as float attributes of the same names; ``param_names`` and ``n``
    follow) and implements :meth:`regressor` and, for 2 states, :meth:`hg2` (from which
    :meth:`h`, :meth:`g` and :meth:`two_state_rhs` follow) or :meth:`h` and :meth:`g`.
    Known constants (not uncertain) are plain attributes, carried over by
    :meth:`with_params` and :meth:`perturbed`.  Declaring the class registers it.
    """

    model: ClassVar[str] = ""
    description: ClassVar[str] = ""
    parameters: ClassVar[tuple[PlantParam, ...]] = ()
    n: int = 0
    state_names: tuple[str, ...] = ()
    param_names: tuple[str, ...] = ()

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "parameters" in cls.__dict__:
            cls.param_names = tuple(p.name for p in cls.parameters)
        if "state_names" in cls.__dict__:
            cls.n = len(cls.state_names)
        if not cls.__dict__.get("model"):
            return
        if cls.model in PLANTS and PLANTS[cls.model].__qualname__ != cls.__qualname__:
            raise TypeError(f"plant model {cls.model!r} is declared twice")
        for other in PLANTS.values():
            mine = {p.name: p.default for p in cls.parameters}
            for p in other.parameters:
                if p.name in mine and mine[p.name] != p.default:
                    raise TypeError(f"plant parameter {p.name!r} of {cls.model!r} has "
                                    f"another default in {other.model!r}: rename it")
        PLANTS[cls.model] = cls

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
    # A 2-state model defines ``hg2(x1, x2) -> (h1, h2, g1, g2)``: h and g in scalar
    # math (its right-hand side); h, g and two_state_rhs then follow, and the control
    # laws take their scalar path every step.  Other models override h and g.

    def h(self, x: np.ndarray) -> np.ndarray:
        """Drift h(x) of eq. (1) with this instance's parameters, shape (n,)."""
        return np.array(self.hg2(float(x[0]), float(x[1]))[:2])  # type: ignore[attr-defined]

    def g(self, x: np.ndarray) -> np.ndarray:
        """Input map g(x) of eq. (1), shape (n,) (known: no uncertain parameter)."""
        return np.array(self.hg2(float(x[0]), float(x[1]))[2:])  # type: ignore[attr-defined]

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
        kernel = type(self).rho_kernel
        if kernel is not None:  # the model's closed form
            return kernel.py_func(self, self._bounds_vector(rho), float(x[0]), float(x[1]),
                                  float(ds_dx[0]), float(ds_dx[1]))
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

    # ------------------------------------------------------------ kernels
    #: The model's compiled right-hand side ``rhs(p, x1, x2, u) -> (x1', x2')`` on its
    #: parameters by name (a row of :meth:`kernel_table`), or None.
    rhs_kernel: ClassVar[Any] = None
    #: Its compiled ``advance(table, x1, x2, u, steps, o1, o2)``: one control period of
    #: every plant of ``table`` (:func:`~.integrate.rk4_all` of ``rhs_kernel``), or None.
    advance_kernel: ClassVar[Any] = None
    #: ``hg(p, x1, x2) -> (h1, h2, g1, g2)``, h and g of eq. (1) (what :meth:`hg2` gives).
    hg_kernel: ClassVar[Any] = None
    #: ``rho(p, b, x1, x2, ds1, ds2)``: :meth:`delta_bound` in closed form, ``b`` the
    #: bounds in ``param_names`` order.
    rho_kernel: ClassVar[Any] = None
    #: The whole-run closed loop of this model (:func:`~..closed_loop.run_loop` of its
    #: three kernels), or None: then the simulators run it in Python.
    loop_kernel: ClassVar[Any] = None

    def kernel_params(self) -> dict[str, float]:
        """The values ``rhs_kernel`` reads by name: the parameters (and known constants)."""
        return self.params()

    @classmethod
    def kernel_table(cls, plants: Sequence[Plant]) -> np.ndarray:
        """A record array (N,) of the :meth:`kernel_params` of each plant."""
        rows = [p.kernel_params() for p in plants]
        dtype = np.dtype([(name, np.float64) for name in rows[0]])
        return np.array([tuple(row.values()) for row in rows], dtype=dtype)

    def two_state_rhs(self) -> TwoStateRhs | None:
        """Scalar (x1, x2, u) -> (x1', x2') for a 2-state plant, or None (use :meth:`f`).

        The Python form of ``rhs_kernel`` if the model has one, else h + g u from
        :meth:`hg2`.  The closure binds the current parameter values: call it again
        after changing them.
        """
        if type(self).rhs_kernel is not None:
            return _KernelRhs(self)
        hg2 = getattr(self, "hg2", None)
        if self.n != 2 or hg2 is None:
            return None

        def rhs(x1: float, x2: float, u: float) -> tuple[float, float]:
            h1, h2, g1, g2 = hg2(x1, x2)
            return h1 + g1 * u, h2 + g2 * u

        return rhs

    def zoh_kernel(self, steps: Sequence[float]
                   ) -> Callable[[tuple[float, ...], float], tuple[float, ...]] | None:
        """``advance(x, u)`` over the given RK4 sub-steps by the model's compiled
        ``advance_kernel`` (:func:`~.integrate.make_zoh` uses it), or None."""
        if type(self).advance_kernel is None:
            return None
        rhs, plan = _KernelRhs(self), np.array([(h, 0.5 * h, h / 6.0) for h in steps])
        return lambda x, u: rhs.advance(x[0], x[1], u, plan)

    def __repr__(self) -> str:
        inner = ", ".join(f"{k}={v:.6g}" for k, v in self.params().items())
        return f"{type(self).__name__}({inner})"


class _KernelRhs:
    """A plant's ``rhs_kernel`` with its current parameters: called, its Python form;
    :meth:`advance`, the compiled RK4 (ZOH) of the model's ``advance_kernel``."""

    def __init__(self, plant: Plant) -> None:
        values = plant.kernel_params()
        self._rhs, self._p = type(plant).rhs_kernel.py_func, SimpleNamespace(**values)
        self._advance, self._table = type(plant).advance_kernel, plant.kernel_table([plant])
        self._io = tuple(np.zeros(1) for _ in range(5))

    def __call__(self, x1: float, x2: float, u: float) -> tuple[float, float]:
        return self._rhs(self._p, x1, x2, u)

    def advance(self, x1: float, x2: float, u: float, plan: Any) -> tuple[float, float]:
        """The state after the sub-steps ``plan`` (rows h, h/2, h/6) with u held."""
        a, b, c, o1, o2 = self._io
        a[0], b[0], c[0] = x1, x2, u
        self._advance(self._table, a, b, c, plan, o1, o2)
        return float(o1[0]), float(o2[0])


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
