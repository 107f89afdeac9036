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

from ..core.batch_sim import simulate_batch
from ..experiment import ConfigError
from ..offline import Run
from ..progress import ProgressBar
from ..studies.design_map import design_map, grid
from ._common import (
    add_set_argument,
    add_task_arguments,
    check_scheduler_argument,
    fail,
    json_text,
    output_path,
    parse_set,
    task_mapper,
)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="hyst-vsc design-map", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("params", help="ROS 2 parameter file, e.g. config/fig3.yaml")
    ap.add_argument("--law", default="theorem", choices=("theorem", "lemma", "smc"),
                    help="law whose λ and ε are mapped (theorem)")
    ap.add_argument("--lambda", dest="lambdas", default="2:12:11",
                    help="λ grid START:STOP:NUM (2:12:11)")
    ap.add_argument("--epsilon", dest="epsilons", default="0:0.2:11",
                    help="ε grid START:STOP:NUM (0:0.2:11)")
    ap.add_argument("--duration", type=float, default=3.0, help="seconds per run (3)")
    ap.add_argument("--draws", type=int, default=1,
                    help="TRUE parameter draws per grid point, worst kept (1: the file's)")
    ap.add_argument("--seed", type=int, default=0, help="first seed when --draws > 1 (0)")
    ap.add_argument("--band", type=float, default=0.02,
                    help="settling band |x1 - x_ref| [rad] (0.02)")
    add_task_arguments(ap)
    ap.add_argument("--out", default=None, help="directory for design_map.json and .png")
    ap.add_argument("--force", action="store_true", help="overwrite existing outputs")
    add_set_argument(ap)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    prog = "hyst-vsc design-map"
    try:
        lambdas, epsilons = grid(args.lambdas), grid(args.epsilons)
        if (lambdas <= 0).any() or (epsilons < 0).any():
            raise ValueError("need lambda > 0 and epsilon >= 0 on the whole grid")
        if not (args.duration > 0 and args.band > 0 and args.draws >= 1):
            raise ValueError("--duration and --band must be > 0, --draws >= 1")
        check_scheduler_argument(args)
        run = Run.from_file(args.params, parse_set(args.set))
        out = output_path(args.out, args.force) if args.out else None
    except (ConfigError, ValueError, FileExistsError, OSError, ImportError,
            argparse.ArgumentTypeError) as err:
        return fail(prog, err)
    n = len(lambdas) * len(epsilons) * args.draws
    print(f"{n} runs: {len(epsilons)} ε x {len(lambdas)} λ x {args.draws} draw(s)",
          file=sys.stderr)
    bar = ProgressBar(n, label="design map")

    def progress(done: int, total: int) -> None:
        bar(done * n // max(total, 1), n)

    mapper = task_mapper(args)
    dm = design_map(run, args.law, lambdas, epsilons, simulate_batch, duration=args.duration,
                    n_draws=args.draws, seed=args.seed, band=args.band, chunk=args.chunk,
                    mapper=mapper, progress=progress)
    bar.close()
    print(f"Pareto front of final error against chattering ({args.law}):")
    print(f"{'lambda':>8} {'epsilon':>8} {'final error':>12} {'chattering':>11}")
    for p in dm.front_points():
        print(f"{p['lambda']:8.3g} {p['epsilon']:8.3g} {p['final_error']:12.4g} "
              f"{p['chattering']:11.4g}")
    where = args.scheduler or f"{args.workers} local process(es)"
    print(f"wall time {dm.wall_time:.1f} s ({where})", file=sys.stderr)
    if out is not None:
        from ..plotting.design_map import design_map_figure

        out.mkdir(parents=True, exist_ok=True)
        data = dm.as_dict()
        data.update({"params_file": str(args.params), "overrides": run.overrides})
        (out / "design_map.json").write_text(json_text(data))
        png = design_map_figure(dm, out / "design_map.png",
                                title=f"{Path(args.params).name}: design map of {args.law}")
        print(f"wrote {out / 'design_map.json'} and {png}", file=sys.stderr)
    return 1 if dm.diverged.any() else 0


if __name__ == "__main__":
    sys.exit(main())
