"""Picture of a robustness certificate: per law and estimator, the worst trajectories.

One column per group (law / working-point estimator).  Top: the envelope
max |x1 - x_ref| over ALL runs of the group (grey) and the error of its worst runs (by
``max_error_tail``), floored at 1e-3 of the success tolerance (the dashed line).
Bottom: the actuator input v and output u of the worst run.  A red banner names the
groups of Theorem 3.1 and Lemma 3.1 with failures (the baselines' failures show as red
column titles).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..studies.certify import SLIDING, Certificate

__all__ = ["certificate_figure"]


def certificate_figure(cert: Certificate, out_png: str | Path, title: str = "") -> Path:
    """Draw ``cert`` into ``out_png`` (PNG); returns the path."""
    groups = list(cert.groups.values())
    if not groups:
        raise ValueError("the certificate has no runs to draw")
    fig = Figure(figsize=(3.6 * len(groups) + 0.6, 6.4), layout="constrained")
    axes = fig.subplots(2, len(groups), squeeze=False, sharex="col")
    for j, g in enumerate(groups):
        ax = axes[0, j]
        floor = cert.tail_tol * 1e-3
        if g.t is not None and g.envelope is not None:
            env = np.where(np.isfinite(g.envelope), g.envelope, np.nan)
            ax.plot(g.t, np.maximum(env, floor), color="0.6", lw=3.0, alpha=0.6,
                    label=f"max over all {g.n} runs")
        for k, w in enumerate(g.worst_runs):
            ax.plot(w["t"], np.maximum(np.abs(w["e"]), floor), lw=1.0,
                    label=f"worst {k + 1}: {w['source']} x0={tuple(w['x0'])} "
                          f"ref={w['x_ref']:g}")
        ax.axhline(cert.tail_tol, color="k", ls="--", lw=0.8, label="success tolerance")
        ax.set_yscale("log")
        ax.set_title(f"{g.label}: {100 * g.success_rate:.1f} % of {g.n}",
                     color="tab:red" if g.n_success < g.n else "black", fontsize=10)
        ax.legend(fontsize=6, loc="upper right")
        if j == 0:
            ax.set_ylabel("|x1 - x_ref| [rad]")
        ax = axes[1, j]
        if g.worst_runs:
            w = g.worst_runs[0]
            ax.plot(w["t"], w["v"], lw=0.8, label="v (command)")
            ax.plot(w["t"], w["u"], lw=0.8, label="u (actuator output)")
            ax.legend(fontsize=6, loc="upper right")
        ax.set_xlabel("t [s]")
        if j == 0:
            ax.set_ylabel("worst run: v, u")
    failed = [f"{g.label} ({g.n - g.n_success}/{g.n})" for g in groups
              if g.n_success < g.n and g.law in SLIDING]
    head = title or "robustness certificate"
    head += (f"\n{cert.plan.design} design over {len(cert.plan.factors)} factors: "
             f"{cert.plan.n_vertices} vertices, {cert.plan.n_random} random draws, nominal; "
             f"{cert.duration:g} s per run")
    fig.suptitle(head, fontsize=10)
    if failed:
        fig.text(0.5, 0.5, "FAILURES of the paper's laws: " + ", ".join(failed),
                 ha="center", va="center", fontsize=11, color="white",
                 bbox={"facecolor": "tab:red", "alpha": 0.85, "edgecolor": "none"})
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    return out
