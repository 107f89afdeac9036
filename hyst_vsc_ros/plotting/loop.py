"""Drawing of the extended-hysteresis characteristic (Section 2.1) and of exact input paths.

:func:`plot_characteristic` draws the six lines r, l, t, b, s, i (solid on their segments
of the loop, thin dashed beyond), the corners P1..P4 and optionally the worst-case
corner intervals of an uncertainty box; :func:`plot_path` draws the exact path of
:func:`hyst_vsc_ros.core.hysteresis_path.exact_path`; :func:`time_inset` the samples
v_k, u_k.  The command is ``hyst-vsc plot-loop`` (:mod:`hyst_vsc_ros.commands.plot_loop`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..core.hysteresis import SEGMENTS, ExtendedHysteresis, HysteresisParams
from ..core.hysteresis_path import exact_path
from ..core.uncertainty import UncertaintyBox

__all__ = [
    "SEGMENT_COLORS",
    "default_v_range",
    "line_label",
    "loop_figure",
    "plot_characteristic",
    "plot_path",
    "time_inset",
]

#: Colour of each line (the same as the segment colours of ``plotting.figures``).
SEGMENT_COLORS: dict[str, str] = {
    "i": "tab:purple", "b": "tab:blue", "r": "tab:green",
    "s": "tab:olive", "t": "tab:red", "l": "tab:orange",
}

_CORNER_OFFSETS = {"P1": (-16, 6), "P2": (8, -14), "P3": (8, -4), "P4": (-20, -12)}


# ---------------------------------------------------------------------- geometry helpers
def _g(x: float) -> str:
    return f"{x:.4g}"


def _affine(m: float, c: float) -> str:
    """'m v + c' written compactly."""
    if m == 0.0:
        return _g(c)
    head = "v" if m == 1.0 else f"{_g(m)} v"
    if c == 0.0:
        return head
    return f"{head} {'-' if c < 0 else '+'} {_g(abs(c))}"


def line_label(params: HysteresisParams, segment: str) -> str:
    """Legend text of one line of eq. (3) with the numbers of ``params``."""
    p = params
    if segment in ("r", "l"):
        m, c = getattr(p, f"m_{segment}"), getattr(p, f"c_{segment}")
        inner = "v" if c == 0 else f"v {'-' if c > 0 else '+'} {_g(abs(c))}"
        return f"{segment}: u = {_g(m)} ({inner})"
    m, c = p.slope_offset(segment)
    return f"{segment}: u = {_affine(m, c)}"


def _segment_points(p: HysteresisParams, segment: str, v_lo: float, v_hi: float):
    """End points of the part of a line that belongs to the characteristic."""
    c = p.corners()
    if segment == "i":
        return (min(v_lo, p.v4), p.line("i", min(v_lo, p.v4))), c["P4"]
    if segment == "s":
        return c["P3"], (max(v_hi, p.v3), p.line("s", max(v_hi, p.v3)))
    return {"b": (c["P4"], c["P2"]), "r": (c["P2"], c["P3"]),
            "t": (c["P1"], c["P3"]), "l": (c["P4"], c["P1"])}[segment]


def default_v_range(params: HysteresisParams,
                    box: UncertaintyBox | None = None) -> tuple[float, float]:
    """The loop with a margin of 35 % of its width (and the box's worst corners)."""
    lo, hi = params.v4, params.v3
    if box is not None:
        bounds = box.corner_bounds()
        lo = min(lo, min(b[0] for b in bounds.values()))
        hi = max(hi, max(b[1] for b in bounds.values()))
    width = hi - lo
    pad = 0.35 * width if width > 1e-9 else 0.5
    return lo - pad, hi + pad


# ---------------------------------------------------------------------- drawing
def plot_characteristic(params: HysteresisParams, ax: Any = None,
                        v_range: tuple[float, float] | None = None,
                        box: UncertaintyBox | None = None, *, legend: bool = True) -> Any:
    """Draw the characteristic of ``params`` on ``ax`` (a new figure if None); return ax.

    Each of the six lines of eq. (3) is solid and labelled on its segment of the loop
    (s and i from the corners to the ends of ``v_range``) and continues as a thin dashed
    line (``axline``: it does not change the axis limits).  The corners P1..P4 are marked.
    With ``box`` the worst-case corner abscissas [v̲_j, v̄_j] of the uncertainty box are
    drawn as horizontal bars through the nominal corners.
    """
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(8, 6), layout="constrained")
        ax.set_title("Extended hysteresis characteristic (Section 2.1)")
    p = params
    v_lo, v_hi = default_v_range(p, box) if v_range is None else v_range
    for seg in SEGMENTS:
        color = SEGMENT_COLORS[seg]
        m, _ = p.slope_offset(seg)
        (va, ua), (vb, ub) = _segment_points(p, seg, v_lo, v_hi)
        # anchored on the segment: axline adds its anchor point to the data limits
        ax.axline((va, ua), slope=m, color=color, lw=0.8, ls=(0, (5, 4)), alpha=0.45,
                  zorder=1)
        ax.plot([va, vb], [ua, ub], color=color, lw=3.2, solid_capstyle="round",
                label=line_label(p, seg), zorder=2)
    corners = p.corners()
    ax.scatter([x[0] for x in corners.values()], [x[1] for x in corners.values()],
               s=30, color="black", zorder=5, label="corners P1..P4")
    for name, (v, u) in corners.items():
        ax.annotate(name, (v, u), xytext=_CORNER_OFFSETS[name], textcoords="offset points",
                    fontsize=10, fontweight="bold", zorder=6)
    if box is not None:
        n = box.nominal
        bounds = box.corner_bounds()
        for k, name in enumerate(("v1", "v2", "v3", "v4")):
            lo, hi = bounds[name]
            v_hat, u_hat = getattr(n, name), getattr(n, "u" + name[1])
            ax.errorbar([v_hat], [u_hat], xerr=[[v_hat - lo], [hi - v_hat]], fmt="none",
                        ecolor="0.25", elinewidth=6, alpha=0.3, capsize=5, capthick=1.5,
                        zorder=3, label="worst-case corner range (box)" if k == 0 else None)
    ax.axhline(0.0, color="0.6", lw=0.6, zorder=0)
    ax.axvline(0.0, color="0.6", lw=0.6, zorder=0)
    if not ax.get_xlabel():
        ax.set_xlabel("v (actuator input)")
    if not ax.get_ylabel():
        ax.set_ylabel("u (actuator output)")
    ax.grid(True, alpha=0.3)
    ax.margins(0.04)
    if legend:
        ax.legend(loc="upper left", fontsize=8, framealpha=0.9)
    return ax


def plot_path(params: HysteresisParams, v_signal: Sequence[float] | np.ndarray, ax: Any = None,
              v0: float | None = None, u0: float | None = None, *, project: bool = False,
              cmap: str | None = "viridis", color: str = "black", label: str = "path",
              colorbar: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Draw the exact path of the actuator under ``v_signal``; return its vertices (v, u).

    With ``cmap`` the path is coloured by sample index (and a colour bar is added when
    ``colorbar``); otherwise it is drawn in ``color``.  Start and end are marked.
    """
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(8, 6), layout="constrained")
    pv, pu, pk = exact_path(params, v_signal, v0, u0, project=project)
    if cmap is None or len(pv) < 2:
        ax.plot(pv, pu, color=color, lw=1.3, label=label, zorder=4)
    else:
        from matplotlib.collections import LineCollection

        pts = np.column_stack([pv, pu])
        segs = np.stack([pts[:-1], pts[1:]], axis=1)
        lc = LineCollection(segs, cmap=cmap, linewidths=1.3, zorder=4, label=label)
        lc.set_array(pk[1:].astype(float))
        ax.add_collection(lc, autolim=True)
        ax.autoscale_view()
        if colorbar:
            ax.figure.colorbar(lc, ax=ax, label="input sample k", pad=0.01)
    ax.plot([pv[0]], [pu[0]], marker="o", ms=7, mfc="white", mec="black", ls="none",
            zorder=6, label="start")
    ax.plot([pv[-1]], [pu[-1]], marker="s", ms=6, color="black", ls="none", zorder=6,
            label="end")
    return pv, pu


def time_inset(ax: Any, params: HysteresisParams, signal: np.ndarray,
               v0: float | None, u0: float | None) -> None:
    """Small panel (lower right, where a loop has no points) with v_k and u_k."""
    act = ExtendedHysteresis(params, v0=float(signal[0]) if v0 is None else v0, u0=u0,
                             project=True)
    u = act.run(signal)
    inset = ax.inset_axes((0.63, 0.05, 0.35, 0.25))
    k = np.arange(1, len(signal) + 1)
    inset.plot(k, signal, color="0.2", lw=1.0, label="v_k")
    inset.plot(k, u, color="tab:red", lw=1.0, label="u_k")
    inset.set_xlabel("sample k", fontsize=7, labelpad=1)
    inset.tick_params(labelsize=6)
    inset.grid(True, alpha=0.3)
    inset.legend(fontsize=6, loc="upper right", ncols=2, framealpha=0.8)
    inset.patch.set_alpha(0.92)


def loop_figure(params: HysteresisParams, signal: np.ndarray | None = None, *,
                box: UncertaintyBox | None = None, v0: float | None = None,
                u0: float | None = None, label: str = "path", inset: bool = True,
                title: str = "", unit: str = "N·m") -> Any:
    """The figure of ``hyst-vsc plot-loop``: the characteristic (with ``box``), the exact
    path under ``signal`` coloured by sample and, with ``inset``, v_k and u_k over k;
    ``unit`` of v and u (N·m for the Section 5 robot).

    Raises :class:`~hyst_vsc_ros.core.hysteresis.HysteresisError` for a signal the
    actuator cannot take.
    """
    from . import style

    @style.styled
    def draw() -> Any:
        fig = style.new_figure(7.0)
        ax = fig.subplots()
        v_range = default_v_range(params, box)
        if signal is not None:
            v_range = (min(v_range[0], float(np.min(signal))),
                       max(v_range[1], float(np.max(signal))))
        ax.set_xlabel(f"v, actuator input [{unit}]")
        ax.set_ylabel(f"u, actuator output [{unit}]")
        plot_characteristic(params, ax, v_range=v_range, box=box, legend=False)
        if signal is not None:
            plot_path(params, signal, ax, v0=v0, u0=u0, project=True, label=label)
            if inset:
                time_inset(ax, params, signal, v0, u0)
        ax.set_title(title)
        ax.legend(loc="upper left", framealpha=0.9)
        style.tidy_legends(fig)
        return fig

    return draw()
