"""Picture of a design map: four heat maps over (λ, ε) and the accuracy/chattering front.

Panels: final error, settling time, chattering (total variation of u) and control
effort as heat maps (λ across, ε up; logarithmic colours for the errors and the
chattering), the Pareto front of final error against chattering marked by white rings
on every map; the last panel plots all grid points in the (chattering, final error)
plane with the front joined.  Diverged grid points are hatched black and named in a
red banner.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.colors import LogNorm, Normalize
from matplotlib.figure import Figure

from ..studies.design_map import MAP_METRICS, DesignMap

__all__ = ["design_map_figure"]

_TITLES = {"final_error": "final error |x1(T) - x_ref| [rad]",
           "settling_time": "settling time [s]",
           "chattering": "chattering: total variation of u",
           "control_effort": "control effort ∫|u| dt"}
_LOG = {"final_error", "chattering"}


def _edges(x: np.ndarray) -> np.ndarray:
    if len(x) == 1:
        return np.array([x[0] - 0.5, x[0] + 0.5])
    mid = 0.5 * (x[1:] + x[:-1])
    return np.concatenate([[2 * x[0] - mid[0]], mid, [2 * x[-1] - mid[-1]]])


def design_map_figure(dm: DesignMap, out_png: str | Path, title: str = "") -> Path:
    """Draw ``dm`` into ``out_png``; returns the path."""
    fig = Figure(figsize=(15, 8.4), layout="constrained")
    axes = fig.subplot_mosaic([list(MAP_METRICS[:3]), [MAP_METRICS[3], "front", "front"]])
    front = dm.pareto
    lam_e, eps_e = _edges(dm.lambdas), _edges(dm.epsilons)
    lam_grid, eps_grid = np.meshgrid(dm.lambdas, dm.epsilons)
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
        fig.colorbar(mesh, ax=ax)
        bad = ~np.isfinite(dm.values[name])
        if bad.any():
            ax.scatter(lam_grid[bad], eps_grid[bad], marker="x", color="tab:red", s=30,
                       label="inf (never settles / diverged)")
            ax.legend(fontsize=7, loc="upper right")
        ax.scatter(lam_grid[front], eps_grid[front], s=60, facecolors="none",
                   edgecolors="white", linewidths=1.5)
        ax.set_title(_TITLES[name] + ("  (rings: Pareto front)" if name == "final_error"
                                      else ""), fontsize=10)
        ax.set_xlabel("λ")
        ax.set_ylabel("ε")
    ax = axes["front"]
    fe, ch = dm.values["final_error"], dm.values["chattering"]
    ok = np.isfinite(fe) & np.isfinite(ch)
    sc = ax.scatter(ch[ok], fe[ok], c=eps_grid[ok], cmap="plasma", s=18)
    fig.colorbar(sc, ax=ax, label="ε")
    pts = dm.front_points()
    if pts:
        ax.plot([p["chattering"] for p in pts], [p["final_error"] for p in pts], "k-o",
                ms=4, lw=1, label="Pareto front")
        for p in pts[:: max(1, len(pts) // 6)]:
            ax.annotate(f"λ={p['lambda']:.3g}, ε={p['epsilon']:.3g}",
                        (p["chattering"], p["final_error"]), fontsize=7,
                        textcoords="offset points", xytext=(4, 4))
        ax.legend(fontsize=7)
    if ok.any() and (ch[ok] > 0).all():
        ax.set_xscale("log")
    if ok.any() and (fe[ok] > 0).all():
        ax.set_yscale("log")
    ax.set_xlabel("chattering: total variation of u")
    ax.set_ylabel("final error [rad]")
    ax.set_title("accuracy against chattering", fontsize=10)
    head = title or f"design map of law {dm.law}"
    draws = "the file's TRUE parameters" if dm.n_draws == 1 else f"worst of {dm.n_draws} draws"
    fig.suptitle(f"{head}: {len(dm.epsilons)} x {len(dm.lambdas)} grid, {dm.duration:g} s "
                 f"per run, {draws}", fontsize=11)
    if dm.diverged.any():
        fig.text(0.5, 0.5, f"DIVERGED at {int(dm.diverged.sum())} grid points", ha="center",
                 va="center", fontsize=12, color="white",
                 bbox={"facecolor": "tab:red", "alpha": 0.85, "edgecolor": "none"})
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    return out
