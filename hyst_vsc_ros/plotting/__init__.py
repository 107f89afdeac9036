"""Plots (matplotlib; nothing here selects a backend on import).

Modules
-------
style       one look for every figure (rcParams through ``rc_context``, sizes for print,
            units, legends kept off the data)
loop        the extended-hysteresis characteristic of Section 2.1 and exact input paths
            (the command: ``hyst-vsc plot-loop --out loop.png``)
figures     the Section 5 figures (Fig. 3 panels, Fig. 4 comparison), the comparison of
            two runs, the Monte Carlo summary
certify     the robustness certificate
design_map  the (λ, ε) design map
identify    ``hyst-vsc identify``: the record in the (v, u) plane and the residuals
identify_plant  ``hyst-vsc identify-plant``: the record, and the box against the prior

``plot_characteristic`` and ``plot_path`` are importable from here, and ``exact_path``
(:mod:`hyst_vsc_ros.core.hysteresis_path`); they are loaded on first use.
"""

from __future__ import annotations

from typing import Any

__all__ = ["exact_path", "plot_characteristic", "plot_path"]


def __getattr__(name: str) -> Any:
    if name == "exact_path":
        from ..core.hysteresis_path import exact_path

        return exact_path
    if name in __all__:
        from . import loop

        return getattr(loop, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
