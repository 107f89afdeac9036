"""``hyst-vsc sweep``: every row of sweep.json is exactly the run that was simulated.

A row is re-simulated from the row alone (its TRUE plant and actuator parameters and
initial state, the law's parameters stored beside the rows) with the scalar reference
simulator, and must give the same metrics bit for bit (engine ``scalar``) or to the
batch engine's tolerance.  The recorded truth must also be what the parameter file
gives with ``seed = SEED + i``, the rule the nodes use.
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hyst_vsc_ros import experiment
from hyst_vsc_ros.commands import sweep
from hyst_vsc_ros.core.hysteresis import PARAM_NAMES, ExtendedHysteresis, HysteresisParams
from hyst_vsc_ros.core.metrics import compute_metrics
from hyst_vsc_ros.core.simulate import simulate
from hyst_vsc_ros.distributed import run_chunks

CONFIG = Path(__file__).resolve().parents[1] / "config"

pytestmark = pytest.mark.slow  # three sweeps of five runs

_NOT_METRICS = {"index", "seed", "error", "success", "run_wall"}


def _run_sweep(tmp_path: Path, *extra: str, name: str = "out") -> dict:
    out = tmp_path / name
    code = sweep.main([str(CONFIG / "fig3.yaml"), "-n", "5", "--seed", "11",
                       "--duration", "0.4", "--out", str(out), *extra])
    assert code in (0, 1)  # 1: not every short run settles
    return json.loads((out / "sweep.json").read_text())


def _resimulate(doc: dict, row: dict):
    """The run of ``row`` built from the row and the stored law parameters only."""
    plant_nominal = experiment.plant_nominal(doc["controller"])
    assert row["plant.model"] == type(plant_nominal).__name__
    plant = plant_nominal.with_params(**{k: row[f"plant.{k}"]
                                         for k in plant_nominal.param_names})
    hyst = HysteresisParams(**{k: row[f"hyst.{k}"] for k in PARAM_NAMES})
    law = experiment.make_law(doc["controller"])
    res = simulate(plant, ExtendedHysteresis(hyst, row["initial.v"], row["initial.u"]), law,
                   [row["initial.x1"], row["initial.x2"]], doc["duration"],
                   control_period=doc["control_period"], dt=doc["dt"],
                   surface=getattr(law, "surface", None))
    target = float(doc["controller"].get("x_ref", 0.0))
    return compute_metrics(res, hyst, target=target).as_dict()


def _metric_keys(row: dict) -> list[str]:
    return [k for k in row if k not in _NOT_METRICS
            and not k.startswith(("plant.", "hyst.", "initial."))]


def _same(a: float | None, b: float) -> bool:
    """sweep.json (strict JSON) writes a non-finite metric as null."""
    if a is None:
        return isinstance(b, float) and not math.isfinite(b)
    return (isinstance(a, float) and isinstance(b, float) and math.isnan(a)
            and math.isnan(b)) or a == b


def test_rows_record_the_simulated_truth_and_resimulate_bit_for_bit(tmp_path):
    doc = _run_sweep(tmp_path, "--engine", "scalar", "--workers", "2")
    rows = doc["runs"]
    assert [r["index"] for r in rows] == list(range(5))
    assert [r["seed"] for r in rows] == [11 + i for i in range(5)]
    for row in rows:
        assert row["error"] == ""
        # the truth recorded is what the file gives with seed = SEED + i (the nodes' rule)
        p = {**doc["controller"], "seed": row["seed"]}
        truth = experiment.true_hysteresis(p)
        assert [row[f"hyst.{k}"] for k in PARAM_NAMES] == list(truth.as_array())
        assert row["plant.alpha1"] == experiment.true_plant(p).alpha1
        again = _resimulate(doc, row)
        keys = _metric_keys(row)
        assert "settling_time" in keys and "total_variation" in keys
        assert set(keys) == set(again)
        for k in keys:
            assert _same(row[k], again[k]), (row["index"], k, row[k], again[k])
    # the draws differ from each other and from the nominal actuator
    m_r = [r["hyst.m_r"] for r in rows]
    assert len(set(m_r)) == 5 and experiment.hysteresis_nominal({}).m_r not in m_r


def test_the_engines_agree_and_the_batch_rows_resimulate(tmp_path):
    scalar = _run_sweep(tmp_path, "--engine", "scalar", "--workers", "1", name="s")
    batch = _run_sweep(tmp_path, "--engine", "batch", "--workers", "2", "--chunk-size", "2",
                       name="b")
    assert batch["engine"] == "batch"
    for rs, rb in zip(scalar["runs"], batch["runs"], strict=True):
        assert {k: rs[k] for k in rs if k.startswith(("plant.", "hyst.", "initial."))} == \
               {k: rb[k] for k in rb if k.startswith(("plant.", "hyst.", "initial."))}
        again = _resimulate(batch, rb)
        for k in _metric_keys(rb):
            a, b = rb[k], again[k]
            if isinstance(a, float) and math.isfinite(a):
                assert b == pytest.approx(a, rel=1e-7, abs=1e-9), (k, a, b)
            else:
                assert _same(a, b), (k, a, b)


def test_sweep_summary_counts_every_run(tmp_path):
    doc = _run_sweep(tmp_path, "--engine", "batch", "--workers", "1")
    assert doc["n"] == 5 and len(doc["runs"]) == 5
    ok = np.mean([r["success"] for r in doc["runs"]])
    assert doc["success_rate"] == pytest.approx(ok)


_WARM: dict[str, int] = {}


def _warm_up() -> None:
    _WARM["by"] = os.getpid()


def _who(chunk: list[int]) -> list[tuple[int | None, int]]:
    return [(_WARM.get("by"), os.getpid()) for _ in chunk]


@pytest.mark.skipif("fork" not in mp.get_all_start_methods(), reason="no fork start method")
def test_a_local_pool_inherits_what_the_warm_up_loaded_in_the_parent():
    _WARM.clear()
    out = run_chunks([[0], [1], [2]], _who, workers=2, warm_up=_warm_up)
    rows = [r for chunk in out for r in chunk]
    assert len(rows) == 3
    for warmed_by, pid in rows:
        assert warmed_by == os.getpid() and pid != os.getpid()  # forked after the warm-up
    _WARM.clear()
    assert run_chunks([[0]], _who, workers=2, warm_up=_warm_up) == [[(None, os.getpid())]]


@pytest.mark.parametrize("seed, n", [(-5, 10), (2**31 - 3, 5)])
def test_a_seed_out_of_range_is_refused_before_anything_runs(tmp_path, capsys, seed, n):
    out = tmp_path / "out"
    code = sweep.main([str(CONFIG / "fig3.yaml"), "-n", str(n), "--seed", str(seed),
                       "--duration", "0.01", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and not out.exists()
    assert err.startswith("hyst-vsc sweep: error: seed must be") and err.count("\n") == 1


def test_the_sweep_png_names_its_failed_runs_in_a_banner():
    """A sweep with failed runs drew histograms of the rest that looked fine (only the
    title's success rate said otherwise); now a red banner counts them by kind."""
    from hyst_vsc_ros.plotting.figures import montecarlo_summary_figure
    from hyst_vsc_ros.studies.montecarlo import MonteCarloResult

    def run(i: int, **kw) -> dict:
        base = {"index": i, "settling_time": 0.6, "final_error": 0.003,
                "interior_fraction": 0.1, "total_variation": 390.0, "success": True}
        return {**base, **kw}

    runs = [run(0), run(1), run(2, success=False, diverged=True, settling_time=math.inf),
            run(3, success=False, error="ValueError: x"),
            run(4, success=False, settling_time=math.inf)]
    mc = MonteCarloResult(runs, {}, 0.4, len(runs), 0, 1, 0.0)
    texts = [" ".join(t.get_text().split()) for t in montecarlo_summary_figure(mc).texts]
    assert ("FAILED runs: 3 of 5 (1 raised an error, 1 diverged, 1 did not settle); the "
            "histograms bin only finite values") in texts
    whole = MonteCarloResult(runs[:2], {}, 1.0, 2, 0, 1, 0.0)
    assert not any("FAILED" in t.get_text() for t in montecarlo_summary_figure(whole).texts)


_KILLER = """
import os, signal, sys
from hyst_vsc_ros.distributed import run_chunks

def task(chunk):
    if chunk == [1]:
        os.kill(os.getpid(), signal.SIGKILL)  # what the kernel's OOM killer does
    return chunk

if __name__ == "__main__":
    try:
        run_chunks([[0], [1], [2], [3]], task, workers=2)
    except ChildProcessError as err:
        print(err)
        sys.exit(3)
"""


@pytest.mark.skipif("fork" not in mp.get_all_start_methods(), reason="no fork start method")
def test_a_worker_killed_in_its_task_ends_the_pool_with_an_error_not_a_hang(tmp_path):
    """multiprocessing.Pool replaces a worker that dies and waits for its lost result for
    ever; the run must end, saying which worker ended and how."""
    script = tmp_path / "killer.py"
    script.write_text(_KILLER)
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=120, cwd=tmp_path)
    assert proc.returncode == 3, proc.stdout + proc.stderr
    assert "ended before its task was done (killed by signal 9 (SIGKILL" in proc.stdout
