"""Plant models x' = h(x) + Δh(x) + g(x) u (eq. 1), registered by name, and RK4 + ZOH.

Modules
-------
base                the interface :class:`Plant`, :class:`PlantParam` and the registry
                    :data:`PLANTS` (``plant.model`` -> class)
integrate           RK4 with the input held over a control period (zero-order hold)
one_link            the one-link robot of Section 5, eq. (11)
mass_spring_damper  a linear mass-spring-damper
cart_pendulum       an inverted pendulum driven by the acceleration of its cart

Every module of this package is imported here, so a model joins :data:`PLANTS` by being
declared in a new file of this folder (docs/paper-and-code.md, "Adding a plant").
"""

from __future__ import annotations

import importlib
import pkgutil

from .base import PLANTS, Plant, PlantError, PlantParam, TwoStateRhs, plant_class
from .integrate import integrate_zoh, make_zoh, plan, rk4, rk4_step, rk4_two_state, substeps

from .one_link import OneLinkRobot  # isort: skip  (the paper's plant is registered first)
from .mass_spring_damper import MassSpringDamper  # isort: skip

for _module in pkgutil.iter_modules(__path__):  # every other model, by file name
    importlib.import_module(f"{__name__}.{_module.name}")

__all__ = ["PLANTS", "MassSpringDamper", "OneLinkRobot", "Plant", "PlantError", "PlantParam",
           "TwoStateRhs", "integrate_zoh", "make_zoh", "plan", "plant_class", "rk4", "rk4_step",
           "rk4_two_state", "substeps"]
