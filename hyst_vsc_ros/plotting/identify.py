"""The figure of ``hyst-vsc identify``: the record in the (v, u) plane and the residuals.

Left: every sample, coloured by the line it was used for (grey: interior, or left out
near a corner), the identified characteristic, and with a box the loops of its
vertices (thin grey: every parameter set of the box lies between them in each
parameter).  Right: u minus the output of the identified map over time, with the noise
bound.  A long record is drawn thinned, never cut: in the (v, u) plane one sample per
occupied cell of a grid finer than the pixels (per colour), over time the minimum and
maximum of each pixel column (:func:`envelope`), so every extreme is drawn.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..core.hysteresis import HysteresisParams
from ..core.identify import LINES, Identification
from ..core.identify_path import SEGMENT_LABELS
from .figures import SEGMENT_COLORS, add_banner
from .loop import plot_characteristic
from .style import save

__all__ = ["envelope", "identify_figure", "thin_plane"]

#: Cells per axis of the thinning grid of the (v, u) plane (finer than its pixels).
_PLANE_CELLS = 1200
#: Columns of the envelope of a series over time (about the panel's width in pixels).
_COLUMNS = 1500


def thin_plane(x: np.ndarray, y: np.ndarray, cells: int = _PLANE_CELLS,
               span: tuple[float, float, float, float] | None = None) -> np.ndarray:
    """Indices of the first sample in each occupied cell of a ``cells`` x ``cells`` grid
    over ``span`` = (x_lo, x_hi, y_lo, y_hi) (default: the points' own range)."""
    if len(x) == 0:
        return np.zeros(0, dtype=int)
    x_lo, x_hi, y_lo, y_hi = span or (x.min(), x.max(), y.min(), y.max())
    ix = np.clip(((x - x_lo) / max(x_hi - x_lo, 1e-300) * cells).astype(int), 0, cells - 1)
    iy = np.clip(((y - y_lo) / max(y_hi - y_lo, 1e-300) * cells).astype(int), 0, cells - 1)
    _, first = np.unique(ix * cells + iy, return_index=True)
    return np.sort(first)


def envelope(t: np.ndarray, y: np.ndarray, columns: int = _COLUMNS
             ) -> tuple[np.ndarray, np.ndarray]:
    """``(t, y)`` reduced to the minimum and maximum of each of ``columns`` chunks, in
    time order: the same drawn envelope as every point, at a fraction of the points."""
    n = len(y)
    if n <= 2 * columns:
        return t, y
    edges = np.linspace(0, n, columns + 1).astype(int)
    lo = np.minimum.reduceat(y, edges[:-1])
    hi = np.maximum.reduceat(y, edges[:-1])
    return np.repeat(t[edges[:-1]], 2), np.column_stack([lo, hi]).ravel()


def _loop_polyline(p: HysteresisParams, v_lo: float, v_hi: float) -> tuple[list[float],
                                                                          list[float]]:
    vs = [v_lo, p.v4, p.v2, p.v3, v_hi, p.v3, p.v1, p.v4, v_lo]
    us = [p.m_i * v_lo + p.c_i, p.u4, p.u2, p.u3, p.m_s * v_hi + p.c_s, p.u3, p.u1, p.u4,
          p.m_i * v_lo + p.c_i]
    return vs, us


def identify_figure(t: np.ndarray, v: np.ndarray, u: np.ndarray, ident: Identification,
                    out_png: str | Path, title: str = "", banner: str = "",
                    truth: HysteresisParams | None = None,
                    base_rho: dict[str, float] | None = None) -> Path:
    """Write the figure (module docstring) to ``out_png``; returns the path.

    With a box and ``base_rho`` (the base file's rho per parameter) a third panel
    compares the box's half widths with those bounds.
    """
    # a fixed layout: constrained layout costs a second pass over every text (a third
    # of the figure's time)
    fig = Figure(figsize=(14, 7.5))
    grid = fig.add_gridspec(2, 2, width_ratios=[1.25, 1], height_ratios=[1.3, 1],
                            left=0.055, right=0.985, bottom=0.075, top=0.905,
                            wspace=0.16, hspace=0.32)
    ax = fig.add_subplot(grid[:, 0])
    ax_r = fig.add_subplot(grid[0, 1])
    ax_b = fig.add_subplot(grid[1, 1])
    seg, used = ident.segment, ident.used
    span = (float(v.min()), float(v.max()), float(u.min()), float(u.max()))
    dots = {"ls": "", "marker": ".", "ms": 2.0}

    def thinned(sel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        vs, us = v[sel], u[sel]
        keep = thin_plane(vs, us, span=span)
        return vs[keep], us[keep]

    ax.plot(*thinned(~used), color="0.7", zorder=1,
            label="not used (interior, or near a corner)", **dots)
    for name in LINES:
        sel = used & (seg == SEGMENT_LABELS.index(name))
        ax.plot(*thinned(sel), color=SEGMENT_COLORS[name], zorder=6, mec="black", mew=0.1,
                label=f"used for {name} ({len(ident.samples(name))})", **dots)
    v_lo, v_hi = float(v.min()), float(v.max())
    if ident.box is not None:
        box = ident.uncertainty_box()
        for k, p in enumerate(box.vertices(24, seed=0)):
            bv, bu = _loop_polyline(p, v_lo, v_hi)
            ax.plot(bv, bu, color="0.35", lw=0.5, alpha=0.5, zorder=3,
                    label="loops of the box's vertices" if k == 0 else None)
    plot_characteristic(ident.estimate, ax=ax, v_range=(v_lo, v_hi), legend=False)
    if truth is not None:
        tv, tu = _loop_polyline(truth, v_lo, v_hi)
        ax.plot(tv, tu, color="black", lw=1.0, ls=":", zorder=4, label="TRUE (from the log)")
    ax.set_xlabel("v, actuator input [input units]")
    ax.set_ylabel("u, actuator output [output units]")
    ax.set_title("record in the (v, u) plane and the identified characteristic")
    ax.legend(loc="upper left", fontsize=7, markerscale=3, framealpha=0.9)
    ax_r.plot(*envelope(t, ident.residual), lw=0.6, color="tab:blue",
              label="u - identified map")
    if ident.noise is not None:
        for sign in (-1, 1):
            ax_r.axhline(sign * ident.noise, color="tab:red", lw=1, ls="--",
                         label="noise bound ±delta" if sign > 0 else None)
    ax_r.set_xlabel("t [s]")
    ax_r.set_ylabel("residual [output units]")
    rms = float(np.sqrt(np.mean(ident.residual ** 2)))
    ax_r.set_title(f"residual over time (rms {rms:.3g}, max |.| "
                   f"{float(np.max(np.abs(ident.residual))):.3g})")
    ax_r.grid(True, alpha=0.3)
    ax_r.legend(loc="upper right", fontsize=8)
    if ident.box is not None:
        names = list(ident.box)
        half = [0.5 * (ident.box[k][1] - ident.box[k][0]) for k in names]
        x = np.arange(len(names))
        ax_b.bar(x - 0.2, half, width=0.4, color="tab:blue", label="identified half width")
        if base_rho:
            ax_b.bar(x + 0.2, [base_rho.get(k, np.nan) for k in names], width=0.4,
                     color="0.6", label="rho of the base file")
        ax_b.set_yscale("log")
        ax_b.set_xticks(x, names)
        ax_b.set_ylabel("half width [parameter units]")
        ax_b.set_title("the guaranteed box")
        ax_b.grid(True, axis="y", alpha=0.3)
        ax_b.legend(fontsize=8)
    else:
        ax_b.axis("off")
        ax_b.text(0.5, 0.5, "no --noise bound: no guaranteed box", ha="center",
                  va="center", transform=ax_b.transAxes)
    if title:
        fig.suptitle(title)
    if banner:
        add_banner(fig, banner)
    return save(fig, out_png)
