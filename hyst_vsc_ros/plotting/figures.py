"""Figures of Section 5: the Fig. 3 four-panel run, the Fig. 4 boundary-layer comparison,
the comparison of two runs and a Monte Carlo summary.

Matplotlib is used through ``matplotlib.figure.Figure`` (no pyplot, no global backend
change), so the functions work headless and inside ROS processes; the look is that of
:mod:`hyst_vsc_ros.plotting.style`.  Each ``*_figure`` function returns the figure, its
namesake without the suffix writes it and returns the path.

Runs are given as a :class:`~hyst_vsc_ros.core.simulate.SimResult` or as a mapping of
arrays with at least ``t``, ``x`` (K × n), ``v``, ``u`` and optionally ``s`` and
``segment`` (e.g. ``SimResult.to_dict()`` or arrays read back from a log).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from ..core.hysteresis import HysteresisParams
from ..core.metrics import settling_time as _settling_time
from . import style
from .style import SEGMENT_COLORS, add_banner, quantity, styled

__all__ = ["SEGMENT_COLORS", "Marks", "add_banner", "compare_boundary_layer",
           "compare_boundary_layer_figure", "compare_runs", "compare_runs_figure",
           "four_panel", "four_panel_figure", "montecarlo_summary",
           "montecarlo_summary_figure"]


@dataclass(frozen=True)
class Marks:
    """What the time panels mark: the set point, the boundary layer and the settling.

    ``x_ref`` the set point of x1; ``epsilon`` the boundary-layer width ε (|s| <= ε
    shaded); ``lam`` λ of s = x2 + λ (x1 - x_ref), used when the run has no ``s``;
    ``settling_time`` (default: computed from x1 with ``band``, as core.metrics does);
    ``plant`` the plant model (units of the axes).
    """

    x_ref: float = 0.0
    epsilon: float | None = None
    lam: float | None = None
    settling_time: float | None = None
    band: float = 0.02
    plant: str | None = None

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> Marks:
        """The marks of a run from its logged configuration (``RunData.config``)."""
        params = config.get("params", {})
        ctrl, plant = params.get("controller", {}), params.get("plant", {})

        def num(key: str) -> float | None:
            try:
                return float(ctrl[key])
            except (KeyError, TypeError, ValueError):
                return None

        return cls(x_ref=num("x_ref") or 0.0, epsilon=num("epsilon"), lam=num("lambda"),
                   plant=plant.get("plant.model"))


def _arrays(run: Any) -> dict[str, np.ndarray]:
    """t, x (K × n), v, u, s (or None) and segment (str array) of a SimResult or mapping."""
    get = run.get if isinstance(run, Mapping) else lambda k, d=None: getattr(run, k, d)
    missing = [k for k in ("t", "x", "v", "u") if get(k) is None]
    if missing:
        raise KeyError(f"run data lacks {missing}; need t, x, v, u (segment optional)")
    t = np.asarray(get("t"), dtype=float)
    x = np.asarray(get("x"), dtype=float)
    x = x[:, None] if x.ndim == 1 else x
    seg = get("segment")
    seg = np.full(len(t), "", dtype=object) if seg is None else np.asarray(seg).astype(str)
    s = get("s")
    return {"t": t, "x": x, "v": np.asarray(get("v"), dtype=float),
            "u": np.asarray(get("u"), dtype=float), "segment": seg,
            "s": None if s is None else np.asarray(s, dtype=float)}


def _draw_characteristic(params: HysteresisParams, ax: Axes,
                         v_lim: tuple[float, float], letters: bool = True) -> None:
    """The TRUE characteristic, one legend entry for it, its lines named on the plot."""
    from ..core.hysteresis import SEGMENTS
    from .loop import _segment_points, plot_characteristic

    plot_characteristic(params, ax=ax, v_range=v_lim, legend=False)
    for artist in [*ax.get_lines(), *ax.collections]:
        artist.set_label("_nolegend_")
    if not letters:
        return
    reach = 0.4 * (params.v3 - params.v4)  # half lines: named this far from their corner
    for seg in SEGMENTS:
        (va, ua), (vb, ub) = _segment_points(params, seg, *v_lim)
        if seg == "s":
            va = vb = params.v3 + reach
            ua = ub = params.line("s", va)
        elif seg == "i":
            va = vb = params.v4 - reach
            ua = ub = params.line("i", va)
        ax.annotate(seg, (0.5 * (va + vb), 0.5 * (ua + ub)), xytext=(-9, 3),
                    textcoords="offset points", fontsize=9, fontstyle="italic",
                    color=SEGMENT_COLORS[seg], fontweight="bold", annotation_clip=True)


def _scatter_segments(ax: Axes, v: np.ndarray, u: np.ndarray, seg: np.ndarray,
                      legend: bool) -> None:
    ok = np.isfinite(v) & np.isfinite(u)
    for label in dict.fromkeys(seg[ok].tolist()):
        mask = ok & (seg == label)
        ax.scatter(v[mask], u[mask], s=12, marker="o", edgecolors="black", linewidths=0.3,
                   color=SEGMENT_COLORS.get(label, "tab:gray"),
                   label=style.segment_legend_label(label, int(mask.sum())) if legend
                   else None, zorder=3)


def _vu_panel(ax: Axes, data: Mapping[str, Any], params: HysteresisParams, title: str,
              units: Mapping[str, tuple[str, str]], zoom: bool = True) -> None:
    """Characteristic and the (v_k, u_k) used, coloured by segment.

    With ``zoom`` the panel shows the loop (corners ± 75 % of its width) and an inset
    the whole range, when some points fall outside the zoomed view.
    """
    p = params
    v, u, seg = data["v"], data["u"], data["segment"]
    fin = np.isfinite(v) & np.isfinite(u)
    v_lim = (float(np.min(v[fin])), float(np.max(v[fin]))) if fin.any() else (p.v4, p.v3)
    full = (min(v_lim[0], p.v4) - 0.5, max(v_lim[1], p.v3) + 0.5)
    ax.set_xlabel(quantity(units, "v"))
    ax.set_ylabel(quantity(units, "u"))
    _draw_characteristic(params, ax, full)
    _scatter_segments(ax, v, u, seg, legend=True)
    if zoom:
        pad_v = 0.75 * (p.v3 - p.v4)
        u_lo, u_hi = min(p.u4, p.u2), max(p.u3, p.u1)
        pad_u = 0.75 * (u_hi - u_lo)
        box_v = (p.v4 - pad_v, p.v3 + pad_v)
        box_u = (u_lo - pad_u, u_hi + pad_u)
        outside = int(np.sum(fin & ((v < box_v[0]) | (v > box_v[1]) | (u < box_u[0])
                                    | (u > box_u[1]))))
        if outside:
            inset = ax.inset_axes((0.67, 0.03, 0.31, 0.23))
            _draw_characteristic(params, inset, full, letters=False)
            _scatter_segments(inset, v[fin], u[fin], seg[fin], legend=False)
            for text in list(inset.texts):  # corner names: unreadable at this size
                text.remove()
            inset.set_xlabel("")
            inset.set_ylabel("")
            inset.tick_params(labelsize=7)
            inset.set_title(f"whole range ({outside} of {int(fin.sum())} points)",
                            fontsize=7.5)
            ax.set_xlim(*box_v)
            ax.set_ylim(*box_u)
    ax.set_title(title)


def _vu_legend(fig: Figure, axes: Sequence[Axes]) -> None:
    """One legend under the figure for the (v, u) panels: the characteristic, its
    corners and every segment code shown, with its meaning (codes merged over panels)."""
    from matplotlib.lines import Line2D

    handles: list[Any] = [
        Line2D([], [], color="0.35", lw=3, label="TRUE characteristic: lines i b r s t l "
               "(eq. 3), dashed beyond"),
        Line2D([], [], color="black", marker="o", ls="none", label="corners P1..P4")]
    seen: dict[str, Any] = {}
    for ax in axes:
        for coll in ax.collections:
            label = coll.get_label()
            if label and not label.startswith("_"):
                code = label.split(":")[0]
                seen.setdefault(code, (coll, label))
    for coll, _label in seen.values():
        handles.append(coll)
    labels = [h.get_label() for h in handles]
    if len(axes) > 1:  # step counts differ per panel: say which panel
        labels = [lab.rsplit(" (", 1)[0] if " steps)" in lab else lab for lab in labels]
    style.figure_legend(fig, handles, labels, ncols=2, markerscale=1.5)


def _time_panel(ax: Axes, t: np.ndarray, series: Sequence[tuple[np.ndarray, dict[str, Any]]],
                ylabel: str, title: str, t_settle: float) -> None:
    """Time series on ``ax``, zoomed on the steady state (after ``t_settle``, or the
    second half) with the transient in an inset; the settling time as a dotted line."""
    for y, kw in series:
        ax.plot(t, y, **kw)
    if len(t):
        t_from = t_settle if math.isfinite(t_settle) else t[0] + 0.5 * (t[-1] - t[0])
        ins = style.zoom_steady(ax, t, [y for y, _ in series], t_from,
                                inset_kw=[kw for _, kw in series])
        if ins is not None:
            title += ": steady state; inset: transient"
    if math.isfinite(t_settle):
        ax.axvline(t_settle, color="tab:green", ls=":", lw=1.2)
    ax.set_title(title)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)


def _settling(d: Mapping[str, Any], marks: Marks) -> float:
    if marks.settling_time is not None:
        return float(marks.settling_time)
    if len(d["t"]) < 2:
        return math.nan
    return _settling_time(d["t"], d["x"][:, 0] - marks.x_ref, marks.band)


def _states_panel(ax: Axes, d: Mapping[str, Any], names: Sequence[str],
                  units: Mapping[str, tuple[str, str]], marks: Marks, t_settle: float) -> None:
    for j in range(d["x"].shape[1]):
        key = f"x{j + 1}"
        name = names[j] if j < len(names) else key
        unit = units[key][1] if key in units else ""
        ax.plot(d["t"], d["x"][:, j], label=f"{name} [{unit}]" if unit else name)
    ax.axhline(marks.x_ref, color="black", ls="--", lw=0.9,
               label=f"x_ref = {marks.x_ref:g} {units['x1'][1]}")
    if math.isfinite(t_settle):
        ax.axvline(t_settle, color="tab:green", ls=":", lw=1.2,
                   label=f"settled at {t_settle:.3g} s ({100 * marks.band:g} % band)")
    elif len(d["t"]):
        ax.plot([], [], " ", label="not settled within the run")
    ax.set_title("(a) states")
    ax.set_ylabel(f"x1 [{units['x1'][1]}], x2 [{units['x2'][1]}]")
    ax.legend(loc="upper right")


def _s_panel(ax: Axes, d: Mapping[str, Any], units: Mapping[str, tuple[str, str]],
             marks: Marks, t_settle: float) -> None:
    s = d["s"]
    unit = units["x2"][1]
    ax.plot(d["t"], s, color="tab:purple", lw=0.9, label="s")
    eps = marks.epsilon
    band: tuple[float, ...] = ()
    if eps is not None and eps > 0:
        ax.axhspan(-eps, eps, color="tab:cyan", alpha=0.25, lw=0,
                   label=f"boundary layer |s| ≤ ε = {eps:g}")
        band = (-eps, eps)
    else:
        ax.plot([], [], " ", label="ε = 0: no boundary layer")
    t = d["t"]
    if len(t):
        t_from = t_settle if math.isfinite(t_settle) else t[0] + 0.5 * (t[-1] - t[0])
        if style.zoom_steady(ax, t, [s], t_from, include=band, inset=False) is None and (
                ax.get_ylim()[1] < np.nanmax(s)):
            ax.plot([], [], " ", label=f"s(0) = {s[0]:.3g} off scale")
    if math.isfinite(t_settle):
        ax.axvline(t_settle, color="tab:green", ls=":", lw=1.2)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"s = x2 + λ e [{unit}]")
    ax.legend(loc="upper right")


def _time_vu_axes(fig: Figure, with_s: bool) -> tuple[Axes, Axes | None, Axes, Axes, Axes]:
    gs = fig.add_gridspec(2, 2)
    if with_s:
        sub = gs[0, 0].subgridspec(2, 1, height_ratios=(1.6, 1.0))
        ax_a = fig.add_subplot(sub[0])
        ax_s = fig.add_subplot(sub[1], sharex=ax_a)
    else:
        ax_a, ax_s = fig.add_subplot(gs[0, 0]), None
    return (ax_a, ax_s, fig.add_subplot(gs[0, 1]), fig.add_subplot(gs[1, 0]),
            fig.add_subplot(gs[1, 1]))


@styled
def four_panel_figure(result_or_arrays: Any, params_true: HysteresisParams, title: str = "",
                      zoom: bool = True, banner: str = "", marks: Marks | None = None) -> Figure:
    """The figure of :func:`four_panel`."""
    d = _arrays(result_or_arrays)
    marks = marks or Marks()
    names = getattr(result_or_arrays, "state_names", None) or ()
    units = style.plant_units(marks.plant, tuple(names))
    if d["s"] is None and marks.lam is not None and d["x"].shape[1] >= 2:
        d["s"] = d["x"][:, 1] + marks.lam * (d["x"][:, 0] - marks.x_ref)
    t_settle = _settling(d, marks)
    fig = style.new_figure(8.8)
    ax_a, ax_s, ax_b, ax_c, ax_d = _time_vu_axes(fig, d["s"] is not None)
    _states_panel(ax_a, d, ("x1", "x2"), units, marks, t_settle)
    if ax_s is not None:
        ax_a.set_xlabel("t [s]")
        _s_panel(ax_s, d, units, marks, t_settle)
    else:
        ax_a.set_xlabel("t [s]")
    _time_panel(ax_b, d["t"], [(d["v"], {"color": "tab:blue", "lw": 0.8})],
                quantity(units, "v"), "(b) actuator input v", t_settle)
    if np.isfinite(d["u"]).any():
        _time_panel(ax_c, d["t"], [(d["u"], {"color": "tab:red", "lw": 0.8})],
                    quantity(units, "u"), "(c) plant input u", t_settle)
    else:
        _time_panel(ax_c, d["t"], [], quantity(units, "u"), "(c) plant input u: unknown",
                    t_settle)
    _vu_panel(ax_d, d, params_true, "(d) (v, u) points used, by segment code", units, zoom)
    _vu_legend(fig, [ax_d])
    if title:
        fig.suptitle(title)
    if banner:
        add_banner(fig, banner)
    style.tidy_legends(fig)
    return fig


def four_panel(result_or_arrays: Any, params_true: HysteresisParams, out_png: str | Path,
               title: str = "", zoom: bool = True, banner: str = "",
               marks: Marks | None = None) -> Path:
    """The layout of Fig. 3: (a) states with x_ref, the settling time and s with its
    boundary layer |s| <= ε, (b) v, (c) u, (d) the (v, u) plane.

    (b) and (c) get a symmetric-log axis when the transient dwarfs the steady state.
    Panel (d) draws the TRUE characteristic and marks every (v_k, u_k) used, coloured by
    the segment the law reported, each code explained in the legend (``zoom``: the loop
    region, with an inset of the whole range when points fall outside it).  ``banner``:
    a warning in red above the panels (:func:`add_banner`).
    ``marks``: set point, ε, λ, plant (default x_ref = 0, no boundary layer shown).
    Returns the path written.
    """
    fig = four_panel_figure(result_or_arrays, params_true, title, zoom, banner, marks)
    return style.save(fig, out_png)


@styled
def compare_boundary_layer_figure(res_with: Any, res_without: Any,
                                  params_true: HysteresisParams, title: str = "",
                                  labels: Sequence[str] = ("with boundary layer",
                                                           "without boundary layer"),
                                  zoom: bool = True, marks: Marks | None = None) -> Figure:
    """The figure of :func:`compare_boundary_layer`."""
    a, b = _arrays(res_with), _arrays(res_without)
    marks = marks or Marks()
    units = style.plant_units(marks.plant, tuple(getattr(res_with, "state_names", ()) or ()))
    fig = style.new_figure(8.4)
    (ax_a, ax_b), (ax_c, ax_d) = fig.subplots(2, 2)
    # the switching run first, thin and light: the smooth run is drawn over it
    ax_a.plot(b["t"], b["x"][:, 0], color="tab:orange", lw=1.0, alpha=0.8, label=labels[1])
    ax_a.plot(a["t"], a["x"][:, 0], color="tab:blue", lw=1.6, ls="--", label=labels[0])
    ax_a.axhline(marks.x_ref, color="black", ls=":", lw=0.9,
                 label=f"x_ref = {marks.x_ref:g} {units['x1'][1]}")
    ax_a.set_title("(a) x1")
    ax_a.set_ylabel(quantity(units, "x1"))
    _time_panel(ax_b, a["t"], [(b["v"], {"color": "tab:orange", "lw": 0.5, "alpha": 0.6,
                                         "label": labels[1], "zorder": 2}),
                               (a["v"], {"color": "tab:blue", "lw": 1.4, "label": labels[0],
                                         "zorder": 3})],
                quantity(units, "v"), "(b) v (curves as in (a))", _settling(a, marks))
    ax_a.set_xlabel("t [s]")
    ax_a.legend(loc="upper right")  # (b) has the same two curves: one legend for both
    _vu_panel(ax_c, a, params_true, f"(c) {labels[0]}", units, zoom)
    _vu_panel(ax_d, b, params_true, f"(d) {labels[1]}", units, zoom)
    _vu_legend(fig, [ax_c, ax_d])
    if title:
        fig.suptitle(title)
    style.tidy_legends(fig)
    return fig


def compare_boundary_layer(res_with: Any, res_without: Any, params_true: HysteresisParams,
                           out_png: str | Path, title: str = "",
                           labels: Sequence[str] = ("with boundary layer",
                                                    "without boundary layer"),
                           zoom: bool = True, marks: Marks | None = None) -> Path:
    """The comparison of Fig. 4: (a) x1, (b) v of both runs (the ε > 0 run drawn over the
    chattering one); (c) the (v, u) points with the boundary layer, (d) without it (they
    sit on the loop boundary)."""
    fig = compare_boundary_layer_figure(res_with, res_without, params_true, title, labels,
                                        zoom, marks)
    return style.save(fig, out_png)


def _difference(ax: Axes, t: np.ndarray, diffs: Sequence[tuple[str, np.ndarray, str]],
                title: str) -> None:
    peak = 0.0
    for name, dy, unit in diffs:
        fin = dy[np.isfinite(dy)]
        m = float(np.max(np.abs(fin))) if fin.size else math.nan
        peak = max(peak, m) if math.isfinite(m) else peak
        ax.plot(t, dy, lw=0.8, label=f"{name}: max |B - A| = {m:.3g} {unit}")
    ax.axhline(0.0, color="black", lw=0.6)
    if peak == 0.0:
        ax.set_ylim(-1.0, 1.0)
        ax.text(0.5, 0.62, "B - A = 0 at every compared step", transform=ax.transAxes,
                ha="center", va="center", fontsize=10, color="0.25")
    ax.set_title(title)
    ax.set_xlabel("t [s]")
    ax.legend(loc="lower right")


@styled
def compare_runs_figure(a: Mapping[str, Any], b: Mapping[str, Any],
                        labels: Sequence[str] = ("A", "B"), title: str = "",
                        banner: str = "", plant: str | None = None,
                        x_ref: float = 0.0) -> Figure:
    """The figure of :func:`compare_runs`."""
    da, db = _arrays(a), _arrays(b)
    t_settle = _settling(da, Marks(x_ref=x_ref))
    units = style.plant_units(plant)
    fig = style.new_figure(10.0)
    axes = fig.subplots(3, 2, sharex=True)
    names = (("x1", lambda d: d["x"][:, 0]), ("x2", lambda d: d["x"][:, 1]),
             ("v", lambda d: d["v"]), ("u", lambda d: d["u"]))
    styles = ({"ls": "-", "lw": 1.0, "color": "tab:blue", "label": f"A: {labels[0]}"},
              {"ls": "--", "lw": 1.0, "color": "tab:orange", "label": f"B: {labels[1]}"})
    for ax, (name, get), letter in zip(axes[:2].ravel(), names, "abcd", strict=True):
        if name in ("v", "u"):  # chattering inputs: zoom on the steady state
            same = len(da["t"]) == len(db["t"]) and np.array_equal(da["t"], db["t"])
            yb = get(db) if same else np.interp(da["t"], db["t"], get(db))
            _time_panel(ax, da["t"], [(get(da), styles[0]), (yb, styles[1])],
                        quantity(units, name), f"({letter}) {name}", t_settle)
        else:
            ax.plot(da["t"], get(da), **styles[0])
            ax.plot(db["t"], get(db), **styles[1])
            ax.set_title(f"({letter}) {name}")
            ax.set_ylabel(quantity(units, name))
    handles = axes[0, 0].get_lines()[:2]
    style.figure_legend(fig, handles)
    t_end = min(da["t"][-1], db["t"][-1])
    keep = da["t"] <= t_end
    t = da["t"][keep]

    def diff(get: Any) -> np.ndarray:
        return np.interp(t, db["t"], get(db)) - get(da)[keep]

    _difference(axes[2, 0], t, [(n, diff(g), units[n][1]) for n, g in names[:2]],
                "(e) difference of the states, B - A")
    _difference(axes[2, 1], t, [(n, diff(g), units[n][1]) for n, g in names[2:]],
                "(f) difference of the inputs, B - A")
    axes[2, 0].set_ylabel(f"B - A [{units['x1'][1]}, {units['x2'][1]}]")
    axes[2, 1].set_ylabel(f"B - A [{units['v'][1]}]")
    for ax in axes[:2].ravel():
        ax.set_xlabel("t [s]")
        ax.tick_params(labelbottom=True)
    fig.suptitle(title or "comparison of two runs")
    if banner:
        add_banner(fig, banner)
    style.tidy_legends(fig)
    return fig


def compare_runs(a: Mapping[str, Any], b: Mapping[str, Any], out_png: str | Path,
                 labels: Sequence[str] = ("A", "B"), title: str = "", banner: str = "",
                 plant: str | None = None, x_ref: float = 0.0) -> Path:
    """Two runs overlaid -- (a) x1, (b) x2, (c) v, (d) u -- and their differences B - A
    on A's time grid up to the shorter run's end ((e) states, (f) inputs; a difference
    of exactly zero is shown and said as such).  ``labels`` name the runs (file,
    overrides, ROS/offline); ``banner`` as in :func:`four_panel`; ``x_ref`` the set
    point (A's settling time marks where the steady state begins)."""
    return style.save(compare_runs_figure(a, b, labels, title, banner, plant, x_ref), out_png)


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


#: Axis label of each Monte Carlo metric: its quantity and its unit, or the quantity
#: (x1, v, u) of :func:`~hyst_vsc_ros.plotting.style.plant_units` whose unit it has.
METRIC_LABELS: dict[str, tuple[str, str]] = {
    "settling_time": ("settling time (2 % band)", "s"),
    "final_error": ("final error |x1(T) - x_ref|", "x1"),
    "max_error_tail": ("max |x1 - x_ref| over the last 1 s", "x1"),
    "interior_fraction": ("steps with (v, u) inside the loop", "fraction"),
    "total_variation": ("chattering: total variation of v, Σ|Δv|", "v"),
    "control_effort": ("control effort ∫|u| dt", "u·s"),
    "reaching_time": ("reaching time of s = 0", "s"),
    "mean_interior_depth": ("mean depth inside the loop", "u"),
}


def metric_label(name: str, units: Mapping[str, tuple[str, str]]) -> str:
    """Axis label "quantity [unit]" of a metric, in the units of a plant."""
    what, key = METRIC_LABELS.get(name, (name, ""))
    if key == "u·s":
        unit = f"{units['u'][1]}·s"
    else:
        unit = units[key][1] if key in ("x1", "v", "u") else key
    return f"{what} [{unit}]" if unit else what


@styled
def montecarlo_summary_figure(mc_or_runs: Any, title: str = "",
                              metrics: Sequence[str] = ("settling_time", "final_error",
                                                        "interior_fraction",
                                                        "total_variation"),
                              bins: int = 30,
                              log: Sequence[str] = ("total_variation",),
                              plant: str | None = None) -> Figure:
    """The figure of :func:`montecarlo_summary`."""
    units = style.plant_units(plant)
    cols = max(1, min(2, len(metrics)))
    rows = math.ceil(len(metrics) / cols)
    fig = style.new_figure(3.3 * rows + 0.6)
    axes = np.atleast_1d(fig.subplots(rows, cols)).ravel()
    for ax, name in zip(axes, metrics, strict=False):
        vals = _column(mc_or_runs, name)
        fin = vals[np.isfinite(vals)]
        if len(fin):
            edges: Any = bins
            # a log axis only over more than a decade: narrower ranges read better linear
            if name in log and np.all(fin > 0) and fin.max() > 10 * fin.min():
                edges = np.geomspace(fin.min(), fin.max(), bins + 1)
                ax.set_xscale("log")
            else:
                ax.xaxis.set_major_locator(MaxNLocator(nbins=5))
            ax.hist(fin, bins=edges, color="tab:blue", alpha=0.8, label="runs")
            ax.axvline(float(np.median(fin)), color="k", ls="--", lw=1,
                       label=f"median {np.median(fin):.4g}")
            ax.legend(loc="upper right")
        ax.yaxis.set_major_locator(MaxNLocator(nbins=5, integer=True))
        bad = len(vals) - len(fin)
        ax.set_title(f"{name} (n = {len(vals)}" + (f", {bad} not finite: not binned)"
                                                    if bad else ")"))
        ax.set_xlabel(metric_label(name, units))
        ax.set_ylabel("runs [count]")
    for ax in axes[len(metrics):]:
        ax.set_visible(False)
    rate = getattr(mc_or_runs, "success_rate", None)
    head = title or "Monte Carlo"
    fig.suptitle(head + (f" - success rate {100 * rate:.1f} %" if rate is not None else ""))
    style.tidy_legends(fig)
    return fig


def montecarlo_summary(mc_or_runs: Any, out_png: str | Path, title: str = "",
                       metrics: Sequence[str] = ("settling_time", "final_error",
                                                 "interior_fraction", "total_variation"),
                       bins: int = 30, log: Sequence[str] = ("total_variation",),
                       plant: str | None = None) -> Path:
    """Histograms of Monte Carlo metrics (a MonteCarloResult or a list of run records).

    Non-finite values (e.g. runs that never settle) are not binned; their count is given
    in the panel title.  The success rate is in the figure title when known.  Metrics
    named in ``log`` get log-spaced bins and a log axis when their values are > 0 and
    span more than a decade.  ``plant``: the plant model, for the units (default the
    one-link robot).
    """
    fig = montecarlo_summary_figure(mc_or_runs, title, metrics, bins, log, plant)
    return style.save(fig, out_png)
