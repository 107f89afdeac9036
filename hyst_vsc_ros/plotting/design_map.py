"""Picture of a design map: four heat maps over (λ, ε) and the accuracy/chattering front.

Panels: final error, settling time, chattering (total variation of u) and control
effort as heat maps (λ across, ε up; logarithmic colours for the errors and the
chattering), the Pareto front of final error against chattering marked by white rings
on every map; the last panel plots all grid points in the (chattering, final error)
plane with the front joined.  A grid point whose metric is infinite is marked: an
orange triangle when the run stayed bounded but did not settle, a red cross when it
diverged (those are also named in a red banner).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.colors import LogNorm, Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ..studies.design_map import MAP_METRICS, DesignMap
from . import style

__all__ = ["design_map_figure", "design_map_figure_object"]

_TITLES = {"final_error": "final error |x1(T) - x_ref|",
           "settling_time": "settling time (2 % band)",
           "chattering": "chattering: total variation of u",
           "control_effort": "control effort ∫|u| dt"}
_UNITS = {"final_error": "rad", "settling_time": "s", "chattering": "N·m",
          "control_effort": "N·m·s"}
_LOG = {"final_error", "chattering"}
_LAMBDA = "λ [1/s]"
_EPSILON = "ε [rad/s]"


def _edges(x: np.ndarray) -> np.ndarray:
    if len(x) == 1:
        return np.array([x[0] - 0.5, x[0] + 0.5])
    mid = 0.5 * (x[1:] + x[:-1])
    return np.concatenate([[2 * x[0] - mid[0]], mid, [2 * x[-1] - mid[-1]]])


@style.styled
def design_map_figure_object(dm: DesignMap, title: str = "") -> Figure:
    """The figure of :func:`design_map_figure`."""
    fig = style.new_figure(11.0)
    axes = fig.subplot_mosaic([list(MAP_METRICS[:2]), list(MAP_METRICS[2:4]),
                               ["front", "front"]], height_ratios=(1, 1, 1.15))
    front = dm.pareto
    lam_e, eps_e = _edges(dm.lambdas), _edges(dm.epsilons)
    lam_grid, eps_grid = np.meshgrid(dm.lambdas, dm.epsilons)
    any_slow = any_diverged = False
    for name in MAP_METRICS:
        ax = axes[name]
        z = np.where(np.isfinite(dm.values[name]), dm.values[name], np.nan)
        finite = z[np.isfinite(z)]
        if name in _LOG and finite.size and finite.max() > 0:
            pos = finite[finite > 0]
            norm = LogNorm(vmin=pos.min() if pos.size else 1e-12, vmax=finite.max())
            z = np.where(z > 0, z, norm.vmin)
        else:
            norm = Normalize(vmin=finite.min() if finite.size else 0.0,
                             vmax=finite.max() if finite.size else 1.0)
        mesh = ax.pcolormesh(lam_e, eps_e, np.ma.masked_invalid(z), norm=norm,
                             cmap="viridis", shading="flat")
        fig.colorbar(mesh, ax=ax, label=f"{name.replace('_', ' ')} [{_UNITS[name]}]")
        bad = ~np.isfinite(dm.values[name])
        diverged = bad & dm.diverged
        slow = bad & ~dm.diverged
        if slow.any():  # finite run, but it never settled within the run
            ax.scatter(lam_grid[slow], eps_grid[slow], marker="^", s=46, color="tab:orange",
                       edgecolors="black", linewidths=0.6)
            any_slow = True
        if diverged.any():
            ax.scatter(lam_grid[diverged], eps_grid[diverged], marker="x", color="tab:red",
                       s=46, linewidths=2.0)
            any_diverged = True
        ax.scatter(lam_grid[front], eps_grid[front], s=60, facecolors="none",
                   edgecolors="white", linewidths=1.5)
        ax.set_title(_TITLES[name])
        ax.set_xlabel(_LAMBDA)
        ax.set_ylabel(_EPSILON)
        ax.grid(False)
    ax = axes["front"]
    fe, ch = dm.values["final_error"], dm.values["chattering"]
    ok = np.isfinite(fe) & np.isfinite(ch)
    sc = ax.scatter(ch[ok], fe[ok], c=eps_grid[ok], cmap="plasma", s=18)
    fig.colorbar(sc, ax=ax, label=_EPSILON)
    pts = dm.front_points()
    if pts:
        ax.plot([p["chattering"] for p in pts], [p["final_error"] for p in pts], "k-o",
                ms=4, lw=1)
        step = max(1, len(pts) // 4)
        for k, p in enumerate(pts[::step]):
            ax.annotate(f"λ={p['lambda']:.3g}, ε={p['epsilon']:.3g}",
                        (p["chattering"], p["final_error"]), fontsize=7.5,
                        textcoords="offset points", xytext=(6, 6 if k % 2 else -12))
    if ok.any() and (ch[ok] > 0).all():
        ax.set_xscale("log")
    if ok.any() and (fe[ok] > 0).all():
        ax.set_yscale("log")
    ax.set_xlabel("chattering: total variation of u [N·m]")
    ax.set_ylabel("final error [rad]")
    ax.set_title("accuracy against chattering: every grid point, the Pareto front joined")
    handles = [Line2D([], [], marker="o", ls="none", mfc="none", mec="0.2", ms=8, mew=1.5,
                      label="Pareto front (white rings on the maps; joined below)")]
    if any_slow:
        handles.append(Line2D([], [], marker="^", ls="none", color="tab:orange", mec="black",
                              ms=7, label="inf: bounded but not settled within the run"))
    if any_diverged:
        handles.append(Line2D([], [], marker="x", ls="none", color="tab:red", mew=2.0, ms=7,
                              label="inf: diverged"))
    style.figure_legend(fig, handles, ncols=len(handles))
    head = title or f"design map of law {dm.law}"
    draws = "the file's TRUE parameters" if dm.n_draws == 1 else f"worst of {dm.n_draws} draws"
    fig.suptitle(f"{head}: {len(dm.epsilons)} x {len(dm.lambdas)} grid, {dm.duration:g} s "
                 f"per run, {draws}")
    if dm.diverged.any():
        style.add_banner(fig, f"DIVERGED at {int(dm.diverged.sum())} of {dm.diverged.size} grid "
                        f"points")
    return fig


def design_map_figure(dm: DesignMap, out_png: str | Path, title: str = "") -> Path:
    """Draw ``dm`` into ``out_png``; returns the path."""
    return style.save(design_map_figure_object(dm, title), out_png)
