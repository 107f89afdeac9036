"""Offline runs of a parameter file: the same objects the three nodes build, in one process.

``Run.from_file("config/fig3.yaml")`` reads the ``plant``, ``actuator`` and
``controller`` sections exactly as the nodes do (``/**`` merged with the node's
own section, then :mod:`hyst_vsc_ros.experiment` builders) and
:meth:`Run.simulate` closes the loop with :func:`hyst_vsc_ros.core.simulate.simulate`
at the controller's rate with the plant's RK4 step.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import experiment
from .core.hysteresis import HysteresisParams
from .core.simulate import SimResult, simulate
from .io.yaml_config import load_params_file, node_params
from .topics import NODES

__all__ = ["Run", "NODES", "check_step_periods"]


def check_step_periods(plant: dict[str, Any], controller: dict[str, Any]) -> None:
    """In sim mode the step period is the plant's: ``control_rate_hz`` must equal
    ``plant_rate_hz`` (else the ROS run could not equal the offline one); ConfigError."""
    clock = plant.get("clock", experiment.SPECS["clock"].default)
    rates = [float(p.get(n, experiment.SPECS[n].default)) for p, n in
             ((plant, "plant_rate_hz"), (controller, "control_rate_hz"))]
    if clock == "sim" and rates[0] != rates[1]:
        raise experiment.ConfigError(
            f"clock sim steps at plant_rate_hz = {rates[0]:g}; control_rate_hz = "
            f"{rates[1]:g} must be the same (or use clock: wall)")


@dataclass
class Run:
    """The effective parameters of the three nodes, and what they build."""

    params: dict[str, dict[str, Any]]
    source: str = ""
    overrides: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_file(cls, path: str | Path, overrides: dict[str, Any] | None = None) -> Run:
        """Read a ROS 2 parameter file; ``overrides`` (name → value) apply to every node."""
        sections = load_params_file(path)
        overrides = dict(overrides or {})
        params = {}
        for node in NODES:
            p = node_params(sections, node)
            p.update({k: v for k, v in overrides.items() if k in experiment.NODE_PARAMS[node]})
            params[node] = p
        unknown = [k for k in overrides if k not in experiment.SPECS]
        if unknown:
            raise experiment.ConfigError(f"unknown parameter(s) {unknown}")
        run = cls(params, str(path), overrides)
        for node in NODES:
            experiment.check(params[node], node)
        check_step_periods(params["plant"], params["controller"])
        return run

    def value(self, node: str, name: str) -> Any:
        return self.params[node].get(name, experiment.SPECS[name].default)

    @property
    def duration(self) -> float:
        """``experiment.duration`` of the plant (a /** parameter: the plant ends the run)."""
        return float(self.value("plant", "experiment.duration"))

    @property
    def control_period(self) -> float:
        return 1.0 / float(self.value("controller", "control_rate_hz"))

    @property
    def dt(self) -> float:
        return float(self.value("plant", "integration_step"))

    def true_hysteresis(self) -> HysteresisParams:
        return experiment.true_hysteresis(self.params["actuator"])

    def build(self) -> dict[str, Any]:
        """Fresh objects: true plant, true actuator, the controller's law, x0."""
        return {
            "plant": experiment.true_plant(self.params["plant"]),
            "actuator": experiment.make_actuator(self.params["actuator"]),
            "law": experiment.make_law(self.params["controller"]),
            "x0": experiment.initial_state(self.params["plant"]),
        }

    def effective_config(self) -> dict[str, Any]:
        """Everything needed to reproduce the run (logged as MCAP metadata): the same
        record a ROS run logs, :func:`hyst_vsc_ros.io.runlog.run_config`."""
        from .io.runlog import run_config

        return run_config(self.params, source=self.source, overrides=self.overrides)

    def simulate(self, duration: float | None = None) -> SimResult:
        """The closed loop offline (see module docstring)."""
        objs = self.build()
        return simulate(objs["plant"], objs["actuator"], objs["law"], objs["x0"],
                        self.duration if duration is None else duration,
                        control_period=self.control_period, dt=self.dt,
                        surface=getattr(objs["law"], "surface", None))
