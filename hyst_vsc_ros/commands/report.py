"""``hyst-vsc report LOG [--compare LOG2]``: metrics, plots and a JSON summary of a run log.

LOG is a bag directory (or ``.mcap`` file) written by the recorder (a ROS run) or by
``hyst-vsc simulate`` (offline).  Writes ``report.png`` (the four panels of Fig. 3:
states, v, u, and the (v, u) plane with the TRUE characteristic from the log's
metadata) and ``report.json`` (the metrics of ``core.metrics`` and the run's configuration).
With ``--compare LOG2`` instead ``compare.png`` and ``compare.json``: both runs overlaid
and the differences of their states and metrics (e.g. a ROS run vs the offline run).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ..core.metrics import metrics_from_arrays
from ..io.bag_reader import BagError
from ..io.runlog import RunData, load_run
from ._common import fail, json_default, output_path


def run_metrics(run: RunData) -> dict[str, Any]:
    """The metrics of :mod:`hyst_vsc_ros.core.metrics` for a run read from a log."""
    m = metrics_from_arrays(run.t, run.x[:, 0], run.v, np.nan_to_num(run.u), s=run.s,
                            segment=run.segment, feasible=run.feasible,
                            params_true=run.true_hysteresis(), target=run.target())
    out = m.as_dict()
    out["stale_fraction"] = float(np.mean(run.stale)) if len(run.stale) else math.nan
    return out


def report(log: str | Path, out_dir: str | Path, *, force: bool = False,
           title: str = "") -> dict[str, Any]:
    """Write report.png and report.json for ``log`` into ``out_dir``; return the summary."""
    run = load_run(log)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    png = output_path(out_dir / "report.png", force)
    js = output_path(out_dir / "report.json", force)
    summary = {"log": str(log), "kind": run.kind, "recovered": run.recovered,
               "warnings": run.warnings, "metrics": run_metrics(run), "config": run.config}
    js.write_text(json.dumps(summary, indent=1, default=json_default))
    params = run.true_hysteresis()
    if params is not None:
        from ..plotting.figures import four_panel

        four_panel(run.arrays(), params, png, title=title or f"{run.kind} run: {log}")
    else:
        summary["warnings"].append("no TRUE hysteresis in the log: no plot")
    _print_metrics(summary["metrics"])
    for w in run.warnings:
        print(f"warning: {w}", file=sys.stderr)
    print(f"wrote {js}" + (f" and {png}" if params is not None else ""))
    return summary


def compare(log_a: str | Path, log_b: str | Path, out_dir: str | Path, *,
            force: bool = False) -> dict[str, Any]:
    """Side-by-side comparison of two logs: overlaid plot and state/metric differences."""
    a, b = load_run(log_a), load_run(log_b)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    png = output_path(out_dir / "compare.png", force)
    js = output_path(out_dir / "compare.json", force)
    t_end = min(a.t[-1], b.t[-1])
    grid = np.linspace(0.0, t_end, 501)
    diff = {}
    for j, name in enumerate(("x1", "x2")):
        xa = np.interp(grid, a.t, a.x[:, j])
        xb = np.interp(grid, b.t, b.x[:, j])
        diff[f"max_abs_diff_{name}"] = float(np.max(np.abs(xa - xb)))
    ma, mb = run_metrics(a), run_metrics(b)
    keys = [k for k in ma if isinstance(ma[k], (int, float)) and k in mb]
    summary = {"a": str(log_a), "b": str(log_b), "compared_until_s": float(t_end), **diff,
               "metrics": {k: {"a": ma[k], "b": mb[k]} for k in keys}}
    js.write_text(json.dumps(summary, indent=1, default=json_default))
    _compare_plot(a, b, png)
    print(f"{'metric':<20} {'A':>12} {'B':>12}")
    for k in ("settling_time", "final_error", "max_error_tail", "total_variation",
              "control_effort", "interior_fraction"):
        if k in ma:
            print(f"{k:<20} {ma[k]:>12.5g} {mb[k]:>12.5g}")
    print(f"max |x1_A - x1_B| = {diff['max_abs_diff_x1']:.3g} over {t_end:.2f} s")
    print(f"wrote {js} and {png}")
    return summary


def _compare_plot(a: RunData, b: RunData, png: Path) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 7), layout="constrained")
    axes = fig.subplots(2, 2).ravel()
    for run, style in ((a, "-"), (b, "--")):
        lab = f"{run.kind or 'log'}: {run.path.name}"
        axes[0].plot(run.t, run.x[:, 0], style, label=lab)
        axes[1].plot(run.t, run.x[:, 1], style, label=lab)
        axes[2].plot(run.t, run.v, style, lw=0.7, label=lab)
        axes[3].plot(run.t, run.u, style, lw=0.7, label=lab)
    for ax, title in zip(axes, ("(a) x1", "(b) x2", "(c) v", "(d) u"), strict=True):
        ax.set_title(title)
        ax.set_xlabel("t [s]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("comparison of two runs")
    fig.savefig(png, dpi=110)


def _print_metrics(m: dict[str, Any]) -> None:
    for k in ("settling_time", "final_error", "max_error_tail", "total_variation",
              "control_effort", "interior_fraction", "reaching_time", "stale_fraction"):
        if k in m:
            print(f"  {k:<18} {m[k]:.5g}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="hyst-vsc report", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("log", help="bag directory or .mcap file")
    ap.add_argument("--out", default=None, help="output directory (default: beside the log)")
    ap.add_argument("--compare", metavar="LOG2", default=None, help="second log to compare")
    ap.add_argument("--force", action="store_true", help="overwrite existing outputs")
    args = ap.parse_args(argv)
    log = Path(args.log)
    out = Path(args.out) if args.out else log.parent
    try:
        if args.compare:
            compare(log, args.compare, out, force=args.force)
        else:
            report(log, out, force=args.force)
    except (BagError, FileExistsError, ValueError) as err:
        return fail("hyst-vsc report", err)
    return 0


if __name__ == "__main__":
    sys.exit(main())
