"""``hyst-vsc sweep PARAMS.yaml``: Monte Carlo over the uncertainty boxes of a parameter file.

Run i (i = 0 .. N-1) is the file with ``seed = SEED + i``: its TRUE plant and actuator
are drawn exactly as a ROS run with that seed draws them (plant ±rho.alpha*, actuator
inside the rho.m_*, rho.c_* box), from the file's initial state.  Each row of
sweep.json records what was simulated: ``index`` = i, ``seed`` = SEED + i, every TRUE
parameter (``plant.*``, ``hyst.*``), the initial state (``initial.x1``, ``initial.x2``,
``initial.v``, ``initial.u``) and the metrics; ``controller`` holds the law's
parameters, so a row can be re-simulated on its own.

Engines: ``batch`` (default) advances a chunk of runs together
(``--chunk-size`` runs per task); ``scalar`` runs them one by one with the reference
simulator.  Both give the same runs (each batch run equals the scalar one to 1e-9).
Tasks run on ``--workers`` local processes, or on a Dask cluster with
``--scheduler tcp://HOST:PORT``.  A progress bar with an ETA goes to stderr; the
per-run metrics and the summary are written as JSON, and a PNG of the distributions.
"""

from __future__ import annotations

import argparse
import copy
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .. import experiment
from ..argtypes import output_dir, positive_int, worker_count
from ..core.hysteresis import ExtendedHysteresis
from ..core.simulate import SimResult, simulate
from ..experiment import ConfigError
from ..offline import Run
from ..progress import ProgressBar
from ..studies.montecarlo import Draw, MonteCarloResult, monte_carlo, monte_carlo_chunks
from ._common import command_parser, fail, json_text, output_path, params_parent, parse_set
from .limits import (
    BATCH_BYTES_PER_STEP,
    RUN_SUMMARY_BYTES,
    SINGLE_BYTES_PER_STEP,
    check_duration,
    check_memory,
    check_period,
    steps,
)

__all__ = ["SweepSpec", "main"]


class SweepSpec:
    """What every run of a sweep shares, and the rule that makes run i (picklable).

    Parameters
    ----------
    run : Run
        The parameter file with its overrides (validated).
    base_seed : int
        Run i uses ``seed = base_seed + i``.
    duration : float, optional
        Seconds per run (default: ``experiment.duration`` of the file).
    """

    def __init__(self, run: Run, base_seed: int, duration: float | None = None) -> None:
        self.params = run.params
        self.base_seed = int(base_seed)
        self.duration = run.duration if duration is None else float(duration)
        self.control_period = run.control_period
        self.dt = run.dt
        self.controller = dict(run.params["controller"])
        self.target = float(run.value("controller", "x_ref"))

    def draw(self, i: int) -> Draw:
        """Run i exactly as the nodes build it with ``seed = base_seed + i``."""
        seed = self.base_seed + i
        plant_p = {**self.params["plant"], "seed": seed}
        act_p = {**self.params["actuator"], "seed": seed}
        # Run.from_file checked every other value; the builders check the seed
        actuator = experiment.make_actuator(act_p)
        v0, u0 = actuator.state
        x0 = tuple(float(a) for a in experiment.initial_state(plant_p))
        return Draw(index=i, seed=seed, plant=experiment.true_plant(plant_p),
                    hyst=actuator.params, x0=x0, v0=float(v0), u0=float(u0))

    def draws(self, n: int) -> list[Draw]:
        return [self.draw(i) for i in range(n)]

    def make_law(self) -> Any:
        return experiment.make_law(self.controller)

    @property
    def metric_kwargs(self) -> dict[str, float]:
        return {"target": self.target}


class ScalarRun:
    """``make_run(draw)``: one run with the reference simulator, from the draw alone."""

    def __init__(self, spec: SweepSpec) -> None:
        self.spec = spec

    def __call__(self, draw: Draw) -> SimResult:
        spec = self.spec
        law = spec.make_law()
        actuator = ExtendedHysteresis(draw.hyst, draw.v0, draw.u0)
        return simulate(draw.plant, actuator, law, draw.x0, spec.duration,
                        control_period=spec.control_period, dt=spec.dt,
                        surface=getattr(law, "surface", None))


class BatchRun:
    """``make_batch(draws)``: a chunk of runs advanced together (batch simulator)."""

    def __init__(self, spec: SweepSpec) -> None:
        self.spec = spec

    def __call__(self, draws: Sequence[Draw]) -> list[SimResult]:
        from ..core.batch_sim import simulate_batch
        from ..distributed import work_done

        spec = self.spec
        law = spec.make_law()  # every run has the same law: the batch only reads it
        reported = [0]

        def progress(done: int, total: int) -> None:  # run-samples, for the ETA
            work_done((done - reported[0]) * len(draws))
            reported[0] = done

        res = simulate_batch([d.plant for d in draws],
                             [ExtendedHysteresis(d.hyst, d.v0, d.u0) for d in draws],
                             [law] * len(draws), [d.x0 for d in draws],
                             spec.duration, control_period=spec.control_period, dt=spec.dt,
                             progress=progress)
        return [res.run(i) for i in range(len(draws))]


def run_sweep(spec: SweepSpec, n: int, *, engine: str = "batch", workers: int = 2,
              chunk_size: int | None = None, scheduler: str | None = None,
              progress: Any = None) -> MonteCarloResult:
    """The sweep of ``n`` runs (module docstring); returns the Monte Carlo result."""
    draws = spec.draws(n)
    if engine == "scalar" and scheduler is None:
        return monte_carlo(ScalarRun(spec), len(draws), seed=spec.base_seed, workers=workers,
                           progress=progress, draws=draws, metric_kwargs=spec.metric_kwargs)
    from ..distributed import ChunkMapper

    if chunk_size is None:  # a batch's cost per sample is mostly fixed: one chunk a worker
        chunk_size = max(1, min(1000, math.ceil(n / workers))) if engine == "batch" else 8
    make_batch = BatchRun(spec) if engine == "batch" else _ScalarChunk(spec)
    samples = max(1, round(spec.duration / spec.control_period))

    def units(done: int) -> None:  # run-samples reported by the tasks -> runs
        if progress:
            progress(min(n, done // samples), n)

    warm = _WarmUp(spec, draws[0]) if engine == "batch" else None
    return monte_carlo_chunks(make_batch, draws, chunk_size,
                              map_chunks=ChunkMapper(scheduler, workers, units, warm),
                              workers=workers,
                              seed=spec.base_seed, progress=progress,
                              metric_kwargs=spec.metric_kwargs)


class _WarmUp:
    """Load (or compile) the batch kernels in this process with one run of one sample,
    before a local pool forks: its workers then inherit them instead of each loading
    numba's cache again."""

    def __init__(self, spec: SweepSpec, draw: Draw) -> None:
        self.spec, self.draw = copy.copy(spec), draw
        self.spec.duration = spec.control_period

    def __call__(self) -> None:
        BatchRun(self.spec)([self.draw])


class _ScalarChunk:
    """The scalar engine as chunks (for a cluster): runs one by one."""

    def __init__(self, spec: SweepSpec) -> None:
        self.one = ScalarRun(spec)

    def __call__(self, draws: Sequence[Draw]) -> list[SimResult]:
        return [self.one(d) for d in draws]


def _check_size(args: argparse.Namespace, spec: SweepSpec) -> None:
    """Refuse a sweep whose draws, records and tasks would not fit in memory."""
    n_steps = steps(spec.duration, 1.0 / spec.control_period)
    if args.engine == "batch":
        chunk = args.chunk_size or max(1, min(1000, math.ceil(args.runs / args.workers)))
        per_task = min(chunk, args.runs) * n_steps * BATCH_BYTES_PER_STEP
    else:
        per_task = n_steps * SINGLE_BYTES_PER_STEP
    check_memory(f"{args.runs:,} runs of {n_steps:,} steps",
                 args.runs * RUN_SUMMARY_BYTES + per_task * args.workers,
                 "fewer runs (-n), a shorter --duration or a smaller --chunk-size")


def main(argv: list[str] | None = None) -> int:
    ap = command_parser("hyst-vsc sweep", __doc__, parents=[params_parent(
        duration_help="seconds per run (default: experiment.duration of the file)")])
    ap.add_argument("-n", "--runs", type=positive_int, default=1000,
                    help="number of draws (1000)")
    ap.add_argument("--seed", type=int, default=0,
                    help="SEED: run i uses seed = SEED + i (default 0)")
    ap.add_argument("--engine", choices=("batch", "scalar"), default="batch",
                    help="batch (default): chunks of runs advanced together; scalar: "
                         "the reference simulator, one run at a time")
    ap.add_argument("--workers", type=worker_count, default=2,
                    help="local processes (2; on a machine busy with other jobs, 1 can be "
                         "faster: each process pays the batch loop's fixed cost)")
    ap.add_argument("--chunk-size", type=positive_int, default=None,
                    help="runs per task (default: n / workers, at most 1000)")
    ap.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                    help="run the tasks on this Dask scheduler (default: local processes)")
    ap.add_argument("--out", type=output_dir, default=None,
                    help="directory for sweep.json and sweep.png")
    args = ap.parse_args(argv)
    try:
        overrides = parse_set(args.set)
        run = Run.from_file(args.params, overrides)  # validate before forking
        spec = SweepSpec(run, args.seed, args.duration)
        check_duration(spec.duration)
        check_period(spec.duration, spec.control_period)
        _check_size(args, spec)
        spec.draw(0), spec.draw(args.runs - 1)  # the first and last seeds are valid too
        out = output_path(args.out, args.force) if args.out else None
        if args.scheduler:
            from ..distributed import check_scheduler

            check_scheduler(args.scheduler)
    except (ConfigError, ValueError, FileExistsError, argparse.ArgumentTypeError,
            ImportError, OSError) as err:
        return fail("hyst-vsc sweep", err)
    bar = ProgressBar(args.runs, label=f"sweep ({args.engine})")
    try:
        mc = run_sweep(spec, args.runs, engine=args.engine, workers=args.workers,
                       chunk_size=args.chunk_size, scheduler=args.scheduler, progress=bar)
    except ChildProcessError as err:  # a worker of the pool ended: not the input's fault
        bar.close()
        fail("hyst-vsc sweep", err)
        return 1
    except (ConfigError, ValueError, ImportError, OSError) as err:
        bar.close()
        return fail("hyst-vsc sweep", err)
    bar.close()
    where = args.scheduler or f"{mc.workers} local worker(s)"
    summary = mc.as_dict()
    summary.update({"params_file": args.params, "overrides": overrides,
                    "engine": args.engine, "duration": spec.duration,
                    "control_period": spec.control_period, "dt": spec.dt,
                    "controller": spec.controller})
    keys = ("settling_time", "final_error", "max_error_tail", "total_variation",
            "interior_fraction", "reaching_time")
    print(f"{mc.n} runs, success rate {100 * mc.success_rate:.1f} %, "
          f"wall time {mc.wall_time:.1f} s ({args.engine} engine, {where})")
    print(f"{'metric':<18} {'mean':>10} {'p50':>10} {'p95':>10} {'max':>10}")
    for k in keys:
        s = mc.summary.get(k)
        if s:
            cells = " ".join(f"{s.get(q, float('nan')):>10.4g}" for q in ("mean", "p50", "p95",
                                                                       "max"))
            print(f"{k:<18} {cells}")
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "sweep.json").write_text(json_text(summary))
        from ..plotting.figures import montecarlo_summary

        png = montecarlo_summary(mc, out / "sweep.png",
                                 title=f"{Path(args.params).name}: {mc.n} draws",
                                 plant=str(run.value("plant", "plant.model")))
        print(f"wrote {out / 'sweep.json'} and {png}")
    return 0 if mc.success_rate == 1.0 else 1


if __name__ == "__main__":
    sys.exit(main())
