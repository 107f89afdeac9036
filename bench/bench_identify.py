"""Benchmark and targets of ``hyst-vsc identify`` (docs/identification.md).

    .venv/bin/python bench/bench_identify.py              # everything (~10 min here)
    .venv/bin/python bench/bench_identify.py --quick      # 5 sets, 10 seeds (~1 min)
    .venv/bin/python bench/bench_identify.py --only time  # the 100 000-sample timing

Prints

* ``time``: identify on 100 000 samples (100 s of the exciter at 1 kHz, noise 1e-3),
  the function alone (scipy imported before) and the whole command (a new process),
  wall and CPU against the 5 s target with the load average, and where the whole
  command's time goes (imports, CSV, classification, LPs, refinement, files, PNG);
* ``noiseless``: N TRUE parameter sets from the paper's box, 20 s at 1 kHz: the largest
  relative error of any parameter (target <= 1e-6);
* ``noise``: for delta in 1e-4, 1e-3, 1e-2 and S seeds (a TRUE set and a noise draw
  each): how often the truth is inside the box (target 100 %), and the largest half
  width / paper rho at 20 s (target <= 1/20 at delta = 1e-3);
* ``widths``: the box's half widths for 5 s, 20 s and 80 s of data;
* ``gain``: the same TRUE actuator and plant (config/fig3.yaml, seed 1), the law on the
  paper's box vs on a box identified from 20 s at delta = 1e-3: final error, TV of u,
  control effort, for epsilon = 0 (switching) and the file's 0.05;
* ``plant``: identify-plant on 10 s records of the three plants (TRUE from ±25 %,
  uniform noise delta on x1, x2 and u, seeds/10 seeds per delta): how often the truth
  is inside the box, the widths for 5, 20, 40 s, and (``--plant-png``) the picture.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hyst_vsc_ros.core.excitation import ExcitationSpec, excitation  # noqa: E402
from hyst_vsc_ros.core.hysteresis import (  # noqa: E402
    PARAM_NAMES,
    ExtendedHysteresis,
    HysteresisParams,
)
from hyst_vsc_ros.core.identify import identify  # noqa: E402
from hyst_vsc_ros.core.identify_path import simulate_path  # noqa: E402
from hyst_vsc_ros.core.uncertainty import UncertaintyBox  # noqa: E402

BOX = UncertaintyBox.relative(HysteresisParams.section5())
RHO = {**{f"m_{j}": BOX.rho_m[j] for j in "rltbsi"}, **{f"c_{j}": BOX.rho_c[j] for j in "rltb"}}
FIG3 = ROOT / "config" / "fig3.yaml"


def data(p: HysteresisParams, duration: float, delta: float, seed: int):
    _, v = excitation(ExcitationSpec.for_box(BOX, duration=duration))
    u = simulate_path(p.as_array(), v, *ExtendedHysteresis(p, float(v[0])).state)
    if delta > 0:
        u = u + np.random.default_rng(seed).uniform(-delta, delta, len(u))
    return v, u


TARGET_S = 5.0


def _load() -> str:
    return "load average " + ", ".join(f"{x:.1f}" for x in os.getloadavg())


#: Run by bench_time in a fresh interpreter: the command's imports timed from its start.
_PHASES = """
import sys, time
start = [time.perf_counter(), time.process_time()]
import hyst_vsc_ros.commands.identify
sys.path.insert(0, {bench!r})
import bench_identify
bench_identify._phases({csv!r}, {out!r}, start)
"""


def _phases(csv: str, out: str, last: list[float]) -> None:
    """The whole command's steps in this fresh process, wall and CPU of each (``last``:
    the process's start; the command module is imported already)."""
    marks: list[tuple[str, float, float]] = []

    def mark(name: str) -> None:
        now = (time.perf_counter(), time.process_time())
        marks.append((name, now[0] - last[0], now[1] - last[1]))
        last[:] = now

    from hyst_vsc_ros.commands import identify as cmd
    mark("start and import the command (numpy, numba via core.hysteresis, ...)")
    importlib.import_module("scipy.optimize")
    importlib.import_module("scipy.spatial")
    mark("import scipy.optimize, scipy.spatial")
    from hyst_vsc_ros.core import identify as core
    from hyst_vsc_ros.io.measurements import read_record, write_csv

    rec = read_record(csv)
    mark(f"read the CSV ({len(rec)} rows)")
    spent = {"classification": 0.0, "line sets and margins (LPs)": 0.0,
             "refinement (least squares)": 0.0}

    def timed(fn, key):
        def inner(*a, **k):
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                spent[key] += time.perf_counter() - t0
        return inner

    core.classify = timed(core.classify, "classification")
    core.line_set = timed(core.line_set, "line sets and margins (LPs)")
    core._margin_for = timed(core._margin_for, "line sets and margins (LPs)")
    core._refine = timed(core._refine, "refinement (least squares)")
    ident = core.identify(rec.v, rec.u, noise=1e-3)
    mark("identify()")
    marks += [(f"  of which {k}", v, math.nan) for k, v in spent.items()]
    data = cmd.summary(rec, ident, 0.0)
    Path(out).mkdir(parents=True, exist_ok=True)
    (Path(out) / "identify.json").write_text(cmd.json_text(data))
    mark("summary and identify.json")
    write_csv(Path(out) / "samples.csv", rec.t, rec.v, rec.u, {
        "u_identified": rec.u - ident.residual, "segment": ident.segment.astype(float),
        "used": ident.used.astype(float)})
    mark("samples.csv")
    from hyst_vsc_ros.plotting.identify import identify_figure
    mark("import the plotting (matplotlib)")
    identify_figure(rec.t, rec.v, rec.u, ident, Path(out) / "identify.png")
    mark("identify.png")
    for name, wall, cpu in marks:
        tail = "" if math.isnan(cpu) else f"  CPU {cpu:5.2f} s"
        print(f"  {name:<66} wall {wall:5.2f} s{tail}")


def bench_time() -> None:
    importlib.import_module("scipy.optimize")  # the import is not identify's time
    importlib.import_module("scipy.spatial")

    p = BOX.sample(1, 7)[0]
    v, u = data(p, 100.0, 1e-3, 0)
    best, cpu = [], []
    for _ in range(3):
        t0, c0 = time.perf_counter(), time.process_time()
        ident = identify(v, u, noise=1e-3)
        best.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    assert ident.contains(p)
    verdict = "met" if min(best) <= TARGET_S else "MISSED"
    print(f"time: identify() on {len(v)} samples (noise 1e-3, box): wall best "
          f"{min(best):.2f} s, worst {max(best):.2f} s of 3, CPU best {min(cpu):.2f} s "
          f"(target <= {TARGET_S:g} s: {verdict}); {_load()}")
    with tempfile.TemporaryDirectory() as tmp:
        t = np.arange(len(v)) * 1e-3
        np.savetxt(f"{tmp}/r.csv", np.column_stack([t, v, u]), delimiter=",",
                   header="t,v,u", comments="", fmt="%.17g")
        walls, cpus = [], []
        for k in range(3):
            r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "hyst_vsc_ros.cli", "identify",
                            f"{tmp}/r.csv", "--base", str(FIG3), "--out", f"{tmp}/out{k}",
                            "--noise", "1e-3"], check=True, capture_output=True, cwd=ROOT)
            walls.append(time.perf_counter() - t0)
            r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpus.append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
        verdict = "met" if min(walls) <= TARGET_S else "MISSED"
        print(f"time: hyst-vsc identify on the same {len(v)} samples as a CSV, the whole "
              f"command (a new process: imports, CSV, identify, JSON, samples.csv, PNG): "
              f"wall best {min(walls):.2f} s, worst {max(walls):.2f} s of 3, CPU best "
              f"{min(cpus):.2f} s (target <= {TARGET_S:g} s: {verdict}); {_load()}")
        print("time: where the whole command's time goes (one fresh process):")
        code = _PHASES.format(bench=str(ROOT / "bench"), csv=f"{tmp}/r.csv",
                              out=f"{tmp}/phases")
        subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def bench_noiseless(n: int) -> None:
    worst, slowest = 0.0, 0.0
    for k, p in enumerate(BOX.sample(n, 1000)):
        v, u = data(p, 20.0, 0.0, k)
        t0 = time.perf_counter()
        ident = identify(v, u)
        slowest = max(slowest, time.perf_counter() - t0)
        err = np.max(np.abs(ident.params.as_array() - p.as_array()) / np.abs(p.as_array()))
        worst = max(worst, float(err))
    print(f"noiseless: {n} TRUE sets, 20 s at 1 kHz: worst relative error of any parameter "
          f"{worst:.2e} (target <= 1e-6); slowest identify {slowest:.2f} s")


def bench_noise(seeds: int) -> None:
    for delta in (1e-4, 1e-3, 1e-2):
        inside, ratio = 0, 0.0
        for s in range(seeds):
            p = BOX.sample(1, 5000 + s)[0]
            v, u = data(p, 20.0, delta, s)
            ident = identify(v, u, noise=delta)
            inside += ident.contains(p)
            ratio = max(ratio, max(0.5 * (hi - lo) / RHO[k] for k, (lo, hi) in
                                   ident.box.items()))
        print(f"noise: delta {delta:g}, {seeds} seeds, 20 s: truth inside the box in "
              f"{inside}/{seeds} ({100 * inside / seeds:.1f} %); largest half width / "
              f"paper rho {ratio:.2e} (1/{1 / ratio:.0f})")


def bench_widths() -> None:
    p = BOX.sample(1, 11)[0]
    print("widths: half widths of the box, delta 1e-3, one TRUE set, one noise draw")
    print("  " + f"{'data':>6}" + "".join(f"{k:>10}" for k in PARAM_NAMES))
    for duration in (5.0, 20.0, 80.0):
        v, u = data(p, duration, 1e-3, 3)
        ident = identify(v, u, noise=1e-3)
        assert ident.contains(p)
        print("  " + f"{duration:5g}s" + "".join(
            f"{0.5 * (ident.box[k][1] - ident.box[k][0]):10.2e}" for k in PARAM_NAMES))


def _plant_noisy(model: str, seed: int, duration: float, delta: float):
    from hyst_vsc_ros.core.identify_plant_excitation import plant_record
    from hyst_vsc_ros.core.plants import PLANTS

    cls = PLANTS[model]
    nominal = cls(**{q.name: q.default for q in cls.parameters})
    true = nominal.perturbed(5000 + seed, 0.25)
    t, x, u = plant_record(true, nominal, duration, seed)
    rng = np.random.default_rng(seed)
    return (nominal, true, t, x + rng.uniform(-delta, delta, x.shape),
            u + rng.uniform(-delta, delta, u.shape))


def bench_plant(seeds: int, png: str | None = None) -> None:
    from hyst_vsc_ros.core.identify_plant import identify_plant

    for model in ("one_link", "mass_spring_damper", "cart_pendulum"):
        for delta in (1e-4, 1e-3, 1e-2):
            inside, ratio, slowest = 0, 0.0, 0.0
            for s in range(seeds):
                nominal, true, t, x, u = _plant_noisy(model, s, 10.0, delta)
                rho = nominal.relative_bounds(0.25)
                t0 = time.perf_counter()
                ident = identify_plant(nominal, t, x, u, noise_x=(delta, delta),
                                       noise_u=delta, prior_rho=rho)
                slowest = max(slowest, time.perf_counter() - t0)
                inside += ident.contains(true.params())
                ratio = max(ratio, max(h / rho[k] for k, h in ident.half_widths().items()))
            print(f"plant: {model}, delta {delta:g} on x1, x2 and u, {seeds} seeds, 10 s: "
                  f"truth inside the box in {inside}/{seeds}; largest half width / prior "
                  f"rho (25 %) {ratio:.3g}; slowest {slowest:.1f} s")
    print("plant widths: one_link, delta 1e-3, one TRUE set and noise draw, half widths")
    for duration in (5.0, 20.0, 40.0):
        nominal, true, t, x, u = _plant_noisy("one_link", 3, duration, 1e-3)
        ident = identify_plant(nominal, t, x, u, noise_x=(1e-3, 1e-3), noise_u=1e-3,
                               prior_rho=nominal.relative_bounds(0.25))
        assert ident.contains(true.params())
        print(f"  {duration:4g} s: " + ", ".join(f"{k} {h:.3g}" for k, h in
                                               ident.half_widths().items())
              + "; budget " + ", ".join(f"{k} {v:.2g}" for k, v in ident.budget.items()))
    if png:
        from hyst_vsc_ros import cli
        from hyst_vsc_ros.io.measurements import write_plant_log

        nominal, true, t, x, u = _plant_noisy("one_link", 1, 20.0, 1e-3)
        with tempfile.TemporaryDirectory() as tmp:
            write_plant_log(f"{tmp}/plant", t, x, u, {"true_plant": true.params()})
            with contextlib.redirect_stdout(io.StringIO()):
                cli.main(["identify-plant", f"{tmp}/plant", "--base", str(FIG3), "--out",
                          f"{tmp}/id", "--noise-x1", "1e-3", "--noise-x2", "1e-3",
                          "--noise-u", "1e-3"])
            Path(png).write_bytes(Path(f"{tmp}/id/identify_plant.png").read_bytes())
        print(f"  figure: {png} (TRUE {true.params()})")


def bench_gain(png: str | None = None) -> None:
    from hyst_vsc_ros import cli, experiment
    from hyst_vsc_ros.core import metrics
    from hyst_vsc_ros.core.simulate import simulate
    from hyst_vsc_ros.offline import Run

    with tempfile.TemporaryDirectory() as tmp:
        quiet = {"stdout": subprocess.DEVNULL}
        subprocess.run([sys.executable, "-m", "hyst_vsc_ros.cli", "excite", str(FIG3),
                        "--out", f"{tmp}/ex", "--measurement-noise", "1e-3"], check=True,
                       cwd=ROOT, **quiet, stderr=subprocess.DEVNULL)
        with contextlib.redirect_stdout(io.StringIO()), \
                contextlib.redirect_stderr(io.StringIO()):
            code = cli.main(["identify", f"{tmp}/ex/log", "--base", str(FIG3), "--out",
                             f"{tmp}/id", "--noise", "1e-3", "--no-plot"])
        assert code == 0
        identified = Path(f"{tmp}/id/identified.yaml")
        paper = Run.from_file(FIG3)
        truth = paper.true_hysteresis()
        plant = experiment.true_plant(paper.params["plant"])
        x0 = experiment.initial_state(paper.params["plant"])
        print("gain: same TRUE actuator and plant (config/fig3.yaml, seed 1), 5 s, lambda 7")
        print(f"  {'epsilon':>7} {'box':>10} {'final |e|':>10} {'TV(u)':>9} {'effort':>7}")
        runs = {}
        for eps in (0.0, 0.05):
            for name, path in (("paper", FIG3), ("identified", identified)):
                run = Run.from_file(path, {"epsilon": eps})
                law = experiment.make_law(run.params["controller"])
                act = experiment.make_actuator(paper.params["actuator"], truth)
                res = simulate(plant, act, law, x0, 5.0, control_period=run.control_period,
                               dt=run.dt, surface=law.surface)
                e = res.x[:, 0] - run.value("controller", "x_ref")
                runs[eps, name] = res
                print(f"  {eps:7g} {name:>10} {metrics.final_error(e):10.2e} "
                      f"{metrics.total_variation(res.u):9.1f} "
                      f"{metrics.control_effort(res.t, res.u):7.2f}")


        if png:
            _gain_figure(runs, png)
            print(f"  figure: {png}")


def _gain_figure(runs: dict, png: str) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(13, 7.5), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True)
    colors = {"paper": "tab:red", "identified": "tab:blue"}
    for col, eps in enumerate((0.0, 0.05)):
        for name in ("paper", "identified"):
            res = runs[eps, name]
            axes[0, col].plot(res.t, res.x[:, 0], color=colors[name], lw=1,
                              label=f"law on the {name} box")
            axes[1, col].plot(res.t, res.u, color=colors[name], lw=0.6, alpha=0.8,
                              label=f"u, {name} box")
        axes[0, col].set_title(f"epsilon = {eps:g}" + (" (switching)" if eps == 0 else
                                                        " (boundary layer, Fig. 3)"))
        axes[0, col].set_ylabel("x1, link angle [rad]")
        axes[1, col].set_ylabel("u, actuator output (the plant's input)")
        axes[1, col].set_xlabel("t [s]")
        for ax in axes[:, col]:
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
    fig.suptitle("same TRUE actuator and plant (config/fig3.yaml, seed 1): Theorem 3.1 "
                 "designed on the paper's box vs on the identified box")
    fig.savefig(png, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="5 sets, 10 seeds")
    ap.add_argument("--sets", type=int, default=50, help="noiseless TRUE sets (50)")
    ap.add_argument("--seeds", type=int, default=200, help="noise seeds per delta (200)")
    ap.add_argument("--only", choices=("time", "noiseless", "noise", "widths", "gain",
                                       "plant"))
    ap.add_argument("--gain-png", default=None, help="write the gain runs' figure here")
    ap.add_argument("--plant-png", default=None, help="write identify-plant's figure here")
    args = ap.parse_args()
    sets, seeds = (5, 10) if args.quick else (args.sets, args.seeds)
    parts = {"time": bench_time, "noiseless": lambda: bench_noiseless(sets),
             "noise": lambda: bench_noise(seeds), "widths": bench_widths,
             "gain": lambda: bench_gain(args.gain_png),
             "plant": lambda: bench_plant(max(2, seeds // 10), args.plant_png)}
    for name, fn in parts.items():
        if args.only in (None, name):
            fn()
            sys.stdout.flush()


if __name__ == "__main__":
    main()
