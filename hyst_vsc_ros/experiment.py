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
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .core.hysteresis import PARAM_NAMES, ExtendedHysteresis, HysteresisParams
from .core.laws import SlidingModeLaw, SlidingSurface, ThetaRule
from .core.uncertainty import OFFSET_KEYS, SLOPE_KEYS, UncertaintyBox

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
    "check",
    "update_law",
    "initial_state",
]


class ConfigError(ValueError):
    """A parameter value, or a combination of them, is invalid; says which condition."""


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: ROS name, default (fixes the type), meaning, range, liveness."""

    name: str
    default: Any
    description: str
    lo: float | None = None
    hi: float | None = None
    dynamic: bool = False
    choices: tuple[str, ...] = ()

    @property
    def kind(self) -> type:
        return type(self.default)


_BIG = 1e6
_S5 = HysteresisParams.section5()
_PLANT_DEFAULTS = {"alpha1": 1.0, "alpha2": 3.5, "alpha3": 34.335, "k": 4.0, "c": 0.5}


def _specs() -> list[ParamSpec]:
    out: list[ParamSpec] = []
    # nominal hysteresis, eq. (3)
    meaning = {
        "m_r": "slope of the right line r: u = m_r (v - c_r)",
        "m_l": "slope of the left line l: u = m_l (v - c_l)",
        "m_t": "slope of the top line t: u = m_t v + c_t",
        "m_b": "slope of the bottom line b: u = m_b v + c_b",
        "m_s": "slope of the upper half line s (v >= v3); not given in the paper",
        "m_i": "slope of the lower half line i (v <= v4); not given in the paper",
        "c_r": "zero crossing of r",
        "c_t": "offset of t at v = 0",
        "c_l": "zero crossing of l",
        "c_b": "offset of b at v = 0",
    }
    for name in PARAM_NAMES:
        slope = name.startswith("m_")
        out.append(ParamSpec(
            f"hysteresis.{name}", getattr(_S5, name),
            f"nominal {meaning[name]} (eq. 3)",
            lo=0.0 if slope else -_BIG, hi=_BIG))
    # Assumption 2.1 bounds
    for j in SLOPE_KEYS:
        out.append(ParamSpec(
            f"rho.m_{j}", round(0.15 * getattr(_S5, f"m_{j}"), 12),
            f"bound rho_m{j} on |m_{j} - m̂_{j}| (Assumption 2.1); need m̂_{j} - rho > 0 "
            f"for {'segments s, i, r, l' if j in 'sirl' else 'the law to use segment ' + j}",
            lo=0.0, hi=_BIG, dynamic=True))
    for j in OFFSET_KEYS:
        out.append(ParamSpec(
            f"rho.c_{j}", round(0.35 * abs(getattr(_S5, f"c_{j}")), 12),
            f"bound rho_c{j} on |c_{j} - ĉ_{j}| (Assumption 2.1)",
            lo=0.0, hi=_BIG, dynamic=True))
    # plant, eq. (11) by default
    out.append(ParamSpec("plant.model", "one_link",
                         "plant model: one_link (eq. 11) or mass_spring_damper",
                         choices=("one_link", "mass_spring_damper")))
    for name, value in _PLANT_DEFAULTS.items():
        what = ("one_link, eq. 11: α̂ = (1/T, m a, m g a)" if name.startswith("alpha")
                else "mass_spring_damper: x2' = -(k x1 + c x2)/m + u/m, m = 1")
        out.append(ParamSpec(f"plant.{name}", value,
                             f"nominal plant parameter {name} ({what})",
                             lo=-_BIG, hi=_BIG))
        out.append(ParamSpec(f"rho.{name}", round(0.25 * abs(value), 12),
                             f"bound on |{name} - nominal| used in rho(x) (Assumption 2.2)",
                             lo=0.0, hi=_BIG, dynamic=True))
    out += [
        ParamSpec("rho.d", 0.0, "bound on |ds/dx d(x)|, exogenous disturbance",
                  lo=0.0, hi=_BIG, dynamic=True),
        ParamSpec("seed", 1, "seed of the TRUE plant and actuator parameters drawn from the "
                  "rho.* boxes; -1: true = nominal", lo=-1, hi=2**31 - 1),
        # initial conditions (the paper gives none)
        ParamSpec("initial.x1", 1.0, "initial link angle x1 [rad]", lo=-_BIG, hi=_BIG),
        ParamSpec("initial.x2", 0.0, "initial angular velocity x2 [rad/s]", lo=-_BIG, hi=_BIG),
        ParamSpec("initial.v", 0.0, "initial actuator input v", lo=-_BIG, hi=_BIG),
        ParamSpec("initial.u_mode", "mid", "initial actuator output inside Sigma_B at "
                  "initial.v: lower, upper or mid boundary", choices=("lower", "mid", "upper")),
        # timing
        ParamSpec("control_rate_hz", 1000.0, "controller rate [Hz]", lo=1.0, hi=10000.0),
        ParamSpec("plant_rate_hz", 1000.0, "plant joint-state publication rate [Hz]",
                  lo=1.0, hi=10000.0),
        ParamSpec("integration_step", 1e-4, "RK4 step of the plant simulator [s]",
                  lo=1e-7, hi=0.1),
        ParamSpec("experiment.duration", 5.0, "duration of a run [s]", lo=0.0, hi=1e6),
        # the law
        ParamSpec("law", "theorem", "control law: theorem (Th. 3.1), lemma (Lemma 3.1), "
                  "smc (classic SMC assuming u = v) or pd", dynamic=True,
                  choices=("theorem", "lemma", "smc", "pd")),
        ParamSpec("lambda", 7.0, "λ of the sliding surface s = x2 + λ (x1 - x_ref)",
                  lo=1e-6, hi=_BIG, dynamic=True),
        ParamSpec("epsilon", 0.05, "boundary-layer half width ε (0: pure switching)",
                  lo=0.0, hi=_BIG, dynamic=True),
        ParamSpec("x_ref", 0.0, "set point of x1 [rad]", lo=-_BIG, hi=_BIG, dynamic=True),
        ParamSpec("theta_rule", "fraction", "where Θ_j is picked in its open interval: "
                  "fraction or margin", dynamic=True, choices=("fraction", "margin")),
        ParamSpec("theta_fraction", 0.5, "κ: Θ = Θ_lo + κ (Θ_hi - Θ_lo), 0 < κ < 1",
                  lo=1e-9, hi=1.0 - 1e-9, dynamic=True),
        ParamSpec("theta_offset", 0.1, "δ: Θ = Θ_lo + δ on unbounded intervals, δ > 0",
                  lo=1e-9, hi=_BIG, dynamic=True),
        ParamSpec("working_point.method", "bound", "how v_r^max / v_l^min are estimated: "
                  "bound (guaranteed for every parameter set of the box and every initial "
                  "output) or bank (nominal + box vertices; not a bound)",
                  choices=("bound", "bank")),
        ParamSpec("working_point.bank_size", 32, "model actuators (nominal + box vertices) "
                  "used to bound v_r^max, v_l^min", lo=1, hi=4096),
        ParamSpec("working_point.margin", 0.0, "safety margin added to v_r^max / v_l^min",
                  lo=0.0, hi=_BIG, dynamic=True),
        ParamSpec("baseline.kp", 40.0, "pd baseline: proportional gain", lo=0.0, hi=_BIG,
                  dynamic=True),
        ParamSpec("baseline.kd", 10.0, "pd baseline: derivative gain", lo=0.0, hi=_BIG,
                  dynamic=True),
        ParamSpec("baseline.eta", 0.5, "smc baseline: reaching margin η > 0", lo=1e-9,
                  hi=_BIG, dynamic=True),
        ParamSpec("stale_periods", 20, "controller: joint state older than this many periods "
                  "is stale; the command is then held", lo=1, hi=100000, dynamic=True),
    ]
    return out


#: All parameters, by name.
SPECS: dict[str, ParamSpec] = {s.name: s for s in _specs()}

_HYST = [f"hysteresis.{n}" for n in PARAM_NAMES]
_RHO_H = [f"rho.m_{j}" for j in SLOPE_KEYS] + [f"rho.c_{j}" for j in OFFSET_KEYS]
_PLANT = ["plant.model", *(f"plant.{n}" for n in _PLANT_DEFAULTS)]
_RHO_P = [f"rho.{n}" for n in _PLANT_DEFAULTS]

#: Which parameters each node declares.
NODE_PARAMS: dict[str, list[str]] = {
    "plant": _PLANT + _RHO_P + ["seed", "initial.x1", "initial.x2", "plant_rate_hz",
                                "integration_step"],
    "actuator": _HYST + _RHO_H + ["seed", "initial.v", "initial.u_mode"],
    "controller": _HYST + _RHO_H + _PLANT + _RHO_P + [
        "rho.d", "initial.v", "control_rate_hz", "law", "lambda", "epsilon", "x_ref",
        "theta_rule", "theta_fraction", "theta_offset", "working_point.method",
        "working_point.bank_size",
        "working_point.margin", "baseline.kp", "baseline.kd", "baseline.eta", "stale_periods"],
}

#: Parameters that may change while running.
DYNAMIC: frozenset[str] = frozenset(n for n, s in SPECS.items() if s.dynamic)


def defaults(node: str | None = None) -> dict[str, Any]:
    """Default values of all parameters, or of one node's."""
    names = NODE_PARAMS[node] if node else list(SPECS)
    return {n: SPECS[n].default for n in names}


def _get(p: Mapping[str, Any], name: str) -> Any:
    spec = SPECS[name]
    value = p.get(name, spec.default)
    if spec.kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{name} must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{name} must be finite, got {value}")
    elif spec.kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{name} must be an integer, got {value!r}")
    elif spec.kind is str and not isinstance(value, str):
        raise ConfigError(f"{name} must be a string, got {value!r}")
    if spec.choices and value not in spec.choices:
        raise ConfigError(f"{name} must be one of {', '.join(spec.choices)}; got {value!r}")
    if spec.lo is not None and value < spec.lo:
        raise ConfigError(f"{name} must be >= {spec.lo}, got {value}")
    if spec.hi is not None and value > spec.hi:
        raise ConfigError(f"{name} must be <= {spec.hi}, got {value}")
    return value


def _wrap(fn, *args):
    try:
        return fn(*args)
    except ConfigError:
        raise
    except ValueError as err:
        raise ConfigError(str(err)) from None


# ---------------------------------------------------------------- hysteresis
def hysteresis_nominal(p: Mapping[str, Any]) -> HysteresisParams:
    """Nominal hysteresis from ``hysteresis.*`` (validated geometry)."""
    return _wrap(HysteresisParams.from_mapping,
                 {n: _get(p, f"hysteresis.{n}") for n in PARAM_NAMES})


def uncertainty_box(p: Mapping[str, Any]) -> UncertaintyBox:
    """Assumption 2.1 box from ``hysteresis.*`` and ``rho.m_*``, ``rho.c_*``."""
    nominal = hysteresis_nominal(p)
    return _wrap(UncertaintyBox, nominal,
                 {j: _get(p, f"rho.m_{j}") for j in SLOPE_KEYS},
                 {j: _get(p, f"rho.c_{j}") for j in OFFSET_KEYS})


def true_hysteresis(p: Mapping[str, Any]) -> HysteresisParams:
    """The actuator's TRUE parameters: nominal if seed = -1, else drawn from the box."""
    box = uncertainty_box(p)
    seed = _get(p, "seed")
    if seed < 0:
        return box.nominal
    return box.sample(1, np.random.default_rng([seed, 1]))[0]


def make_actuator(p: Mapping[str, Any], params: HysteresisParams | None = None
                  ) -> ExtendedHysteresis:
    """The true actuator at its initial state (``initial.v``, ``initial.u_mode``)."""
    params = true_hysteresis(p) if params is None else params
    v0 = _get(p, "initial.v")
    mode = _get(p, "initial.u_mode")
    u0 = {"lower": params.lower(v0), "upper": params.upper(v0), "mid": None}[mode]
    return ExtendedHysteresis(params, v0, u0)


# ---------------------------------------------------------------- plant
def plant_class(p: Mapping[str, Any]) -> type:
    from .core import plants

    model = _get(p, "plant.model")
    return {"one_link": plants.OneLinkRobot, "mass_spring_damper": plants.MassSpringDamper}[model]


def plant_nominal(p: Mapping[str, Any]):
    """Nominal plant of ``plant.model`` with ``plant.*`` parameters."""
    cls = plant_class(p)
    names = _plant_param_names(cls)
    return _wrap(lambda: cls(**{n: _get(p, f"plant.{n}") for n in names}))


def _plant_param_names(cls: type) -> tuple[str, ...]:
    names = tuple(cls.param_names)
    unknown = [n for n in names if f"plant.{n}" not in SPECS]
    if unknown:
        raise ConfigError(f"plant model {cls.__name__} needs parameters {unknown} that have "
                          f"no spec")
    return names


def plant_bounds(p: Mapping[str, Any]) -> dict[str, float]:
    """Absolute plant-parameter bounds ``rho.<name>`` (Assumption 2.2)."""
    return {n: _get(p, f"rho.{n}") for n in _plant_param_names(plant_class(p))}


def true_plant(p: Mapping[str, Any]):
    """The TRUE plant: nominal if seed = -1, else each parameter uniform in ±rho."""
    nominal = plant_nominal(p)
    seed = _get(p, "seed")
    if seed < 0:
        return nominal
    rng = np.random.default_rng([seed, 2])
    bounds = plant_bounds(p)
    values = {n: v + rng.uniform(-bounds[n], bounds[n]) for n, v in nominal.params().items()}
    return nominal.with_params(**values)


def initial_state(p: Mapping[str, Any]) -> np.ndarray:
    return np.array([_get(p, "initial.x1"), _get(p, "initial.x2")])


# ---------------------------------------------------------------- law
def make_law(p: Mapping[str, Any]):
    """The controller's law from its parameters (nominal models + bounds only)."""
    law = _get(p, "law")
    surface = _wrap(SlidingSurface, _get(p, "lambda"), _get(p, "x_ref"))
    plant = plant_nominal(p)
    if law in ("theorem", "lemma"):
        kwargs = dict(
            plant=plant, rho_plant=plant_bounds(p), box=uncertainty_box(p), surface=surface,
            epsilon=_get(p, "epsilon"),
            theta=_wrap(ThetaRule, _get(p, "theta_rule"), _get(p, "theta_fraction"),
                        _get(p, "theta_offset")),
            rho_d=_get(p, "rho.d"), bank_size=_get(p, "working_point.bank_size"),
            margin=_get(p, "working_point.margin"), v0=_get(p, "initial.v"),
            wp_method=_get(p, "working_point.method"))
        if law == "lemma":
            return _wrap(lambda: SlidingModeLaw.lemma(**kwargs))
        return _wrap(lambda: SlidingModeLaw(**kwargs))
    from .core import baseline

    if law == "smc":
        return _wrap(lambda: baseline.ClassicSMC(
            plant=plant, rho_plant=plant_bounds(p), surface=surface,
            epsilon=_get(p, "epsilon"), eta=_get(p, "baseline.eta")))
    return _wrap(lambda: baseline.PDController(
        kp=_get(p, "baseline.kp"), kd=_get(p, "baseline.kd"), x_ref=_get(p, "x_ref")))


def check(p: Mapping[str, Any], node: str) -> None:
    """Validate a node's whole parameter set; raise :class:`ConfigError` saying why."""
    for name in NODE_PARAMS[node]:
        _get(p, name)
    if node == "actuator":
        make_actuator(p)
    elif node == "plant":
        true_plant(p)
    elif node == "controller":
        make_law(p)


def update_law(old, p: Mapping[str, Any]):
    """A law built from new parameters ``p`` that keeps what ``old`` knows of the actuator.

    Used for live parameter changes: the command history is not lost.  If the
    hysteresis box is unchanged the working-point estimator is carried over as it is;
    otherwise the new estimator restarts at the last command with the whole loop
    possible (conservative, see :mod:`hyst_vsc_ros.core.working_point`).
    """
    new = make_law(p)
    if isinstance(old, SlidingModeLaw) and isinstance(new, SlidingModeLaw):
        new._last_v = old._last_v
        if (new.box == old.box and new.bank_size == old.bank_size
                and new.wp_method == old.wp_method):
            new.estimator = old.estimator
            new.estimator.margin = new.margin
        else:
            new.estimator.reset(old._last_v)
    elif isinstance(new, SlidingModeLaw):
        last = getattr(old, "last_v", None)
        if last is not None and math.isfinite(last):
            new.reset(last)
    return new
