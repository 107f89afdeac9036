"""Cost per step of the scalar and the batch extended-hysteresis actuators.

Usage::

    python bench/bench_hysteresis.py [--steps K] [--seed S]

Prints, for the scalar :class:`ExtendedHysteresis.step` and for
:class:`BatchHysteresis.step` at N = 1, 100 and 10 000 actuators (random parameter sets
from the Section 5 uncertainty box, random inputs over the whole loop), the cost of one
step in microseconds, the cost per actuator, and the speed-up of one batch step over N
scalar steps measured in the same run.  Figures only: nothing is asserted.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np

try:
    from hyst_vsc_ros.core.batch import BatchHysteresis, BatchParams
except ImportError:  # run from a source checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from hyst_vsc_ros.core.batch import BatchHysteresis, BatchParams
from hyst_vsc_ros.core.hysteresis import ExtendedHysteresis, HysteresisParams
from hyst_vsc_ros.core.uncertainty import UncertaintyBox

SIZES = (1, 100, 10_000)


def _best_of(fn, repeat: int = 3) -> float:
    """Smallest wall time of ``repeat`` calls of ``fn`` (seconds)."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _inputs(params: list[HysteresisParams], steps: int, rng: np.random.Generator) -> np.ndarray:
    """Random inputs (steps, N) covering the loop, the corners and both half lines."""
    v4 = np.array([p.v4 for p in params])
    v3 = np.array([p.v3 for p in params])
    w = v3 - v4
    return rng.uniform(v4 - 0.5 * w, v3 + 0.5 * w, size=(steps, len(params)))


def bench_scalar(params: list[HysteresisParams], vs: np.ndarray) -> float:
    """Seconds per step of N scalar actuators (a Python loop over them)."""
    acts = [ExtendedHysteresis(p, v0=0.0) for p in params]

    def run() -> None:
        for row in vs:
            for act, v in zip(acts, row.tolist(), strict=True):
                act.step(v)

    return _best_of(run) / len(vs)


def bench_batch(params: BatchParams, vs: np.ndarray) -> float:
    """Seconds per step of one BatchHysteresis of N actuators."""
    batch = BatchHysteresis(params, v0=0.0)

    def run() -> None:
        for row in vs:
            batch.step(row)

    return _best_of(run) / len(vs)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=2000,
                    help="steps per timing for the batch (default 2000); the N-scalar "
                         "loop uses fewer steps for large N so the run stays short")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.steps < 1:
        ap.error("--steps must be >= 1")
    rng = np.random.default_rng(args.seed)
    box = UncertaintyBox.relative(HysteresisParams.section5())
    all_params = box.sample(max(SIZES), seed=rng)

    print(f"extended hysteresis step cost  (python {platform.python_version()}, "
          f"numpy {np.__version__}, {platform.machine()})")
    print(f"parameters: Section 5 box (15% m_j, 35% c_j); batch steps: {args.steps}")
    print()
    single = bench_scalar(all_params[:1], _inputs(all_params[:1], args.steps, rng))
    print(f"scalar ExtendedHysteresis.step: {single * 1e6:8.2f} us/step")
    print()
    head = (f"{'N':>7} | {'batch us/step':>13} | {'us/actuator':>11} | "
            f"{'N scalars us/step':>17} | {'speed-up':>8}")
    print(head)
    print("-" * len(head))
    for n in SIZES:
        params = all_params[:n]
        batch_params = BatchParams(params)
        t_batch = bench_batch(batch_params, _inputs(params, args.steps, rng))
        scalar_steps = max(3, min(args.steps, 20_000 // n))
        t_scalar = bench_scalar(params, _inputs(params, scalar_steps, rng))
        print(f"{n:>7} | {t_batch * 1e6:13.2f} | {t_batch * 1e6 / n:11.4f} | "
              f"{t_scalar * 1e6:17.1f} | {t_scalar / t_batch:7.2f}x")
    print()
    print("speed-up = time of N scalar steps / time of one batch step of N actuators")
    return 0


if __name__ == "__main__":
    sys.exit(main())
