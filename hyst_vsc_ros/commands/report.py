"""``hyst-vsc report LOG [--compare LOG2]``: metrics, plots and a JSON summary of a run log.

LOG is a bag directory (or ``.mcap`` file) written by the recorder (a ROS run) or by
``hyst-vsc simulate`` (offline).  Writes ``report.png`` (the four panels of Fig. 3:
states, v, u, and the (v, u) plane with the TRUE characteristic from the log's
metadata) and ``report.json`` (the closed-loop metrics and the run's configuration).
With ``--compare LOG2`` instead ``compare.png`` and ``compare.json``: both runs overlaid
and the differences of their states and metrics (e.g. a ROS run vs the offline run).

Each command is paired with the actuator state that answered it, at any offset
between the two topics.  When that pairing fails, u is neither plotted nor reported:
the metrics that need u are null, ``pairing.ok`` is false in the JSON, the PNG
carries a red banner, and the exit code is 1.  A recovered (truncated) log is named
on stderr and in the PNG title.  A run that is incomplete (its steps span less than its
planned duration, or the recorder's run-end record says it was interrupted or a node
failed) or degraded is named on stderr, in the JSON (``complete``, ``completeness``)
and in a banner of the PNG.  Exit codes: 0 done, 1 u could not be paired,
2 bad input (nothing written).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ..argtypes import output_dir
from ..core.metrics import metrics_from_arrays
from ..io.bag import BagError
from ..io.runlog import RunData, load_run
from ._common import command_parser, json_text, output_path

#: Logs with more steps than this get a line on stderr once read: what is done next
#: (the metrics and the plot of a 60 s log take about 8 s).
STATUS_STEPS = 10_000
#: Metrics computed from u: null when the log's u cannot be trusted.
U_METRICS = ("control_effort", "interior_fraction", "mean_interior_depth")


def _metrics(run: RunData, rows: slice | np.ndarray) -> dict[str, Any]:
    return metrics_from_arrays(
        run.t[rows], run.x[rows, 0], run.v[rows], run.u[rows], s=run.s[rows],
        segment=run.segment[rows], feasible=run.feasible[rows],
        params_true=run.true_hysteresis(), target=run.target()).as_dict()


def run_metrics(run: RunData) -> dict[str, Any]:
    """Closed-loop metrics of a run read from a log.

    The metrics of u (:data:`U_METRICS`) are null when the pairing of commands and
    actuator states failed, and are taken over the paired steps only (``u_span_s``)
    when some steps were logged outside the actuator's recording.
    """
    out = _metrics(run, slice(None))
    out["stale_fraction"] = float(np.mean(run.stale)) if len(run.stale) else math.nan
    paired = run.paired
    if not run.pairing.get("ok", False) or not paired.any():
        out.update(dict.fromkeys(U_METRICS))
    elif not paired.all():
        rows = np.flatnonzero(paired)
        span = _metrics(run, slice(int(rows[0]), int(rows[-1]) + 1))
        out.update({k: span[k] for k in U_METRICS})
        out["u_span_s"] = [float(run.t[rows[0]]), float(run.t[rows[-1]])]
    return out


def _banner(run: RunData) -> str:
    """The plot's warning: u not paired, an incomplete or degraded run, steps at which
    the controller held its command ("" if none)."""
    parts = []
    if not run.pairing.get("ok", False):
        parts.append(f"u NOT SHOWN: commands and actuator states cannot be paired\n"
                     f"({run.pairing.get('reason', 'unknown')})")
    if run.completeness.get("banner"):
        parts.append(run.completeness["banner"])
    if run.held:
        parts.append(run.held)
    return "\n".join(parts)


def _overrides(run: RunData) -> str:
    """The run's ``--set`` overrides as ``--set k=v ...`` ("" when none)."""
    sets = run.config.get("overrides") or {}
    return " ".join(f"--set {k}={v}" for k, v in sets.items())


def _label(run: RunData) -> str:
    """How a run is named in a plot: its log, ROS or offline, its file and overrides."""
    source = str(run.config.get("source", ""))
    if source.startswith("ros:"):  # the namespace of a recorded run; the root says nothing
        source = "" if source in ("ros:", "ros:/") else f"namespace {source[4:]}"
    else:
        source = Path(source).name
    what = ", ".join(x for x in (run.kind or "log", source, _overrides(run)) if x)
    return f"{run.path} ({what})"


def _title(run: RunData, title: str) -> str:
    title = title or f"{run.kind} run: {run.path}"
    sets = _overrides(run)
    if sets and sets not in title:
        title += f" {sets}"
    return f"RECOVERED (truncated) log - {title}" if run.recovered else title


def report(log: str | Path, out_dir: str | Path, *, force: bool = False,
           title: str = "") -> dict[str, Any]:
    """Write report.png and report.json for ``log`` into ``out_dir``; return the summary."""
    out_dir = Path(out_dir)
    png = output_path(out_dir / "report.png", force)  # checked before the log is read
    js = output_path(out_dir / "report.json", force)
    run = load_run(log)
    if len(run.t) > STATUS_STEPS:  # metrics and four panels of it take seconds
        print(f"read {log}: {len(run.t):,} steps over {run.t[-1]:.4g} s; computing the "
              f"metrics and drawing {png} ...", file=sys.stderr)
    out_dir.mkdir(parents=True, exist_ok=True)
    params = run.true_hysteresis()
    if params is None:
        run.warnings.append("no TRUE hysteresis in the log: no plot")
    summary = {"log": str(log), "kind": run.kind, "recovered": run.recovered,
               "complete": run.completeness.get("complete", True),
               "completeness": run.completeness,
               "pairing": run.pairing, "warnings": run.warnings,
               "metrics": run_metrics(run), "config": run.config}
    js.write_text(json_text(summary))
    if params is not None:
        from ..plotting.figures import Marks, four_panel

        four_panel(run.arrays(), params, png, title=_title(run, title), banner=_banner(run),
                   marks=Marks.from_config(run.config))
    _print_metrics(summary["metrics"])
    for w in run.warnings:
        print(f"warning: {w}", file=sys.stderr)
    print(f"wrote {js}" + (f" and {png}" if params is not None else ""))
    return summary


def compare(log_a: str | Path, log_b: str | Path, out_dir: str | Path, *,
            force: bool = False) -> dict[str, Any]:
    """Side-by-side comparison of two logs: overlaid plot and state/metric differences."""
    out_dir = Path(out_dir)
    png = output_path(out_dir / "compare.png", force)  # checked before the logs are read
    js = output_path(out_dir / "compare.json", force)
    a, b = load_run(log_a), load_run(log_b)
    out_dir.mkdir(parents=True, exist_ok=True)
    t_end = min(a.t[-1], b.t[-1])
    grid = np.linspace(0.0, t_end, 501)
    diff = {}
    for j, name in enumerate(("x1", "x2")):
        xa = np.interp(grid, a.t, a.x[:, j])
        xb = np.interp(grid, b.t, b.x[:, j])
        diff[f"max_abs_diff_{name}"] = float(np.max(np.abs(xa - xb)))
    ma, mb = run_metrics(a), run_metrics(b)
    keys = [k for k in ma if isinstance(ma[k], (int, float)) or k in U_METRICS]
    keys = [k for k in keys if k in mb]
    summary = {"a": str(log_a), "b": str(log_b), "compared_until_s": float(t_end), **diff,
               "pairing": {"a": a.pairing, "b": b.pairing},
               "recovered": {"a": a.recovered, "b": b.recovered},
               "complete": {"a": a.completeness.get("complete", True),
                            "b": b.completeness.get("complete", True)},
               "completeness": {"a": a.completeness, "b": b.completeness},
               "warnings": {"a": a.warnings, "b": b.warnings},
               "metrics": {k: {"a": ma[k], "b": mb[k]} for k in keys}}
    js.write_text(json_text(summary))
    _compare_plot(a, b, png)
    print(f"{'metric':<20} {'A':>12} {'B':>12}")
    for k in ("settling_time", "final_error", "max_error_tail", "total_variation",
              "control_effort", "interior_fraction"):
        if k in ma:
            print(f"{k:<20} {_cell(ma[k]):>12} {_cell(mb[k]):>12}")
    print(f"max |x1_A - x1_B| = {diff['max_abs_diff_x1']:.3g} over {t_end:.2f} s")
    for side, run in (("A", a), ("B", b)):
        for w in run.warnings:
            print(f"warning: {side}: {w}", file=sys.stderr)
    print(f"wrote {js} and {png}")
    return summary


def _cell(value: Any) -> str:
    return "n/a" if value is None else f"{value:.5g}"


def _compare_plot(a: RunData, b: RunData, png: Path) -> None:
    from ..plotting.figures import compare_runs

    recovered = [r.path.name for r in (a, b) if r.recovered]
    title = "comparison of two runs" + (f" - RECOVERED (truncated) log: "
                                        f"{', '.join(recovered)}" if recovered else "")
    sets = [f"{side}: {_overrides(r)}" for side, r in (("A", a), ("B", b)) if _overrides(r)]
    if sets:
        title += " (" + "; ".join(sets) + ")"
    banner = "\n".join(f"{r.path.name}: {_banner(r)}" for r in (a, b) if _banner(r))
    plant = a.config.get("params", {}).get("plant", {}).get("plant.model")
    compare_runs(a.arrays(), b.arrays(), png, labels=(_label(a), _label(b)), title=title,
                 banner=banner, plant=plant, x_ref=a.target())


def _print_metrics(m: dict[str, Any]) -> None:
    for k in ("settling_time", "final_error", "max_error_tail", "total_variation",
              "control_effort", "interior_fraction", "reaching_time", "stale_fraction"):
        if k in m:
            print(f"  {k:<18} {_cell(m[k])}")


def main(argv: list[str] | None = None) -> int:
    """``hyst-vsc report``; exit code 0, 1 (u could not be paired) or 2 (bad input)."""
    ap = command_parser("hyst-vsc report", __doc__)
    ap.add_argument("log", help="bag directory or .mcap file")
    ap.add_argument("--out", type=output_dir, default=None,
                    help="output directory (default: beside the log)")
    ap.add_argument("--compare", metavar="LOG2", default=None, help="second log to compare")
    ap.add_argument("--force", action="store_true", help="overwrite existing outputs")
    args = ap.parse_args(argv)
    log = Path(args.log)
    out = Path(args.out) if args.out else log.parent
    try:
        if args.compare:
            summary = compare(log, args.compare, out, force=args.force)
            trusted = all(p["ok"] for p in summary["pairing"].values())
        else:
            trusted = report(log, out, force=args.force)["pairing"]["ok"]
    except (BagError, FileExistsError, ValueError, OSError) as err:
        ap.error(str(err))
    if not trusted:
        print("hyst-vsc report: u could not be paired with the commands: not reported "
              "(see the warnings above)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
