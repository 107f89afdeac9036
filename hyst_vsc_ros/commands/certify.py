"""``hyst-vsc certify PARAMS.yaml``: robustness certificate over the box of a parameter file.

Runs the closed loop for every vertex of the hysteresis and plant boxes (all 2^k
combinations, or a strength-3 covering design when 2^k > 256), N random draws and the
nominal parameters, from every initial state of the grid --x1 x --x2 and every set
point --x-ref, for each law of --law (the sliding-mode laws with both working-point
estimators of --methods), with the batch simulator in tasks of --chunk runs (here,
on --workers local processes or on the Dask scheduler --scheduler).  Prints the
success rate and worst case per group; writes
certificate.json (every run, the worst case per metric with its TRUE parameters and
initial state, bound-vs-bank differences) and certificate.png (the worst
trajectories).  Exit code 1 if a run of Theorem 3.1 or Lemma 3.1 fails, 2 on bad input.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from .. import experiment
from ..argtypes import non_negative_int, params_file, positive_float
from ..core.batch_sim import simulate_batch
from ..core.hysteresis import PARAM_NAMES
from ..experiment import ConfigError
from ..offline import Run
from ..params_spec import BOUND_MAX
from ..progress import ProgressBar
from ..studies.certify import SLIDING, certify, plan_cases
from ._common import add_study_arguments, command_parser, fail, finish_study, load_study
from .limits import BATCH_BYTES_PER_STEP, RUN_SUMMARY_BYTES, check_memory, steps

LAWS = ("theorem", "lemma", "smc", "pd")
METHODS = ("bound", "bank")


def _floats(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}") from None
    if not values:
        raise argparse.ArgumentTypeError("expected at least one number")
    if not all(math.isfinite(v) and abs(v) <= BOUND_MAX for v in values):
        raise argparse.ArgumentTypeError(
            f"must be finite numbers of magnitude <= {BOUND_MAX:g}, got {text}")
    return values


def _names(allowed: tuple[str, ...]):
    def parse(text: str) -> tuple[str, ...]:
        names = tuple(x.strip() for x in text.split(",") if x.strip())
        bad = [n for n in names if n not in allowed]
        if bad or not names:
            raise argparse.ArgumentTypeError(
                f"expected a comma-separated subset of {','.join(allowed)}, got {text!r}")
        return names
    return parse


def build_parser() -> argparse.ArgumentParser:
    ap = command_parser("hyst-vsc certify", __doc__)
    ap.add_argument("params", type=params_file,
                    help="ROS 2 parameter file, e.g. config/fig3.yaml")
    ap.add_argument("-n", "--runs", type=non_negative_int, default=20,
                    help="random draws from the boxes, besides the vertices (20)")
    ap.add_argument("--law", type=_names(LAWS), default=LAWS,
                    help="laws, comma-separated (theorem,lemma,smc,pd)")
    ap.add_argument("--methods", type=_names(METHODS), default=METHODS,
                    help="working-point estimators for theorem and lemma (bound,bank)")
    ap.add_argument("--x1", type=_floats, default=(-1.0, 1.0), help="initial x1 grid (-1,1)")
    ap.add_argument("--x2", type=_floats, default=(-1.0, 1.0), help="initial x2 grid (-1,1)")
    ap.add_argument("--x-ref", type=_floats, default=(0.0, 0.5), help="set points (0,0.5)")
    ap.add_argument("--tail-tol", type=positive_float, default=0.02,
                    help="success: |x1 - x_ref| <= this over the last second (0.02 rad)")
    ap.add_argument("--max-full", type=non_negative_int, default=256,
                    help="largest full factorial over the vertices; beyond it the "
                         "strength-3 design (256)")
    ap.add_argument("--seed", type=non_negative_int, default=0,
                    help="seed of the random draws (0)")
    add_study_arguments(ap, "certificate")
    return ap


def _check_size(args: argparse.Namespace, run: Run) -> None:
    """Refuse a plan whose runs would not fit in memory: the rows of the vertex design,
    the draws and the nominal, per law, initial state and set point."""
    box = experiment.uncertainty_box(run.params["controller"])
    lo, hi = box.interval
    k = (sum(hi[n] > lo[n] for n in PARAM_NAMES)
         + sum(r > 0 for r in experiment.plant_bounds(run.params["plant"]).values()))
    m = 1 << k.bit_length() if k else 1  # as studies.certify.covering_design: 2^k or 2 m rows
    vertices = 2 ** k if 2 ** k <= args.max_full else 2 * m
    variants = sum(len(args.methods) if law in SLIDING else 1 for law in args.law)
    n = ((vertices + args.runs + 1) * variants * len(args.x1) * len(args.x2)
         * len(args.x_ref))
    n_steps = steps(args.duration, 1.0 / run.control_period)
    per_task = min(args.chunk, n) * n_steps * BATCH_BYTES_PER_STEP
    check_memory(f"up to {n:,} runs of {n_steps:,} steps", n * RUN_SUMMARY_BYTES
                 + per_task * max(1, args.workers),
                 "fewer runs (-n, --x1, --x2, --x-ref), a shorter --duration or a "
                 "smaller --chunk")


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    prog = "hyst-vsc certify"
    try:
        run, out, mapper = load_study(args)
        _check_size(args, run)
        plan = plan_cases(run, n_random=args.runs, laws=args.law, methods=args.methods,
                          x1=args.x1, x2=args.x2, x_ref=args.x_ref, seed=args.seed,
                          max_full=args.max_full)
    except (ConfigError, ValueError, FileExistsError, OSError, ImportError,
            argparse.ArgumentTypeError) as err:
        return fail(prog, err)
    print(f"{len(plan.cases)} runs: {plan.design} design over {len(plan.factors)} factors "
          f"({plan.n_vertices} vertices, {plan.n_skipped_vertices} skipped: no loop), "
          f"{plan.n_random} random draws, nominal; {len(args.x1) * len(args.x2)} initial "
          f"states x {len(args.x_ref)} set points", file=sys.stderr)
    n = len(plan.cases)
    bar = ProgressBar(n, label="certify")

    def progress(done: int, total: int) -> None:  # run-samples here, chunks elsewhere
        bar(done * n // max(total, 1), n)

    try:
        cert = certify(run, plan, simulate_batch, duration=args.duration,
                       tail_tol=args.tail_tol, chunk=args.chunk, mapper=mapper,
                       progress=progress)
    except ChildProcessError as err:  # a worker of the pool ended (distributed.py)
        bar.close()
        fail(prog, err)
        return 1
    bar.close()
    print(f"{'group':<16} {'success':>9} {'worst tail':>11} {'worst final':>12} "
          f"{'worst settle':>13}  worst case (by tail error)")
    for g in cert.groups.values():
        w = g.worst["max_error_tail"]
        print(f"{g.label:<16} {100 * g.success_rate:8.1f}% {w['value']:11.4g} "
              f"{g.worst['final_error']['value']:12.4g} "
              f"{g.worst['settling_time']['value']:13.4g}  run {w['case']} ({w['source']}, "
              f"x0={tuple(w['x0'])}, x_ref={w['x_ref']:g})")
    for law, d in cert.comparison().items():
        print(f"{law}: bound - bank over {int(d['n_pairs'])} paired runs: success differs in "
              f"{int(d['success_differs'])}, max |d final error| "
              f"{d['final_error.max_abs_diff']:.3g}, mean d(v_r^max - v) "
              f"{d['v_r_max_minus_v.mean_diff']:.3g}")
    finish_study(out, "certificate", cert, args, run, "certify.certificate_figure",
                 f"{Path(args.params).name}: robustness certificate", cert.engine)
    paper_failed = [r for r in cert.failures() if r["law"] in SLIDING]
    return 1 if paper_failed else 0


if __name__ == "__main__":
    sys.exit(main())
