"""Plots (matplotlib; nothing here selects a backend on import).

Modules
-------
loop     the extended-hysteresis characteristic of Section 2.1 and exact input paths;
         ``python -m hyst_vsc_ros.plotting.loop --out loop.png`` draws one
figures  the Section 5 figures (Fig. 3 panels, Fig. 4 comparison, Monte Carlo summary)

``plot_characteristic``, ``plot_path`` and ``exact_path`` are importable from here; they are
loaded on first use so that ``python -m hyst_vsc_ros.plotting.loop`` runs cleanly.
"""

from __future__ import annotations

from typing import Any

__all__ = ["exact_path", "plot_characteristic", "plot_path"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from . import loop

        return getattr(loop, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
