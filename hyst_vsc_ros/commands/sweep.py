"""``hyst-vsc sweep PARAMS.yaml``: Monte Carlo over the uncertainty boxes of a parameter file.

Run i uses the file with ``seed = base_seed + i``, so its TRUE plant and actuator are
drawn exactly as a ROS run with that seed would draw them (plant ±rho.alpha*, actuator
inside the rho.m_*, rho.c_* box).  Prints a progress bar and the wall time, writes the
per-run metrics and the summary as JSON, and a PNG of the distributions.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..argtypes import output_dir, positive_int
from ..core.metrics import compute_metrics
from ..core.montecarlo import Draw, monte_carlo
from ..experiment import ConfigError
from ..offline import Run
from ._common import command_parser, fail, output_path, params_parent, parse_set


class _ConfigRun:
    """Picklable ``make_run`` for :func:`monte_carlo`: one seeded run of a params file."""

    def __init__(self, path: str, overrides: dict, base_seed: int, duration: float | None):
        self.path, self.overrides = path, overrides
        self.base_seed, self.duration = base_seed, duration

    def __call__(self, draw: Draw):
        run = Run.from_file(self.path, {**self.overrides, "seed": self.base_seed + draw.index})
        res = run.simulate(self.duration)
        target = float(run.value("controller", "x_ref"))
        return compute_metrics(res, run.true_hysteresis(), target=target)


def main(argv: list[str] | None = None) -> int:
    ap = command_parser("hyst-vsc sweep", __doc__, parents=[params_parent(
        duration_help="seconds per run (default: experiment.duration of the file)")])
    ap.add_argument("-n", "--runs", type=positive_int, default=1000,
                    help="number of draws (1000)")
    ap.add_argument("--seed", type=int, default=0, help="seed of run 0 (then +1 per run)")
    ap.add_argument("--workers", type=positive_int, default=2, help="processes (2)")
    ap.add_argument("--out", type=output_dir, default=None,
                    help="directory for sweep.json and sweep.png")
    args = ap.parse_args(argv)
    try:
        overrides = parse_set(args.set)
        Run.from_file(args.params, overrides)  # validate before forking
        out = output_path(args.out, args.force) if args.out else None
    except (ConfigError, ValueError, FileExistsError, argparse.ArgumentTypeError) as err:
        return fail("hyst-vsc sweep", err)
    make_run = _ConfigRun(args.params, overrides, args.seed, args.duration)
    mc = monte_carlo(make_run, args.runs, seed=args.seed, workers=args.workers)
    summary = mc.as_dict()
    summary.update({"params_file": args.params, "overrides": overrides})
    keys = ("settling_time", "final_error", "max_error_tail", "total_variation",
            "interior_fraction", "reaching_time")
    print(f"{mc.n} runs, success rate {100 * mc.success_rate:.1f} %, "
          f"wall time {mc.wall_time:.1f} s ({mc.workers} workers)")
    print(f"{'metric':<18} {'mean':>10} {'p50':>10} {'p95':>10} {'max':>10}")
    for k in keys:
        s = mc.summary.get(k)
        if s:
            cells = " ".join(f"{s.get(q, float('nan')):>10.4g}" for q in ("mean", "p50", "p95",
                                                                       "max"))
            print(f"{k:<18} {cells}")
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "sweep.json").write_text(json.dumps(summary, indent=1, default=str))
        from ..plotting.figures import montecarlo_summary

        png = montecarlo_summary(mc, out / "sweep.png",
                                 title=f"{Path(args.params).name}: {mc.n} draws")
        print(f"wrote {out / 'sweep.json'} and {png}")
    return 0 if mc.success_rate == 1.0 else 1


if __name__ == "__main__":
    sys.exit(main())
