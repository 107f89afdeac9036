"""One simulate run and a batch against python-control, measured side by side.

Usage::

    python bench/bench_batch.py [--durations 2 5] [--repeat 5] [--runs 1000] [--params F]

In one process, warm (the kernels loaded first):

1. **one run**: ``hyst-vsc simulate PARAMS`` in process -- :meth:`Run.simulate` of the
   file (objects built, the compiled loop, the SimResult), median of REPEAT, for each
   duration; beside it the same run in the Python loop (``compiled=False``) and the same
   loop with python-control 0.10 (the plant a ``control.nlsys``, eq. 11, integrated over
   each control period by ``input_output_response``, RK45, rtol 1e-8, atol 1e-10; the
   same law and actuator objects between periods, ZOH).  Target: >= 50x python-control.
2. **batch** (``--runs`` > 0): the runs of ``hyst-vsc sweep PARAMS -n RUNS`` with
   :func:`~hyst_vsc_ros.core.batch_sim.simulate_batch` (one process, set-up included)
   against the same runs one by one with ``simulate`` (a SUBSET measured, extrapolated)
   and against python-control per run.

Each target is followed by ``met`` or ``MISSED``.  Figures only: nothing is asserted.
python-control is a bench-only extra: ``pip install -r requirements-bench.txt``.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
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


def bench_python_control(run: Run, duration: float, reference) -> tuple[float, float]:
    """Seconds for the run with python-control, and its max |Δx| to ``reference``."""
    import control as ct

    objs = run.build()
    plant = objs["plant"]
    if not isinstance(plant, OneLinkRobot):
        raise SystemExit("the python-control comparison uses the one-link robot (eq. 11)")
    a1, a2, a3 = plant.alpha1, plant.alpha2, plant.alpha3

    def updfcn(t, x, u, params):
        return np.array([x[1], -a1 * x[1] + a2 * x[1] * x[1] * math.cos(x[0])
                         - a3 * math.sin(x[0]) + u[0]])

    sys_ = ct.nlsys(updfcn, None, inputs=1, states=2, outputs=2, name="one_link")
    law, act = objs["law"], objs["actuator"]
    law.reset(act.state[0])
    period = run.control_period
    steps = round(duration / period)
    x = np.array(objs["x0"], dtype=float)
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
            _bar(f"python-control {duration:g} s (steps)")(k + 1, steps)
    wall = time.perf_counter() - t0
    xs_arr = np.array(xs)
    n = min(len(xs_arr), len(reference.x))
    return wall, float(np.max(np.abs(xs_arr[:n] - reference.x[:n])))


def _median_time(fn, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def one_run(params: str, durations: list[float], repeat: int, control: bool
            ) -> dict[float, float]:
    """Part 1 (module docstring): the table of one simulate run against python-control;
    python-control's seconds per duration."""
    run = Run.from_file(params)
    run.simulate(0.01)  # load the kernels
    print(f"one run: hyst-vsc simulate {Path(params).name} in process (Run.simulate: "
          f"objects, loop, result), median of {repeat}")
    print(f"{'simulated':>9} {'compiled [s]':>13} {'python loop [s]':>16} "
          f"{'python-control [s]':>19} {'ratio':>8}  target >= 50x")
    out = {}
    for duration in durations:
        ours, ref = _median_time(lambda d=duration: run.simulate(d), repeat)
        slow, _ = _median_time(lambda d=duration: _python_loop(run, d), min(repeat, 3))
        pc = err = math.nan
        if control:
            pc, err = bench_python_control(run, duration, ref)
        ratio = pc / ours
        verdict = _verdict(ratio >= 50) if math.isfinite(ratio) else "(no python-control)"
        print(f"{duration:>8g}s {ours:>13.4f} {slow:>16.4f} {pc:>19.2f} {ratio:>7.0f}x  "
              f"{verdict}   (max |dx| to python-control {err:.1e})")
        out[duration] = pc
    return out


def _python_loop(run: Run, duration: float):
    objs = run.build()
    return simulate(objs["plant"], objs["actuator"], objs["law"], objs["x0"], duration,
                    run.control_period, run.dt, surface=objs["law"].surface, compiled=False)


def _verdict(ok: bool) -> str:
    return "met" if ok else "MISSED"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--durations", type=float, nargs="+", default=[2.0, 5.0])
    ap.add_argument("--repeat", type=int, default=5, help="one-run repeats (median)")
    ap.add_argument("--runs", type=int, default=1000, help="batch runs (0: no batch part)")
    ap.add_argument("--duration", type=float, default=5.0, help="simulated s of a batch run")
    ap.add_argument("--subset", type=int, default=20, help="scalar runs measured")
    ap.add_argument("--params", default=str(ROOT / "config" / "fig3.yaml"))
    ap.add_argument("--skip-control", action="store_true", help="no python-control part")
    args = ap.parse_args(argv)
    try:
        import control
        has_control = not args.skip_control
    except ImportError:
        print("python-control not installed: pip install -r requirements-bench.txt")
        has_control = False
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    print(f"bench_batch  {time.strftime('%Y-%m-%d %H:%M')}  {platform.machine()}, "
          f"{os.cpu_count()} cpus, load {load:.1f}, python {platform.python_version()}, "
          f"numpy {np.__version__}")
    control = one_run(args.params, args.durations, args.repeat, has_control)
    if args.runs <= 0:
        return 0
    spec = SweepSpec(Run.from_file(args.params), 0, args.duration)
    warm = SweepSpec(Run.from_file(args.params), 0, 0.01)  # compile / load the caches
    bench_batch(warm, 2)
    bench_scalar(warm, 1)
    batch_wall = bench_batch(spec, args.runs)
    per_scalar, ref = bench_scalar(spec, args.subset)
    scalar_total = per_scalar * args.runs
    pc_wall = control.get(args.duration, math.nan)
    if has_control and not math.isfinite(pc_wall):
        pc_wall, _ = bench_python_control(Run.from_file(args.params), args.duration, ref)
    per_batch = batch_wall / args.runs
    print(f"\nbatch: {Path(args.params).name}, {args.runs} runs x {args.duration:g} s at "
          f"{1 / spec.control_period:g} Hz, RK4 dt {spec.dt:g}, load "
          f"{os.getloadavg()[0]:.1f}")
    print(f"{'path':<44} {'wall [s]':>10} {'per run [s]':>12}")
    print(f"{'batch (one process, setup included)':<44} {batch_wall:>10.2f} {per_batch:>12.4f}")
    print(f"{f'simulate, {args.subset} runs measured, x {args.runs} extrapolated':<44} "
          f"{scalar_total:>10.1f} {per_scalar:>12.4f}")
    print(f"ratio batch vs simulate one by one  {scalar_total / batch_wall:8.1f}x")
    if math.isfinite(pc_wall):
        print(f"ratio batch vs python-control       {pc_wall / per_batch:8.1f}x  (per run)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
