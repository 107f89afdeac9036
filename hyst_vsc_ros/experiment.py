"""Every configurable quantity, and how it becomes a core object (ROS-free).

This module is the one place a parameter flows through from a YAML file (or a ROS
parameter) to the equation that uses it:

    config/*.yaml ──► io.yaml_config.load_params_file ──► flat {name: value} per node
        ──► the builders below (hysteresis_nominal, uncertainty_box, make_law, ...)
        ──► core objects (HysteresisParams, UncertaintyBox, SlidingModeLaw, Plant)

The ROS nodes declare their parameters from :data:`SPECS` (description, range, whether
it may change while running) and call the same builders, so a ROS run and an offline
run of the same file are built identically.

Truth.  The plant and the actuator draw their TRUE parameters at start-up from the
same boxes the controller is given (``rho.*``), with ``seed`` (``-1``: truth = nominal).
The actuator uses the stream ``default_rng([seed, 1])``, the plant ``[seed, 2]``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from .core.hysteresis import PARAM_NAMES, ExtendedHysteresis, HysteresisParams
from .core.laws import LAWS, LawContext, SlidingSurface
from .core.uncertainty import OFFSET_KEYS, SLOPE_KEYS, UncertaintyBox
from .params_spec import (
    DYNAMIC,
    NODE_PARAMS,
    SPECS,
    ParamSpec,
    defaults,
    format_bound,
    number_from_text,
)

__all__ = [
    "ConfigError",
    "ParamSpec",
    "SPECS",
    "NODE_PARAMS",
    "DYNAMIC",
    "defaults",
    "hysteresis_nominal",
    "uncertainty_box",
    "true_hysteresis",
    "make_actuator",
    "plant_class",
    "plant_nominal",
    "plant_bounds",
    "true_plant",
    "make_law",
    "as_config_error",
    "check",
    "checked_value",
    "initial_state",
]


class ConfigError(ValueError):
    """A parameter value, or a combination of them, is invalid; says which condition."""


def checked_value(p: Mapping[str, Any], name: str) -> Any:
    """``p[name]`` (or its default) checked against its spec: type, choices, range."""
    spec = SPECS[name]
    value = p.get(name, spec.default)
    if spec.kind is float:
        if isinstance(value, str) and number_from_text(value) is not None:
            value = number_from_text(value)  # "1e-3": a number YAML 1.1 read as a string
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{name} must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{name} must be finite, got {value}")
    elif spec.kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{name} must be an integer, got {value!r}")
    elif spec.kind is bool and not isinstance(value, bool):
        raise ConfigError(f"{name} must be true or false, got {value!r}")
    elif spec.kind is str and not isinstance(value, str):
        raise ConfigError(f"{name} must be a string, got {value!r}")
    if spec.choices and value not in spec.choices:
        raise ConfigError(f"{name} must be one of {', '.join(spec.choices)}; got {value!r}")
    if spec.lo is not None and value < spec.lo:
        raise ConfigError(f"{name} must be >= {format_bound(spec.lo)}, got {value}")
    if spec.hi is not None and value > spec.hi:
        raise ConfigError(f"{name} must be <= {format_bound(spec.hi)}, got {value}")
    return value


def as_config_error(fn: Callable[..., Any], *args: Any) -> Any:
    """``fn(*args)`` with a ``ValueError`` of a core constructor turned into ConfigError."""
    try:
        return fn(*args)
    except ConfigError:
        raise
    except ValueError as err:
        raise ConfigError(str(err)) from None


# ---------------------------------------------------------------- hysteresis
def hysteresis_nominal(p: Mapping[str, Any]) -> HysteresisParams:
    """Nominal hysteresis from ``hysteresis.*`` (validated geometry)."""
    return as_config_error(HysteresisParams.from_mapping,
                 {n: checked_value(p, f"hysteresis.{n}") for n in PARAM_NAMES})


def uncertainty_box(p: Mapping[str, Any]) -> UncertaintyBox:
    """Assumption 2.1 box from ``hysteresis.*`` and ``rho.m_*``, ``rho.c_*``."""
    nominal = hysteresis_nominal(p)
    return as_config_error(UncertaintyBox, nominal,
                 {j: checked_value(p, f"rho.m_{j}") for j in SLOPE_KEYS},
                 {j: checked_value(p, f"rho.c_{j}") for j in OFFSET_KEYS})


def true_hysteresis(p: Mapping[str, Any]) -> HysteresisParams:
    """The actuator's TRUE parameters: nominal if seed = -1, else drawn from the box."""
    box = uncertainty_box(p)
    seed = checked_value(p, "seed")
    if seed < 0:
        return box.nominal
    return box.sample(1, np.random.default_rng([seed, 1]))[0]


def make_actuator(p: Mapping[str, Any], params: HysteresisParams | None = None
                  ) -> ExtendedHysteresis:
    """The true actuator at its initial state (``initial.v``, ``initial.u_mode``)."""
    params = true_hysteresis(p) if params is None else params
    v0 = checked_value(p, "initial.v")
    mode = checked_value(p, "initial.u_mode")
    u0 = {"lower": params.lower(v0), "upper": params.upper(v0), "mid": None}[mode]
    return ExtendedHysteresis(params, v0, u0)


# ---------------------------------------------------------------- plant
def plant_class(p: Mapping[str, Any]) -> type:
    """The registered class of ``plant.model`` (:data:`~hyst_vsc_ros.core.plants.PLANTS`)."""
    from .core.plants import PLANTS

    return PLANTS[checked_value(p, "plant.model")]


def plant_nominal(p: Mapping[str, Any]):
    """Nominal plant of ``plant.model`` with ``plant.*`` parameters."""
    cls = plant_class(p)
    names = _plant_param_names(cls)
    return as_config_error(lambda: cls(**{n: checked_value(p, f"plant.{n}") for n in names}))


def _plant_param_names(cls: type) -> tuple[str, ...]:
    names = tuple(cls.param_names)
    unknown = [n for n in names if f"plant.{n}" not in SPECS]
    if unknown:
        raise ConfigError(f"plant model {cls.__name__} needs parameters {unknown} that have "
                          f"no spec")
    return names


def plant_bounds(p: Mapping[str, Any]) -> dict[str, float]:
    """Absolute plant-parameter bounds ``rho.<name>`` (Assumption 2.2)."""
    return {n: checked_value(p, f"rho.{n}") for n in _plant_param_names(plant_class(p))}


def true_plant(p: Mapping[str, Any]):
    """The TRUE plant: nominal if seed = -1, else each parameter uniform in ±rho."""
    nominal = plant_nominal(p)
    seed = checked_value(p, "seed")
    if seed < 0:
        return nominal
    rng = np.random.default_rng([seed, 2])
    bounds = plant_bounds(p)
    values = {n: v + rng.uniform(-bounds[n], bounds[n]) for n, v in nominal.params().items()}
    return nominal.with_params(**values)


def initial_state(p: Mapping[str, Any]) -> np.ndarray:
    return np.array([checked_value(p, "initial.x1"), checked_value(p, "initial.x2")])


# ---------------------------------------------------------------- law
def make_law(p: Mapping[str, Any]):
    """The controller's law from its parameters (nominal models + bounds only), by the
    builder registered for ``law`` (:data:`~hyst_vsc_ros.core.laws.LAWS`)."""
    kind = LAWS[checked_value(p, "law")]
    surface = as_config_error(SlidingSurface, checked_value(p, "lambda"), checked_value(p, "x_ref"))
    ctx = LawContext(plant=plant_nominal(p), rho_plant=plant_bounds(p), surface=surface,
                     box=lambda: uncertainty_box(p), value=lambda name: checked_value(p, name))
    return as_config_error(kind.build, ctx)


def check(p: Mapping[str, Any], node: str) -> Any:
    """Validate a node's whole parameter set; raise :class:`ConfigError` saying why.

    Returns
    -------
    object
        What the check built: the true actuator, the true plant or the controller's law
        (``None`` for a node without one), so that a caller need not build it again.
    """
    for name in NODE_PARAMS[node]:
        checked_value(p, name)
    if node == "actuator":
        return make_actuator(p)
    if node == "plant":
        return true_plant(p)
    if node == "controller":
        return make_law(p)
    return None
