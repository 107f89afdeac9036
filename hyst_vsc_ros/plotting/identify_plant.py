"""The figure of ``hyst-vsc identify-plant``: the record, and the box against the prior.

Left: x1, x2 and u over time (long records drawn as their envelope per pixel column:
every extreme is kept).  Right: each parameter on the scale of its prior box, (p -
p̂) / rho with p̂, rho the base file's (the prior is [-1, 1]): the identified box, the
fit and, when the log says, the TRUE value.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..core.identify_plant import PlantIdentification
from .figures import add_banner
from .identify import envelope
from .style import save

__all__ = ["identify_plant_figure"]

def identify_plant_figure(t: np.ndarray, x: np.ndarray, u: np.ndarray,
                          ident: PlantIdentification, nominal: Mapping[str, float],
                          rho: Mapping[str, float], out_png: str | Path, title: str = "",
                          banner: str = "", truth: Mapping[str, float] | None = None
                          ) -> Path:
    """Write the figure (module docstring) to ``out_png``; returns the path."""
    fig = Figure(figsize=(13, 6.5), layout="constrained")
    grid = fig.add_gridspec(3, 2, width_ratios=[1.4, 1])
    axes = [fig.add_subplot(grid[i, 0]) for i in range(3)]
    ax_box = fig.add_subplot(grid[:, 1])
    series = (("x1", x[:, 0], "tab:blue"), ("x2", x[:, 1], "tab:green"),
              ("u (held)", u, "tab:red"))
    for ax, (name, y, color) in zip(axes, series, strict=True):
        tt, yy = envelope(t[: len(y)], y)
        ax.plot(tt, yy, color=color, lw=0.7)
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3)
    axes[0].set_title(f"record: {len(t)} samples over {t[-1]:.3g} s")
    axes[-1].set_xlabel("t [s]")
    names = list(ident.names)
    ypos = np.arange(len(names))[::-1]
    for k, name in zip(ypos, names, strict=True):
        scale = float(rho.get(name, 0.0)) or max(abs(float(nominal[name])), 1e-12)
        centre = float(nominal[name])

        def z(p: float, c: float = centre, s: float = scale) -> float:
            return (p - c) / s

        ax_box.plot([-1, 1], [k, k], color="0.75", lw=10, solid_capstyle="butt",
                    label="prior box of the base file" if k == ypos[0] else None)
        if ident.box is not None:
            lo, hi = ident.box[name]
            ax_box.plot([z(lo), z(hi)], [k, k], color="tab:blue", lw=5,
                        solid_capstyle="butt",
                        label="identified box" if k == ypos[0] else None)
            ax_box.annotate(f"±{0.5 * (hi - lo):.3g}", (z(hi), k), xytext=(6, 6),
                            textcoords="offset points", fontsize=8, color="tab:blue")
        ax_box.plot(z(ident.fit[name]), k, "o", color="black", ms=4,
                    label="least-squares fit" if k == ypos[0] else None)
        if truth and name in truth:
            ax_box.plot(z(float(truth[name])), k, "x", color="tab:red", ms=9, mew=2,
                        label="TRUE (from the log)" if k == ypos[0] else None)
    ax_box.set_yticks(ypos, [f"{n}\n(p̂ {float(nominal[n]):.4g}, rho "
                             f"{float(rho.get(n, 0.0)):.3g})" for n in names])
    ax_box.set_xlabel("(p - p̂) / rho  (the base file's nominal and bound)")
    ax_box.axvline(0.0, color="0.5", lw=0.8)
    ax_box.set_ylim(-0.8, len(names) - 0.2)
    ax_box.grid(True, axis="x", alpha=0.3)
    ax_box.legend(loc="lower right", fontsize=8)
    ax_box.set_title("the plant's parameters" + (": the guaranteed box" if ident.box
                                                 else " (no noise bounds: no box)"))
    if title:
        fig.suptitle(title)
    if banner:
        add_banner(fig, banner)
    return save(fig, out_png)
