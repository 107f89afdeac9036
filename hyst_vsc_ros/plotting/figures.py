"""Figures of Section 5: the Fig. 3 four-panel run, the Fig. 4 boundary-layer comparison
and a Monte Carlo summary.

Matplotlib is used through ``matplotlib.figure.Figure`` (Agg canvas, no pyplot, no global
backend change), so the functions work headless and inside ROS processes.

Runs are given as a :class:`~hyst_vsc_ros.core.simulate.SimResult` or as a mapping of
arrays with at least ``t``, ``x`` (K × n), ``v``, ``u`` and optionally ``segment``
(e.g. ``SimResult.to_dict()`` or arrays read back from a log).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..core.hysteresis import HysteresisParams

__all__ = ["SEGMENT_COLORS", "add_banner", "compare_boundary_layer", "four_panel",
           "montecarlo_summary"]

#: Colour of each segment label in the (v, u) panels.
SEGMENT_COLORS: dict[str, str] = {
    "i": "tab:purple", "b": "tab:blue", "r": "tab:green", "s": "tab:olive",
    "t": "tab:red", "l": "tab:orange", "blend": "tab:cyan", "hold": "black",
    "pd": "tab:pink", "smc": "tab:brown", "": "tab:gray",
}


def _arrays(run: Any) -> dict[str, np.ndarray]:
    """t, x (K × n), v, u and segment (str array) of a SimResult or a mapping."""
    get = run.get if isinstance(run, Mapping) else lambda k, d=None: getattr(run, k, d)
    missing = [k for k in ("t", "x", "v", "u") if get(k) is None]
    if missing:
        raise KeyError(f"run data lacks {missing}; need t, x, v, u (segment optional)")
    t = np.asarray(get("t"), dtype=float)
    x = np.asarray(get("x"), dtype=float)
    x = x[:, None] if x.ndim == 1 else x
    seg = get("segment")
    seg = np.full(len(t), "", dtype=object) if seg is None else np.asarray(seg).astype(str)
    return {"t": t, "x": x, "v": np.asarray(get("v"), dtype=float),
            "u": np.asarray(get("u"), dtype=float), "segment": seg}


def _draw_loop_fallback(params: HysteresisParams, ax: Axes, v_lim: tuple[float, float]) -> None:
    """Simple characteristic: the loop P4-P2-P3-P1 and the half lines s, i."""
    p = params
    lo, hi = min(v_lim[0], p.v4 - 0.5), max(v_lim[1], p.v3 + 0.5)
    loop_v = [p.v4, p.v2, p.v3, p.v1, p.v4]
    loop_u = [p.u4, p.u2, p.u3, p.u1, p.u4]
    ax.plot(loop_v, loop_u, color="0.3", lw=1.2, label="characteristic")
    ax.plot([p.v3, hi], [p.u3, p.m_s * hi + p.c_s], color="0.3", lw=1.2)
    ax.plot([lo, p.v4], [p.m_i * lo + p.c_i, p.u4], color="0.3", lw=1.2)


def _draw_characteristic(params: HysteresisParams, ax: Axes,
                         v_lim: tuple[float, float]) -> None:
    try:  # imported lazily: plotting/loop.py is optional for this module
        from .loop import plot_characteristic
    except ImportError:
        _draw_loop_fallback(params, ax, v_lim)
        return
    plot_characteristic(params, ax=ax, v_range=v_lim, legend=False)


def _scatter_segments(ax: Axes, v: np.ndarray, u: np.ndarray, seg: np.ndarray,
                      legend: bool) -> None:
    for label in dict.fromkeys(seg.tolist()):
        mask = seg == label
        ax.scatter(v[mask], u[mask], s=12, marker="o", edgecolors="black", linewidths=0.3,
                   color=SEGMENT_COLORS.get(label, "tab:gray"),
                   label=f"{label or 'unlabelled'} ({int(mask.sum())})" if legend else None,
                   zorder=3)


def _vu_panel(ax: Axes, data: Mapping[str, np.ndarray], params: HysteresisParams,
              title: str, zoom: bool = True) -> None:
    """Characteristic and the (v_k, u_k) used, coloured by segment.

    With ``zoom`` the panel shows the loop (corners ± 75 % of its width) and an inset
    the whole range, when some points fall outside the zoomed view.
    """
    p = params
    v, u, seg = data["v"], data["u"], data["segment"]
    if len(v):
        v_lim = (float(np.min(v)), float(np.max(v)))
    else:
        v_lim = (p.v4, p.v3)
    full = (min(v_lim[0], p.v4) - 0.5, max(v_lim[1], p.v3) + 0.5)
    _draw_characteristic(params, ax, full)
    _scatter_segments(ax, v, u, seg, legend=True)
    ax.set_xlabel("v")
    ax.set_ylabel("u")
    ax.grid(True, alpha=0.3)
    if zoom:
        pad_v = 0.75 * (p.v3 - p.v4)
        u_lo, u_hi = min(p.u4, p.u2), max(p.u3, p.u1)
        pad_u = 0.75 * (u_hi - u_lo)
        box_v = (p.v4 - pad_v, p.v3 + pad_v)
        box_u = (u_lo - pad_u, u_hi + pad_u)
        outside = int(np.sum((v < box_v[0]) | (v > box_v[1]) | (u < box_u[0]) | (u > box_u[1])))
        if outside:
            inset = ax.inset_axes((0.62, 0.05, 0.36, 0.36))
            _draw_characteristic(params, inset, full)
            _scatter_segments(inset, v, u, seg, legend=False)
            for text in list(inset.texts):  # corner names: unreadable at this size
                text.remove()
            inset.set_xlabel("")
            inset.set_ylabel("")
            inset.tick_params(labelsize=6)
            inset.set_title("full range", fontsize=7)
            ax.set_xlim(*box_v)
            ax.set_ylim(*box_u)
            title += f"\n({outside} of {len(v)} points outside this view, see inset)"
    ax.set_title(title)
    ax.legend(fontsize=7, loc="upper left", markerscale=1.5)


def _save(fig: Figure, out_png: str | Path) -> Path:
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    return out


def four_panel(result_or_arrays: Any, params_true: HysteresisParams, out_png: str | Path,
               title: str = "", zoom: bool = True, banner: str = "") -> Path:
    """The layout of Fig. 3: (a) states, (b) v, (c) u, (d) the (v, u) plane.

    Panel (d) draws the TRUE characteristic and marks every (v_k, u_k) used, coloured by
    the segment the law reported (``zoom``: the loop region, with an inset of the whole
    range when points fall outside it).  ``banner``: a warning written in red across
    the figure (data that cannot be trusted).  Returns the path written.
    """
    d = _arrays(result_or_arrays)
    names = getattr(result_or_arrays, "state_names", None) or ()
    fig = Figure(figsize=(11, 8), layout="constrained")
    (ax_a, ax_b), (ax_c, ax_d) = fig.subplots(2, 2)
    for j in range(d["x"].shape[1]):
        ax_a.plot(d["t"], d["x"][:, j], label=names[j] if j < len(names) else f"x{j + 1}")
    ax_a.set_title("(a) states")
    ax_a.set_xlabel("t [s]")
    ax_a.legend(fontsize=8)
    ax_b.plot(d["t"], d["v"], color="tab:blue", lw=0.8)
    ax_b.set_title("(b) actuator input v")
    ax_b.set_xlabel("t [s]")
    ax_c.plot(d["t"], d["u"], color="tab:red", lw=0.8)
    ax_c.set_title("(c) plant input u")
    ax_c.set_xlabel("t [s]")
    for ax in (ax_a, ax_b, ax_c):
        ax.grid(True, alpha=0.3)
    _vu_panel(ax_d, d, params_true, "(d) points of the characteristic used", zoom)
    if title:
        fig.suptitle(title)
    if banner:
        add_banner(fig, banner)
    return _save(fig, out_png)


def add_banner(fig: Figure, text: str) -> None:
    """Write ``text`` in red on a white box across the middle of ``fig``."""
    fig.text(0.5, 0.5, text, ha="center", va="center", fontsize=13, color="red",
             wrap=True, zorder=10,
             bbox={"boxstyle": "round", "facecolor": "white", "edgecolor": "red",
                   "alpha": 0.92})


def compare_boundary_layer(res_with: Any, res_without: Any, params_true: HysteresisParams,
                           out_png: str | Path, title: str = "",
                           labels: Sequence[str] = ("with boundary layer",
                                                    "without boundary layer"),
                           zoom: bool = True) -> Path:
    """The comparison of Fig. 4: (a) x1, (b) v of both runs; (c) the (v, u) points with
    the boundary layer, (d) without it (they sit on the loop boundary)."""
    a, b = _arrays(res_with), _arrays(res_without)
    fig = Figure(figsize=(11, 8), layout="constrained")
    (ax_a, ax_b), (ax_c, ax_d) = fig.subplots(2, 2)
    for data, lab, style in ((a, labels[0], "-"), (b, labels[1], "--")):
        ax_a.plot(data["t"], data["x"][:, 0], style, label=lab)
        ax_b.plot(data["t"], data["v"], style, lw=0.8, label=lab)
    ax_a.set_title("(a) x1")
    ax_b.set_title("(b) v")
    for ax in (ax_a, ax_b):
        ax.set_xlabel("t [s]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    _vu_panel(ax_c, a, params_true, f"(c) {labels[0]}", zoom)
    _vu_panel(ax_d, b, params_true, f"(d) {labels[1]}", zoom)
    if title:
        fig.suptitle(title)
    return _save(fig, out_png)


def _column(runs: Any, name: str) -> np.ndarray:
    if hasattr(runs, "column"):
        return np.asarray(runs.column(name), dtype=float)
    out = []
    for r in runs:
        try:
            out.append(float(r.get(name, math.nan)))
        except (TypeError, ValueError):
            out.append(math.nan)
    return np.array(out)


def montecarlo_summary(mc_or_runs: Any, out_png: str | Path, title: str = "",
                       metrics: Sequence[str] = ("settling_time", "final_error",
                                                 "interior_fraction", "total_variation"),
                       bins: int = 30, log: Sequence[str] = ("total_variation",)) -> Path:
    """Histograms of Monte Carlo metrics (a MonteCarloResult or a list of run records).

    Non-finite values (e.g. runs that never settle) are not binned; their count is given
    in the panel title.  The success rate is in the figure title when known.  Metrics
    named in ``log`` get log-spaced bins and a log axis (when all their values are > 0).
    """
    cols = max(1, min(2, len(metrics)))
    rows = math.ceil(len(metrics) / cols)
    fig = Figure(figsize=(5.5 * cols, 3.8 * rows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols)).ravel()
    for ax, name in zip(axes, metrics, strict=False):
        vals = _column(mc_or_runs, name)
        fin = vals[np.isfinite(vals)]
        if len(fin):
            edges: Any = bins
            if name in log and np.all(fin > 0) and fin.max() > fin.min():
                edges = np.geomspace(fin.min(), fin.max(), bins + 1)
                ax.set_xscale("log")
            ax.hist(fin, bins=edges, color="tab:blue", alpha=0.8)
            ax.axvline(float(np.median(fin)), color="k", ls="--", lw=1, label="median")
            ax.legend(fontsize=8)
        bad = len(vals) - len(fin)
        ax.set_title(f"{name} (n={len(vals)}" + (f", {bad} non-finite)" if bad else ")"))
        ax.grid(True, alpha=0.3)
    for ax in axes[len(metrics):]:
        ax.set_visible(False)
    rate = getattr(mc_or_runs, "success_rate", None)
    head = title or "Monte Carlo"
    fig.suptitle(head + (f" - success rate {100 * rate:.1f} %" if rate is not None else ""))
    return _save(fig, out_png)
