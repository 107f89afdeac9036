"""``hyst-vsc sweep`` as a user runs it (the whole command) against python-control.

Usage::

    python bench/bench_sweep.py [--runs 200 1000] [--repeat 3] [--params F] [--out]
                                [--workers W] [--skip-control]

In one run, side by side:

1. a warm-up sweep (2 runs of 0.01 s) that loads numba's cache, or compiles it on a
   first run: not timed, so the figures are those of a warm cache;
2. for each RUNS: ``hyst-vsc sweep PARAMS -n RUNS`` in a new process, REPEAT times
   (start-up, draws, kernels, worker processes, metrics, JSON and, with ``--out``, the
   PNG all included); the median wall time, the CPU time of the command and its
   workers, and the load average before and after;
3. python-control 0.10: run 0 of the same loop for the file's duration with
   ``control.input_output_response`` (the comparison of ``bench_batch.py``, reused).

Prints the targets of the whole command (-n 1000 in <= 10 s, -n 200 in <= 4 s, and
-n 1000 >= 250x faster than 1000 python-control runs), each followed by ``met`` or
``MISSED``.  Figures only: nothing is asserted.  python-control is a bench-only extra
(``pip install -r requirements-bench.txt``); without it its ratios are skipped, said so.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_batch  # its python-control comparison (it finds the package)

from hyst_vsc_ros.offline import Run

ROOT = Path(__file__).resolve().parents[1]

#: The issue's targets: RUNS -> seconds of wall time for the whole command.
WALL_TARGETS = {200: 4.0, 1000: 10.0}
#: -n 1000 against 1000 python-control runs.
CONTROL_TARGET = 250.0


def sweep_command() -> list[str]:
    """``hyst-vsc`` as installed beside this Python (a user's command), else on PATH,
    else ``python -m hyst_vsc_ros.cli`` (a source checkout)."""
    beside = Path(sys.executable).with_name("hyst-vsc")
    if beside.exists():
        return [str(beside)]
    found = shutil.which("hyst-vsc")
    return [found] if found else [sys.executable, "-m", "hyst_vsc_ros.cli"]


def _load() -> float:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan


def time_command(cmd: list[str]) -> tuple[float, float, int]:
    """(wall s, CPU s of the process and the workers it waited for, exit code)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                          check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode not in (0, 1):  # 1: a run did not succeed (said by the command)
        last = (done.stderr.strip().splitlines() or ["(nothing on stderr)"])[-1]
        raise SystemExit(f"{' '.join(cmd)} failed with exit code {done.returncode}: {last}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, done.returncode


def bench_sweeps(base: list[str], runs: list[int], repeat: int) -> dict[int, dict[str, float]]:
    """Median wall and CPU of ``base + ["-n", RUNS]`` over ``repeat`` processes."""
    out = {}
    for n in runs:
        load0 = _load()
        walls, cpus = [], []
        for k in range(repeat):
            wall, cpu, _ = time_command([*base, "-n", str(n)])
            walls.append(wall)
            cpus.append(cpu)
            print(f"sweep -n {n}: run {k + 1}/{repeat}: {wall:.2f} s wall, {cpu:.2f} s cpu",
                  file=sys.stderr)
        out[n] = {"wall": statistics.median(walls), "wall_min": min(walls),
                  "wall_max": max(walls), "cpu": statistics.median(cpus),
                  "load0": load0, "load1": _load()}
    return out


def bench_control(params: str) -> float:
    """Seconds of python-control for one run of the file (nan: absent)."""
    run = Run.from_file(params)
    try:
        import control  # noqa: F401
    except ImportError:
        print("python-control is not installed (a bench-only extra: pip install -r "
              "requirements-bench.txt): its ratios are skipped")
        return math.nan
    reference = run.simulate()
    wall, err = bench_batch.bench_python_control(run, run.duration, reference)
    print(f"python-control run ({run.duration:g} s simulated): {wall:.2f} s, "
          f"max |dx| to the simulate run {err:.1e}", file=sys.stderr)
    return wall


def _relative(arg: str) -> str:
    """A path inside the checkout as it is written from the checkout's root."""
    path = Path(arg)
    return str(path.relative_to(ROOT)) if path.is_absolute() and path.is_relative_to(ROOT) \
        else arg


def _verdict(ok: bool) -> str:
    return "met" if ok else "MISSED"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, nargs="+", default=[200, 1000])
    ap.add_argument("--repeat", type=int, default=3, help="processes per figure (median)")
    ap.add_argument("--params", default=str(ROOT / "config" / "fig3.yaml"))
    ap.add_argument("--workers", type=int, default=None, help="passed to the sweep")
    ap.add_argument("--out", action="store_true",
                    help="the sweep also writes sweep.json and sweep.png (a temp dir)")
    ap.add_argument("--skip-control", action="store_true", help="no python-control part")
    args = ap.parse_args(argv)
    base = [*sweep_command(), "sweep", args.params]
    if args.workers is not None:
        base += ["--workers", str(args.workers)]
    if args.out:
        import tempfile

        base += ["--out", str(Path(tempfile.mkdtemp(prefix="bench_sweep_")) / "out"),
                 "--force"]
    time_command([*base, "-n", "2", "--duration", "0.01"])  # warm (or fill) the cache
    sweeps = bench_sweeps(base, args.runs, max(1, args.repeat))
    pc = math.nan if args.skip_control else bench_control(args.params)
    print(f"\nbench_sweep  {time.strftime('%Y-%m-%d %H:%M')}  {platform.machine()}, "
          f"{os.cpu_count()} cpus, python {platform.python_version()}")
    shown = [Path(base[0]).name, *(_relative(a) for a in base[1:])]
    print(f"command: {' '.join(shown)} -n RUNS  (warm cache, median of "
          f"{max(1, args.repeat)})")
    print(f"{'runs':>6} {'wall [s]':>9} {'min-max':>13} {'cpu [s]':>8} {'load':>10}"
          f" {'target':>14}")
    for n, s in sweeps.items():
        goal = WALL_TARGETS.get(n)
        verdict = f"<= {goal:g} s: {_verdict(s['wall'] <= goal)}" if goal else ""
        print(f"{n:>6} {s['wall']:>9.2f} {s['wall_min']:>6.2f}-{s['wall_max']:<6.2f} "
              f"{s['cpu']:>8.2f} {s['load0']:>4.1f}-{s['load1']:<5.1f} {verdict:>14}")
    if math.isfinite(pc):
        print(f"python-control input_output_response, run 0: {pc:.2f} s")
        for n, s in sweeps.items():
            ratio = pc * n / s["wall"]
            goal = (f"  (target >= {CONTROL_TARGET:g}x: {_verdict(ratio >= CONTROL_TARGET)})"
                    if n == 1000 else "")
            print(f"ratio sweep -n {n} vs {n} python-control runs  {ratio:8.1f}x{goal}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
