"""``hyst-vsc design-map PARAMS.yaml``: final error, settling time, chattering and effort
over a (λ, ε) grid for one law, with the Pareto front of accuracy against chattering.

Example: ``hyst-vsc design-map config/fig3.yaml --law theorem --lambda 2:12:11
--epsilon 0:0.2:11 --out map/`` runs 121 closed loops of the file (its TRUE parameters;
``--draws N`` takes the worst of N draws) and writes design_map.json and design_map.png.
Grids are START:STOP:NUM (numpy.linspace) or one number.  The runs go in batches of
``--chunk``, one task each, here or on ``--workers`` local processes or on the Dask
scheduler ``--scheduler`` (the map does not depend on where they ran).  Exit code 1 if a
run diverged, 2 on bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ..argtypes import (
    non_negative_int,
    params_file,
    positive_float,
    positive_int,
)
from ..core.batch_sim import simulate_batch
from ..experiment import ConfigError
from ..params_spec import BOUND_MAX
from ..progress import ProgressBar
from ..studies.design_map import design_map, grid
from ._common import add_study_arguments, command_parser, fail, finish_study, load_study
from .limits import BATCH_BYTES_PER_STEP, RUN_SUMMARY_BYTES, check_memory, steps


def _grid(spec: str) -> np.ndarray:
    """A grid option, its size and values checked before any array is made."""
    parts = spec.split(":")
    if len(parts) == 3:
        try:
            num = int(parts[2])
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected START:STOP:NUM (e.g. 2:12:11) or a number, got {spec!r}") from None
        if not 1 <= num <= MAX_GRID:
            raise argparse.ArgumentTypeError(
                f"NUM must be in [1, {MAX_GRID:,}] points, got {num:,} ({spec!r})")
    try:
        values = grid(spec)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    if not np.isfinite(values).all() or np.abs(values).max() > BOUND_MAX:
        raise argparse.ArgumentTypeError(
            f"needs finite values of magnitude <= {BOUND_MAX:g}, got {spec!r}")
    return values


#: Points of one grid axis at most (a map of 10^4 x 10^4 runs is already 10^8 runs).
MAX_GRID = 10_000
#: Rows of the Pareto front printed at most (a fine grid's front has thousands).
FRONT_ROWS = 20


def build_parser() -> argparse.ArgumentParser:
    ap = command_parser("hyst-vsc design-map", __doc__)
    ap.add_argument("params", type=params_file,
                    help="ROS 2 parameter file, e.g. config/fig3.yaml")
    ap.add_argument("--law", default="theorem", choices=("theorem", "lemma", "smc"),
                    help="law whose λ and ε are mapped (theorem)")
    ap.add_argument("--lambda", dest="lambdas", type=_grid, default="2:12:11",
                    help="λ grid START:STOP:NUM (2:12:11)")
    ap.add_argument("--epsilon", dest="epsilons", type=_grid, default="0:0.2:11",
                    help="ε grid START:STOP:NUM (0:0.2:11)")
    ap.add_argument("--draws", type=positive_int, default=1,
                    help="TRUE parameter draws per grid point, worst kept (1: the file's)")
    ap.add_argument("--seed", type=non_negative_int, default=0,
                    help="first seed when --draws > 1 (0)")
    ap.add_argument("--band", type=positive_float, default=0.02,
                    help="settling band |x1 - x_ref| [rad] (0.02)")
    add_study_arguments(ap, "design_map")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    prog = "hyst-vsc design-map"
    try:
        lambdas, epsilons = args.lambdas, args.epsilons
        if (lambdas <= 0).any() or (epsilons < 0).any():
            raise ValueError("need lambda > 0 and epsilon >= 0 on the whole grid")
        run, out, mapper = load_study(args)
        n = len(lambdas) * len(epsilons) * args.draws
        n_steps = steps(args.duration, 1.0 / run.control_period)
        check_memory(f"{n:,} runs of {n_steps:,} steps", n * RUN_SUMMARY_BYTES
                     + min(args.chunk, n) * n_steps * BATCH_BYTES_PER_STEP * args.workers,
                     "a coarser grid, fewer --draws, a shorter --duration or a smaller "
                     "--chunk")
    except (ConfigError, ValueError, FileExistsError, OSError, ImportError,
            argparse.ArgumentTypeError) as err:
        return fail(prog, err)
    print(f"{n} runs: {len(epsilons)} ε x {len(lambdas)} λ x {args.draws} draw(s)",
          file=sys.stderr)
    bar = ProgressBar(n, label="design map")

    def progress(done: int, total: int) -> None:
        bar(done * n // max(total, 1), n)

    try:
        dm = design_map(run, args.law, lambdas, epsilons, simulate_batch,
                        duration=args.duration, n_draws=args.draws, seed=args.seed,
                        band=args.band, chunk=args.chunk, mapper=mapper, progress=progress)
    except ChildProcessError as err:  # a worker of the pool ended (distributed.py)
        bar.close()
        fail(prog, err)
        return 1
    bar.close()
    front = dm.front_points()
    shown = front if len(front) <= FRONT_ROWS else [
        front[k] for k in np.unique(np.linspace(0, len(front) - 1, FRONT_ROWS).round()
                                   .astype(int))]
    print(f"Pareto front of final error against chattering ({args.law}):")
    print(f"{'lambda':>8} {'epsilon':>8} {'final error':>12} {'chattering':>11}")
    for p in shown:
        print(f"{p['lambda']:8.4g} {p['epsilon']:8.4g} {p['final_error']:12.4g} "
              f"{p['chattering']:11.4g}")
    if len(shown) < len(front):
        print(f"({len(shown)} of the {len(front):,} points of the front, evenly spaced; "
              + ("design_map.json has all)" if args.out else "--out writes all to "
                 "design_map.json)"))
    finish_study(out, "design_map", dm, args, run, "design_map.design_map_figure",
                 f"{Path(args.params).name}: design map of {args.law}")
    return 1 if dm.diverged.any() else 0


if __name__ == "__main__":
    sys.exit(main())
