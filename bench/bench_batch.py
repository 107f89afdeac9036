"""Batch closed loop vs the scalar simulator vs python-control, measured side by side.

Usage::

    python bench/bench_batch.py [--runs 1000] [--duration 5] [--subset 20] [--params F]

In one process, on the runs of ``hyst-vsc sweep PARAMS -n RUNS`` (run i = the file with
seed = i, Fig. 3 by default):

1. **batch**: all RUNS runs with :func:`~hyst_vsc_ros.core.batch_sim.simulate_batch`
   (one batch, one process; setup included);
2. **scalar**: the same runs one by one with :func:`~hyst_vsc_ros.core.simulate.simulate`,
   measured on the first SUBSET runs and extrapolated per run to RUNS (said in the
   output);
3. **python-control 0.10**: run 0 with the plant as a ``control.nlsys`` (eq. 11) and
   ``control.input_output_response`` integrating it over each control period
   (RK45, rtol 1e-8, atol 1e-10), the same law and actuator objects between periods
   (ZOH, as the simulator does).  Its trajectory is compared with the scalar one.

Prints the wall times and three ratios: batch vs scalar (target >= 30x, and RUNS x
DURATION within 20 s), scalar vs python-control, batch per run vs python-control
(target >= 50x); each target is followed by ``met`` or ``MISSED``.  Figures only: nothing
is asserted.  python-control is a bench-only
extra: ``pip install -r requirements-bench.txt``.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

try:
    from hyst_vsc_ros.core.batch_sim import simulate_batch
except ImportError:  # run from a source checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from hyst_vsc_ros.core.batch_sim import simulate_batch
from hyst_vsc_ros.commands.sweep import SweepSpec
from hyst_vsc_ros.core.hysteresis import ExtendedHysteresis
from hyst_vsc_ros.core.plants import OneLinkRobot
from hyst_vsc_ros.core.simulate import simulate
from hyst_vsc_ros.offline import Run

ROOT = Path(__file__).resolve().parents[1]


def _bar(label: str):
    def progress(done: int, total: int) -> None:
        sys.stderr.write(f"\r{label}: {done}/{total}  ")
        if done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return progress


def bench_batch(spec: SweepSpec, runs: int) -> float:
    t0 = time.perf_counter()
    draws = spec.draws(runs)
    law = spec.make_law()
    simulate_batch([d.plant for d in draws],
                   [ExtendedHysteresis(d.hyst, d.v0, d.u0) for d in draws],
                   [law] * runs, [d.x0 for d in draws], spec.duration,
                   spec.control_period, spec.dt, progress=_bar("batch (steps)"))
    return time.perf_counter() - t0


def bench_scalar(spec: SweepSpec, subset: int) -> tuple[float, object]:
    """Mean seconds per run (setup included) and run 0's result."""
    t0 = time.perf_counter()
    first = None
    for i in range(subset):
        d = spec.draw(i)
        law = spec.make_law()
        res = simulate(d.plant, ExtendedHysteresis(d.hyst, d.v0, d.u0), law, d.x0,
                       spec.duration, spec.control_period, spec.dt,
                       surface=getattr(law, "surface", None))
        first = res if first is None else first
        _bar("scalar (runs)")(i + 1, subset)
    return (time.perf_counter() - t0) / subset, first


def bench_python_control(spec: SweepSpec, reference) -> tuple[float, float]:
    """Seconds for run 0 with python-control, and its max |Δx| to the scalar run."""
    import control as ct

    d = spec.draw(0)
    plant = d.plant
    if not isinstance(plant, OneLinkRobot):
        raise SystemExit("the python-control comparison uses the one-link robot (eq. 11)")
    a1, a2, a3 = plant.alpha1, plant.alpha2, plant.alpha3

    def updfcn(t, x, u, params):
        return np.array([x[1], -a1 * x[1] + a2 * x[1] * x[1] * math.cos(x[0])
                         - a3 * math.sin(x[0]) + u[0]])

    sys_ = ct.nlsys(updfcn, None, inputs=1, states=2, outputs=2, name="one_link")
    law = spec.make_law()
    act = ExtendedHysteresis(d.hyst, d.v0, d.u0)
    law.reset(act.state[0])
    period = spec.control_period
    steps = round(spec.duration / period)
    x = np.array(d.x0, dtype=float)
    xs = [x]
    v_hold = act.state[0]
    every = max(1, steps // 100)
    t0 = time.perf_counter()
    for k in range(steps):
        out = law.compute(x)
        v = out.v if math.isfinite(out.v) else v_hold
        u = act.step(v)
        v_hold = v
        resp = ct.input_output_response(sys_, [k * period, (k + 1) * period], u, x,
                                        solve_ivp_method="RK45",
                                        solve_ivp_kwargs={"rtol": 1e-8, "atol": 1e-10})
        x = np.asarray(resp.states)[:, -1]
        xs.append(x)
        if (k + 1) % every == 0:
            _bar("python-control (steps)")(k + 1, steps)
    wall = time.perf_counter() - t0
    xs_arr = np.array(xs)
    n = min(len(xs_arr), len(reference.x))
    return wall, float(np.max(np.abs(xs_arr[:n] - reference.x[:n])))


def _verdict(ok: bool) -> str:
    return "met" if ok else "MISSED"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--subset", type=int, default=20, help="scalar runs measured")
    ap.add_argument("--params", default=str(ROOT / "config" / "fig3.yaml"))
    ap.add_argument("--skip-control", action="store_true", help="no python-control part")
    args = ap.parse_args(argv)
    spec = SweepSpec(Run.from_file(args.params), 0, args.duration)
    kernel = "numba kernels"
    warm = SweepSpec(Run.from_file(args.params), 0, 0.01)  # compile / load the caches
    bench_batch(warm, 2)
    bench_scalar(warm, 1)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    batch_wall = bench_batch(spec, args.runs)
    per_scalar, ref = bench_scalar(spec, args.subset)
    scalar_total = per_scalar * args.runs
    pc_wall = pc_err = math.nan
    if not args.skip_control:
        try:
            pc_wall, pc_err = bench_python_control(spec, ref)
        except ImportError:
            print("python-control not installed: pip install -r requirements-bench.txt")
    per_batch = batch_wall / args.runs
    print(f"\nbench_batch  {time.strftime('%Y-%m-%d %H:%M')}  {platform.machine()}, "
          f"{os.cpu_count()} cpus, load {load:.1f}, python {platform.python_version()}, "
          f"numpy {np.__version__}, {kernel}")
    print(f"loop: {Path(args.params).name}, {args.runs} runs x {args.duration:g} s at "
          f"{1 / spec.control_period:g} Hz, RK4 dt {spec.dt:g}")
    print(f"{'path':<44} {'wall [s]':>10} {'per run [s]':>12}")
    print(f"{'batch (one process, setup included)':<44} {batch_wall:>10.2f} {per_batch:>12.4f}")
    print(f"{f'scalar, {args.subset} runs measured, x {args.runs} extrapolated':<44} "
          f"{scalar_total:>10.1f} {per_scalar:>12.4f}")
    if math.isfinite(pc_wall):
        print(f"{'python-control input_output_response, run 0':<44} {pc_wall:>10.2f} "
              f"{pc_wall:>12.4f}   (max |dx| to scalar {pc_err:.1e})")
    ratio = scalar_total / batch_wall
    print(f"ratio batch vs scalar            {ratio:8.1f}x  (target >= 30x: "
          f"{_verdict(ratio >= 30)}; {args.runs} runs in {batch_wall:.1f} s, target <= 20 s: "
          f"{_verdict(batch_wall <= 20)})")
    if math.isfinite(pc_wall):
        print(f"ratio scalar vs python-control   {pc_wall / per_scalar:8.1f}x")
        print(f"ratio batch vs python-control    {pc_wall / per_batch:8.1f}x  (per run; "
              f"target >= 50x: {_verdict(pc_wall / per_batch >= 50)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
