"""Picture of a robustness certificate: per law and estimator, the worst trajectories.

Up to three groups (law / working-point estimator) a row.  Top: the envelope
max |x1 - x_ref| over ALL runs of the group (grey) and the error of its worst runs (by
``max_error_tail``), floored at 1e-3 of the success tolerance (the dashed line).
Bottom: the actuator input v and output u of the worst run.  A red banner names the
groups of Theorem 3.1 and Lemma 3.1 with failures (the baselines' failures show as red
column titles).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ..studies.certify import SLIDING, Certificate
from . import style

__all__ = ["certificate_figure", "certificate_figure_object"]

_WORST_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown")


def _describe(w: dict) -> str:
    x0 = ", ".join(f"{float(x):g}" for x in w["x0"])
    return f"{w['source']}, x0 = ({x0}), x_ref = {float(w['x_ref']):g}"


@style.styled
def certificate_figure_object(cert: Certificate, title: str = "") -> Figure:
    """The figure of :func:`certificate_figure`."""
    groups = list(cert.groups.values())
    if not groups:
        raise ValueError("the certificate has no runs to draw")
    cols = min(3, len(groups))
    rows = math.ceil(len(groups) / cols)
    fig = style.new_figure(4.3 * rows + 1.3)
    axes = fig.subplots(2 * rows, cols, squeeze=False)
    floor = cert.tail_tol * 1e-3
    n_worst = 0
    for j, g in enumerate(groups):
        r, c = divmod(j, cols)
        ax, ax_vu = axes[2 * r, c], axes[2 * r + 1, c]
        if g.t is not None and g.envelope is not None:
            env = np.where(np.isfinite(g.envelope), g.envelope, np.nan)
            ax.plot(g.t, np.maximum(env, floor), color="0.6", lw=3.0, alpha=0.6)
        for k, w in enumerate(g.worst_runs):
            ax.plot(w["t"], np.maximum(np.abs(w["e"]), floor), lw=1.0,
                    color=_WORST_COLORS[k % len(_WORST_COLORS)])
            n_worst = max(n_worst, k + 1)
        ax.axhline(cert.tail_tol, color="k", ls="--", lw=0.8)
        ax.set_yscale("log")
        ax.set_title(f"{g.label}: {100 * g.success_rate:.3g} % of {g.n} succeed",
                     color="tab:red" if g.n_success < g.n else "black")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("|x1 - x_ref| [rad]")
        if g.worst_runs:
            w = g.worst_runs[0]
            ax_vu.plot(w["t"], w["v"], lw=0.9, color="0.15")
            ax_vu.plot(w["t"], w["u"], lw=0.9, color="tab:red")
            ax_vu.set_title(f"worst: {_describe(w)}", fontsize=8.5)
        ax_vu.set_xlabel("t [s]")
        ax_vu.set_ylabel("v, u [N·m]")
    for j in range(len(groups), rows * cols):
        r, c = divmod(j, cols)
        axes[2 * r, c].set_visible(False)
        axes[2 * r + 1, c].set_visible(False)
    handles = [Line2D([], [], color="0.6", lw=3.0, alpha=0.6,
                      label="max |x1 - x_ref| over all runs of the group"),
               *[Line2D([], [], color=_WORST_COLORS[k], lw=1.0,
                        label=f"worst {k + 1} (by max error over the tail)")
                 for k in range(n_worst)],
               Line2D([], [], color="k", ls="--", lw=0.8,
                      label=f"success tolerance {cert.tail_tol:g} rad"),
               Line2D([], [], color="0.15", lw=0.9, label="v, command of the worst run"),
               Line2D([], [], color="tab:red", lw=0.9, label="u, actuator output of it")]
    style.figure_legend(fig, handles, ncols=3)
    failed = [f"{g.label} ({g.n - g.n_success}/{g.n})" for g in groups
              if g.n_success < g.n and g.law in SLIDING]
    head = title or "robustness certificate"
    head += (f"\n{cert.plan.design} design over {len(cert.plan.factors)} factors: "
             f"{cert.plan.n_vertices} vertices, {cert.plan.n_random} random draws, nominal; "
             f"{cert.duration:g} s per run; errors floored at {floor:g} rad")
    fig.suptitle(head)
    if failed:
        style.add_banner(fig, "FAILURES of the paper's laws: " + ", ".join(failed))
    return fig


def certificate_figure(cert: Certificate, out_png: str | Path, title: str = "") -> Path:
    """Draw ``cert`` into ``out_png`` (PNG); returns the path."""
    return style.save(certificate_figure_object(cert, title), out_png)
