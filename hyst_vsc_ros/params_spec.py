"""The table of every configurable quantity: name, default, meaning, range (ROS-free).

:data:`SPECS` is what the nodes declare (description, range, whether it may change while
running), what :mod:`hyst_vsc_ros.experiment` validates against and what parameter files
are checked against (:func:`unknown_key_message`: an unknown key is an error naming the
closest valid names).
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from .core import baseline  # noqa: F401  (registers the baselines' laws)
from .core.hysteresis import PARAM_NAMES, HysteresisParams
from .core.laws import LAWS
from .core.plants import PLANTS
from .core.uncertainty import OFFSET_KEYS, SLOPE_KEYS

__all__ = [
    "BOUND_MAX",
    "DYNAMIC",
    "NODE_PARAMS",
    "ROS_PARAMS",
    "SECTION5_HYSTERESIS",
    "SPECS",
    "ParamSpec",
    "closest",
    "defaults",
    "format_bound",
    "is_known",
    "number_from_text",
    "unknown_key_message",
]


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


#: Magnitude bound of every parameter without a natural one (a ROS range needs both ends).
BOUND_MAX = 1e6
#: The Section 5 hysteresis: default nominal values and the base of the default bounds.
SECTION5_HYSTERESIS = HysteresisParams.section5()
#: Every parameter of every registered plant model (core.plants.PLANTS), once each.
_PLANT_PARAMS = {prm.name: prm for cls in PLANTS.values() for prm in cls.parameters}


def _one_of(names: list[str]) -> str:
    """'a, b or c'."""
    return f"{', '.join(names[:-1])} or {names[-1]}" if len(names) > 1 else names[0]


def _specs() -> list[ParamSpec]:
    laws = [f"{k.name} ({k.description})" if k.description else k.name for k in LAWS.values()]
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
            f"hysteresis.{name}", getattr(SECTION5_HYSTERESIS, name),
            f"nominal {meaning[name]} (eq. 3)",
            lo=0.0 if slope else -BOUND_MAX, hi=BOUND_MAX))
    # Assumption 2.1 bounds
    for j in SLOPE_KEYS:
        out.append(ParamSpec(
            f"rho.m_{j}", round(0.15 * getattr(SECTION5_HYSTERESIS, f"m_{j}"), 12),
            f"bound rho_m{j} on |m_{j} - m̂_{j}| (Assumption 2.1); need m̂_{j} - rho > 0 "
            f"for {'segments s, i, r, l' if j in 'sirl' else 'the law to use segment ' + j}",
            lo=0.0, hi=BOUND_MAX, dynamic=True))
    for j in OFFSET_KEYS:
        out.append(ParamSpec(
            f"rho.c_{j}", round(0.35 * abs(getattr(SECTION5_HYSTERESIS, f"c_{j}")), 12),
            f"bound rho_c{j} on |c_{j} - ĉ_{j}| (Assumption 2.1)",
            lo=0.0, hi=BOUND_MAX, dynamic=True))
    # plant, eq. (11) by default
    models = [cls.description or cls.model for cls in PLANTS.values()]
    out.append(ParamSpec("plant.model", "one_link", f"plant model: {_one_of(models)}",
                         choices=tuple(PLANTS)))
    for name, prm in _PLANT_PARAMS.items():
        out.append(ParamSpec(f"plant.{name}", prm.default,
                             f"nominal plant parameter {name} ({prm.meaning})",
                             lo=-BOUND_MAX, hi=BOUND_MAX))
        out.append(ParamSpec(f"rho.{name}", round(prm.rel_bound * abs(prm.default), 12),
                             f"bound on |{name} - nominal| used in rho(x) (Assumption 2.2)",
                             lo=0.0, hi=BOUND_MAX, dynamic=True))
    out += [
        ParamSpec("rho.d", 0.0, "bound on |ds/dx d(x)|, exogenous disturbance",
                  lo=0.0, hi=BOUND_MAX, dynamic=True),
        ParamSpec("seed", 1, "seed of the TRUE plant and actuator parameters drawn from the "
                  "rho.* boxes; -1: true = nominal", lo=-1, hi=2**31 - 1),
        # initial conditions (the paper gives none)
        ParamSpec("initial.x1", 1.0, "initial link angle x1 [rad]", lo=-BOUND_MAX, hi=BOUND_MAX),
        ParamSpec("initial.x2", 0.0, "initial angular velocity x2 [rad/s]", lo=-BOUND_MAX,
                  hi=BOUND_MAX),
        ParamSpec("initial.v", 0.0, "initial actuator input v", lo=-BOUND_MAX, hi=BOUND_MAX),
        ParamSpec("initial.u_mode", "mid", "initial actuator output inside Sigma_B at "
                  "initial.v: lower, upper or mid boundary", choices=("lower", "mid", "upper")),
        # timing
        ParamSpec("control_rate_hz", 1000.0, "controller rate [Hz]", lo=1.0, hi=10000.0),
        ParamSpec("plant_rate_hz", 1000.0, "plant joint-state publication rate [Hz]",
                  lo=1.0, hi=10000.0),
        ParamSpec("integration_step", 1e-4, "RK4 step of the plant simulator [s]",
                  lo=1e-7, hi=0.1),
        ParamSpec("experiment.duration", 5.0, "duration of a run [s]", lo=0.0, hi=1e6),
        ParamSpec("clock", "sim", "sim: lockstep, the plant publishes /clock and waits for "
                  "the u answering each state (deterministic); wall: real time "
                  "(docs/clock-modes.md)", choices=("sim", "wall")),
        ParamSpec("real_time_factor", 1.0, "clock sim: simulated seconds per wall second at "
                  "most (1: no faster than real time; 0: as fast as possible)",
                  lo=0.0, hi=1000.0),
        ParamSpec("step_timeout", 1.0, "clock sim: wall seconds the plant waits for the u "
                  "answering a state before it goes on with the held u (a late step)",
                  lo=1e-3, hi=3600.0),
        ParamSpec("control_trigger", "event", "clock wall: compute on each fresh joint "
                  "state (event) or on a timer at control_rate_hz (timer); sim: always event",
                  choices=("event", "timer")),
        ParamSpec("rt_priority", 0, "SCHED_FIFO priority of the node's executor thread, 1-99, for "
                  "wall mode on a loaded machine (needs CAP_SYS_NICE or an rtprio limit); "
                  "0: the normal scheduler", lo=0, hi=99),
        ParamSpec("wait_for_recorder", False, "start only once the recorder (node "
                  "'recorder' in this namespace) is subscribed, so the log begins at x0"),
        # the law
        ParamSpec("law", "theorem", f"control law: {_one_of(laws)}", dynamic=True,
                  choices=tuple(LAWS)),
        ParamSpec("lambda", 7.0, "λ of the sliding surface s = x2 + λ (x1 - x_ref)",
                  lo=1e-6, hi=BOUND_MAX, dynamic=True),
        ParamSpec("epsilon", 0.05, "boundary-layer half width ε (0: pure switching)",
                  lo=0.0, hi=BOUND_MAX, dynamic=True),
        ParamSpec("x_ref", 0.0, "set point of x1 [rad]", lo=-BOUND_MAX, hi=BOUND_MAX, dynamic=True),
        ParamSpec("theta_rule", "fraction", "where Θ_j is picked in its open interval: "
                  "fraction or margin", dynamic=True, choices=("fraction", "margin")),
        ParamSpec("theta_fraction", 0.5, "κ: Θ = Θ_lo + κ (Θ_hi - Θ_lo), 0 < κ < 1",
                  lo=1e-9, hi=1.0 - 1e-9, dynamic=True),
        ParamSpec("theta_offset", 0.1, "δ: Θ = Θ_lo + δ on unbounded intervals, δ > 0",
                  lo=1e-9, hi=BOUND_MAX, dynamic=True),
        ParamSpec("working_point.method", "bound", "how v_r^max / v_l^min are estimated: "
                  "bound (guaranteed for every parameter set of the box and every initial "
                  "output) or bank (nominal + box vertices; not a bound)",
                  choices=("bound", "bank")),
        ParamSpec("working_point.bank_size", 32, "model actuators (nominal + box vertices) "
                  "used to bound v_r^max, v_l^min", lo=1, hi=4096),
        ParamSpec("working_point.margin", 0.0, "safety margin added to v_r^max / v_l^min",
                  lo=0.0, hi=BOUND_MAX, dynamic=True),
        ParamSpec("baseline.kp", 40.0, "pd baseline: proportional gain", lo=0.0, hi=BOUND_MAX,
                  dynamic=True),
        ParamSpec("baseline.kd", 10.0, "pd baseline: derivative gain", lo=0.0, hi=BOUND_MAX,
                  dynamic=True),
        ParamSpec("baseline.eta", 0.5, "smc baseline: reaching margin η > 0", lo=1e-9,
                  hi=BOUND_MAX, dynamic=True),
        ParamSpec("stale_periods", 20, "controller: joint state older than this many periods "
                  "is stale; the command is then held", lo=1, hi=100000, dynamic=True),
    ]
    return out


#: All parameters, by name.
SPECS: dict[str, ParamSpec] = {s.name: s for s in _specs()}

_HYST = [f"hysteresis.{n}" for n in PARAM_NAMES]
_RHO_H = [f"rho.m_{j}" for j in SLOPE_KEYS] + [f"rho.c_{j}" for j in OFFSET_KEYS]
_PLANT = ["plant.model", *(f"plant.{n}" for n in _PLANT_PARAMS)]
_RHO_P = [f"rho.{n}" for n in _PLANT_PARAMS]

#: Which parameters each node declares.
NODE_PARAMS: dict[str, list[str]] = {
    "plant": _PLANT + _RHO_P + ["seed", "initial.x1", "initial.x2", "plant_rate_hz",
                                "integration_step", "clock", "real_time_factor",
                                "step_timeout", "wait_for_recorder", "experiment.duration",
                                "rt_priority"],
    "actuator": _HYST + _RHO_H + ["seed", "initial.v", "initial.u_mode", "clock",
                                  "wait_for_recorder", "rt_priority"],
    "controller": _HYST + _RHO_H + _PLANT + _RHO_P + [
        "rho.d", "initial.v", "control_rate_hz", "law", "lambda", "epsilon", "x_ref",
        "theta_rule", "theta_fraction", "theta_offset", "working_point.method",
        "working_point.bank_size", "working_point.margin", "baseline.kp", "baseline.kd",
        "baseline.eta", "stale_periods", "clock", "control_trigger", "wait_for_recorder",
        "rt_priority"],
}

#: Parameters that may change while running.
DYNAMIC: frozenset[str] = frozenset(n for n, s in SPECS.items() if s.dynamic)


def defaults(node: str | None = None) -> dict[str, Any]:
    """Default values of all parameters, or of one node's."""
    names = NODE_PARAMS[node] if node else list(SPECS)
    return {n: SPECS[n].default for n in names}


#: Parameters rclpy itself declares or reads on every node (and their prefixes).
ROS_PARAMS: frozenset[str] = frozenset({"use_sim_time", "start_type_description_service"})
_ROS_PREFIXES = ("qos_overrides.",)


def is_known(name: str, names: Iterable[str]) -> bool:
    """``name`` is one of ``names`` or a parameter rclpy handles (``use_sim_time``...)."""
    return name in names or name in ROS_PARAMS or name.startswith(_ROS_PREFIXES)


def closest(name: str, names: Iterable[str], n: int = 3) -> list[str]:
    """Up to ``n`` names of ``names`` closest to ``name`` (difflib ratio >= 0.6)."""
    names = list(names)
    found = difflib.get_close_matches(name, names, n=n, cutoff=0.6)
    if not found:  # a misspelt leaf under a right prefix: rho.m_tt -> rho.m_t
        leaf = name.rsplit(".", 1)[-1]
        found = difflib.get_close_matches(leaf, [m.rsplit(".", 1)[-1] for m in names],
                                          n=n, cutoff=0.6)
        prefix = name.rsplit(".", 1)[0] + "." if "." in name else ""
        found = [m for m in names if m.rsplit(".", 1)[-1] in found
                 and m.startswith(prefix)][:n]
    return found


def unknown_key_message(name: str, where: str, names: Iterable[str]) -> str:
    """``unknown parameter 'lamda' in section controller; did you mean 'lambda'?``.

    ``where`` is a section name (``controller``) or a phrase starting with ``for``.
    """
    near = closest(name, names)
    hint = ("; did you mean " + " or ".join(f"'{m}'" for m in near) + "?") if near else ""
    where = where if where.startswith("for ") else f"in section {where}"
    return f"unknown parameter '{name}' {where}{hint}"


def number_from_text(text: str) -> float | None:
    """``float(text)`` for a string that parses as a number (``"1e-3"``, ``"nan"``), else None.

    YAML 1.1 (PyYAML, ``ros2 param set``) reads ``1e-3`` or ``nan`` as strings; a double
    parameter accepts them as numbers, and the range checks that follow reject NaN.
    """
    try:
        return float(text.strip())
    except (AttributeError, ValueError):
        return None


def format_bound(value: float) -> str:
    """A range end as enforced (12 significant digits: 1 - 1e-9 is not shown as 1)."""
    return f"{value:.12g}"
