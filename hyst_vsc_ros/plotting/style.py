"""One look for every figure: rcParams, sizes, units and the helpers that place things.

Every figure function of :mod:`hyst_vsc_ros.plotting` is wrapped in :func:`styled`
(``matplotlib.rc_context`` with :data:`RC`), so the style applies to the figures of this
package only and never changes the caller's rcParams.  Sizes are chosen for print: a
figure is :data:`WIDTH` inches wide with 10 pt text, i.e. about 8 pt when scaled to the
width of an A4 page.
"""

from __future__ import annotations

import functools
import math
import textwrap
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

import matplotlib as mpl
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

__all__ = ["DPI", "RC", "SEGMENT_COLORS", "SEGMENT_MEANING", "WIDTH", "add_banner", "covered",
           "data_extents", "fixed_legend", "new_figure",
           "figure_legend", "plant_units", "quantity", "save", "segment_legend_label", "styled",
           "tidy_legends", "zoom_steady"]

#: Figure width [in]: 10 pt text prints at ~8 pt on an A4 page (8.27 in).
WIDTH = 10.0
#: Resolution of the written PNGs.
DPI = 130

#: rcParams of every figure of this package (applied with ``matplotlib.rc_context``).
RC: dict[str, Any] = {
    "font.size": 10,
    "axes.titlesize": 10.5,
    "axes.labelsize": 10,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "legend.fontsize": 8.5,
    "legend.framealpha": 0.92,
    "legend.borderaxespad": 0.4,
    "figure.titlesize": 11.5,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "lines.linewidth": 1.2,
    "axes.formatter.useoffset": False,  # 1e-16 differences read as 0, not "1e-16 + 0.3"
    "axes.formatter.limits": (-4, 5),
    "figure.constrained_layout.use": True,
    "savefig.dpi": DPI,
    "image.cmap": "viridis",
}

#: Colour of each segment code (the lines of eq. (3) and the law's labels).
SEGMENT_COLORS: dict[str, str] = {
    "i": "tab:purple", "b": "tab:blue", "r": "tab:green", "s": "tab:olive",
    "t": "tab:red", "l": "tab:orange", "blend": "tab:cyan", "hold": "black",
    "pd": "tab:pink", "smc": "tab:brown", "": "tab:gray",
}

#: What a segment code in the diagnostics means, for legends.
SEGMENT_MEANING: dict[str, str] = {
    "i": "i: v from line i",
    "b": "b: v from line b",
    "r": "r: v from line r",
    "s": "s: v from line s",
    "t": "t: v from line t",
    "l": "l: v from line l",
    "blend": "blend: inside |s| < ε, v mixes the s<0 and s>0 laws",
    "hold": "hold: last safe v kept (stale or infeasible)",
    "pd": "pd: PD baseline",
    "smc": "smc: classic SMC baseline",
    "": "no segment label",
    "?": "?: unknown segment code",
}

_UNITS: dict[str, dict[str, tuple[str, str]]] = {
    "one_link": {"x1": ("x1, link angle", "rad"), "x2": ("x2, angular velocity", "rad/s"),
                 "v": ("v, commanded torque", "N·m"), "u": ("u, actuator torque", "N·m")},
    "mass_spring_damper": {"x1": ("x1, position", "m"), "x2": ("x2, velocity", "m/s"),
                           "v": ("v, commanded force", "N"), "u": ("u, actuator force", "N")},
}

F = TypeVar("F", bound=Callable[..., Any])


def styled(func: F) -> F:
    """Run ``func`` (which builds and maybe saves a figure) inside the package style."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with mpl.rc_context(RC):
            return func(*args, **kwargs)

    return wrapper  # type: ignore[return-value]


def new_figure(height: float, width: float = WIDTH) -> Figure:
    """A ``Figure`` (no pyplot, no backend change) of the package's width, constrained
    layout on; call inside :func:`styled`."""
    return Figure(figsize=(width, height), layout="constrained")


def save(fig: Figure, out_png: str | Path) -> Path:
    """Write ``fig`` (parent directories made); return the path."""
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=DPI)
    return out


def add_banner(fig: Figure, text: str) -> None:
    """Write ``text`` in red on a white box in a band of its own at the top of ``fig``.

    The figure grows by the band's height; the title and the panels keep their size
    below it, so the warning covers no data.  Long lines are wrapped to the width.
    """
    size = 12.0
    per_line = max(20, int(fig.get_figwidth() * 72 / (0.56 * size)))
    lines: list[str] = []
    for line in text.splitlines():  # wrapped into lines of about equal length
        n = max(1, math.ceil(len(line) / per_line))
        lines.extend(textwrap.wrap(line, max(20, math.ceil(len(line) / n) + 6)) or [""])
    height = fig.get_figheight()
    band = (len(lines) * 1.25 * size + 18) / 72  # inches: the lines and the box's margin
    fig.set_figheight(height + band)
    top = height / (height + band)  # the fraction below the band
    panels = top
    title = fig.get_suptitle()
    if title:  # placed by hand: a layout engine would put it above the band
        heading = fig.suptitle(title, y=top - 4 / 72 / (height + band), va="top")
        heading.set_in_layout(False)
        rows = title.count("\n") + 1
        panels -= (rows * 1.4 * heading.get_fontsize() + 6) / 72 / (height + band)
    engine = fig.get_layout_engine()
    if engine is not None and "rect" in engine.get():
        engine.set(rect=(0.0, 0.0, 1.0, panels))
    else:  # a fixed layout (its top margin holds the title): the axes move down
        for ax in fig.axes:
            box = ax.get_position()
            ax.set_position((box.x0, box.y0 * top, box.width, box.height * top))
    fig.text(0.5, (1.0 + top) / 2, "\n".join(lines), ha="center", va="center",
             fontsize=size, color="red", zorder=10,
             bbox={"boxstyle": "round", "facecolor": "white", "edgecolor": "red"})


def plant_units(plant: str | Mapping[str, Any] | None = None,
                state_names: tuple[str, ...] = ()) -> dict[str, tuple[str, str]]:
    """(quantity, unit) of x1, x2, v, u for a plant model name, a run's config or the
    state names of a :class:`~hyst_vsc_ros.core.simulate.SimResult` (default one_link)."""
    if isinstance(plant, Mapping):
        params = plant.get("params", {}).get("plant", {})
        plant = params.get("plant.model")
    if plant is None and tuple(state_names) == ("position", "velocity"):
        plant = "mass_spring_damper"
    return _UNITS.get(str(plant or "one_link"), _UNITS["one_link"])


def quantity(units: Mapping[str, tuple[str, str]], name: str, prefix: str = "") -> str:
    """Axis label "quantity [unit]" of ``name`` in ``units``."""
    what, unit = units[name]
    return f"{prefix}{what} [{unit}]"


def zoom_steady(ax: Axes, t: np.ndarray, series: Sequence[np.ndarray], t_from: float,
                include: Sequence[float] = (), inset: bool = True,
                inset_kw: Sequence[Mapping[str, Any]] = ()) -> Axes | None:
    """Zoom the y axis of ``ax`` on the steady state when a transient dwarfs it.

    The steady state is every sample at t >= ``t_from`` (with the values ``include``,
    e.g. ±ε); when the whole record spans more than 4 times its range, the y axis shows
    it in its lower half and, with ``inset``, an inset in the upper right redraws the
    whole range of the transient (the ``series`` again, with ``inset_kw``).  Returns
    the inset, or None when the axis is left as it is.
    """
    t = np.asarray(t, dtype=float)
    ys = [np.asarray(y, dtype=float) for y in series]
    if not len(t) or not ys:
        return None
    late = t >= t_from
    steady = np.concatenate([y[late & np.isfinite(y)] for y in ys] + [np.asarray(include)])
    whole = np.concatenate([y[np.isfinite(y)] for y in ys] + [np.asarray(include)])
    if steady.size == 0 or whole.size == 0:
        return None
    lo, hi = float(steady.min()), float(steady.max())
    pad = max(0.15 * (hi - lo), 0.05 * max(abs(lo), abs(hi)), 1e-9)
    zl, zh = lo - pad, hi + pad
    if float(whole.max() - whole.min()) <= 4 * (zh - zl):
        return None
    frac = (t_from - t[0]) / (t[-1] - t[0]) if t[-1] > t[0] else 1.0
    ax.set_ylim(zl, zh + 1.2 * (zh - zl))
    if not inset or frac > 0.55:  # the caller says that the transient is off scale
        return None
    x0 = max(0.42, frac + 0.08)
    ins = ax.inset_axes((x0, 0.53, 0.97 - x0, 0.42))
    window = t <= min(t[-1], t[0] + 2.0 * (t_from - t[0]))
    kws = list(inset_kw) or [{}] * len(ys)
    for y, kw in zip(ys, kws, strict=False):
        ins.plot(t[window], y[window], **{k: v for k, v in kw.items() if k != "label"})
    ins.tick_params(labelsize=7)
    ins.set_title(f"whole range, first {t[window][-1] - t[0]:.2g} s", fontsize=8)
    ins.patch.set_alpha(0.95)
    return ins


def segment_legend_label(code: str, count: int) -> str:
    """Legend text of the (v, u) points of one segment code: the code, its meaning and
    how many control steps used it."""
    meaning = SEGMENT_MEANING.get(code, f"{code}: segment code")
    return f"{meaning} ({count} steps)"


# ---------------------------------------------------------------------- legends off the data
_INSIDE = ("upper right", "upper left", "lower right", "lower left", "center right",
           "center left", "upper center", "lower center")


def _densify(xy: np.ndarray, step: float = 3.0) -> np.ndarray:
    """Points every ``step`` pixels along a polyline (display coordinates; NaN breaks)."""
    xy = xy[np.all(np.isfinite(xy), axis=1)] if len(xy) else xy
    if len(xy) < 2:
        return xy
    d = np.diff(xy, axis=0)
    n = np.maximum(1, np.ceil(np.hypot(d[:, 0], d[:, 1]) / step)).astype(int)
    if n.max() == 1:
        return xy
    frac = np.concatenate([np.arange(k) / k for k in n])
    start = np.repeat(xy[:-1], n, axis=0)
    return np.vstack([start + np.repeat(d, n, axis=0) * frac[:, None], xy[-1:]])


def data_extents(ax: Axes) -> tuple[np.ndarray, list[Any]]:
    """What ``ax`` shows as data, in display coordinates: points (N, 2) sampled along its
    lines, at its markers and collections, and the boxes of its patches and images,
    all clipped to the axes (infinite guide lines ``axline`` are not data)."""
    from matplotlib.collections import LineCollection, PathCollection, QuadMesh
    from matplotlib.lines import AxLine
    from matplotlib.transforms import Bbox

    pts: list[np.ndarray] = []
    boxes: list[Any] = []
    for line in ax.get_lines():
        if not line.get_visible() or isinstance(line, AxLine):
            continue
        xy = line.get_transform().transform(np.asarray(line.get_xydata(), dtype=float))
        pts.append(_densify(xy) if line.get_linestyle() not in ("None", "", " ") else xy)
    for coll in ax.collections:
        if not coll.get_visible():
            continue
        if isinstance(coll, QuadMesh):
            boxes.append(coll.get_window_extent())
        elif isinstance(coll, PathCollection):
            off = np.asarray(coll.get_offsets(), dtype=float)
            if len(off):
                pts.append(coll.get_offset_transform().transform(off))
        elif isinstance(coll, LineCollection):
            for seg in coll.get_segments():
                pts.append(_densify(coll.get_transform().transform(seg)))
        else:  # fill_between and the like: their outlines
            for path in coll.get_paths():
                pts.append(_densify(coll.get_transform().transform(path.vertices)))
    for patch in ax.patches:
        if patch.get_visible():
            boxes.append(patch.get_window_extent())
    for image in ax.images:
        boxes.append(image.get_window_extent())
    for child in ax.child_axes:  # an inset hides what is under it: it counts as data
        if child.get_visible():
            boxes.append(child.get_window_extent())
    clip = ax.bbox
    allp = np.vstack(pts) if pts else np.empty((0, 2))
    inside = ((allp[:, 0] >= clip.x0) & (allp[:, 0] <= clip.x1) & (allp[:, 1] >= clip.y0)
              & (allp[:, 1] <= clip.y1)) if len(allp) else np.zeros(0, dtype=bool)
    clipped = [Bbox.intersection(b, clip) for b in boxes]
    return allp[inside], [b for b in clipped if b is not None and b.width > 0
                          and b.height > 0]


def covered(fig: Figure, box: Any, exclude: Any = None,
            extents: dict[Any, tuple[np.ndarray, list[Any]]] | None = None) -> int:
    """How many data points and boxes of ``fig``'s axes (``exclude`` left out) lie
    inside the display box ``box`` (shrunk by one pixel).

    ``extents``: a cache of :func:`data_extents` by axes, filled as needed, for callers
    that ask about several boxes while the layout stays the same.
    """
    from matplotlib.transforms import Bbox

    inner = Bbox.from_extents(box.x0 + 1, box.y0 + 1, box.x1 - 1, box.y1 - 1)
    extents = {} if extents is None else extents
    n = 0
    for ax in fig.get_axes():
        if ax is exclude or not ax.get_visible():
            continue
        if ax not in extents:
            extents[ax] = data_extents(ax)
        pts, boxes = extents[ax]
        if len(pts):
            n += int(np.sum((pts[:, 0] > inner.x0) & (pts[:, 0] < inner.x1)
                            & (pts[:, 1] > inner.y0) & (pts[:, 1] < inner.y1)))
        n += sum(1 for b in boxes if b.overlaps(inner))
    return n


def tidy_legends(fig: Figure, passes: int = 3) -> None:
    """Move every axes legend of ``fig`` off the data.

    A legend stays where it is when it covers nothing; else it takes the first location
    inside its axes that covers nothing, and failing that goes outside, right of its
    axes.  Moving a legend outside changes the layout, so this repeats (at most
    ``passes`` times) until no legend moves.  Call after everything is drawn.
    """
    for _ in range(passes):
        fig.draw_without_rendering()
        changed = outside = False
        extents: dict[Any, Any] = {}  # the data do not move until the next draw
        for ax in fig.get_axes():
            leg = ax.get_legend()
            if leg is None or getattr(leg, "_hyst_fixed", False):
                continue
            if not covered(fig, leg.get_window_extent(), extents=extents):
                continue
            changed = True
            for loc in _INSIDE:
                _set_loc(leg, loc)
                if not covered(fig, leg.get_window_extent(), extents=extents):
                    break
            else:
                leg.set_bbox_to_anchor((1.02, 1.0), transform=ax.transAxes)
                _set_loc(leg, "upper left")
                fixed_legend(leg)
                outside = True
        if not changed or not outside:
            return


def _set_loc(leg: Any, loc: str) -> None:
    if hasattr(leg, "set_loc"):  # matplotlib >= 3.8
        leg.set_loc(loc)
    else:  # the python3-matplotlib of Ubuntu 24.04 (3.6)
        leg._loc = leg.codes[loc]


def figure_legend(fig: Figure, handles: Sequence[Any], labels: Sequence[str] | None = None,
                  where: str = "lower center", ncols: int = 1, **kwargs: Any) -> Any:
    """A legend of the whole figure outside the axes (``"outside lower center"``, which
    constrained layout makes room for; matplotlib < 3.7 puts it at the figure's edge)."""
    labels = [h.get_label() for h in handles] if labels is None else list(labels)
    try:
        leg = fig.legend(handles, labels, loc=f"outside {where}", ncols=ncols, **kwargs)
    except ValueError:  # no "outside" locations before matplotlib 3.7
        leg = fig.legend(handles, labels, loc=where, ncols=ncols, **kwargs)
    return fixed_legend(leg)


def fixed_legend(leg: Any) -> Any:
    """Mark a legend placed outside on purpose: :func:`tidy_legends` leaves it."""
    leg._hyst_fixed = True
    return leg
