"""Robustness certificate: the covering design, the plan, the numbers and the command.

Independent expectations: the combinatorial property the design promises (every triple
of factors sees all 8 combinations of extremes), the box's own bounds, a re-simulation
of the reported worst case with the scalar simulator, and maxima recomputed from the
per-run rows.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from hyst_vsc_ros import experiment
from hyst_vsc_ros.commands import certify as certify_cmd
from hyst_vsc_ros.core.batch_sim import simulate_batch
from hyst_vsc_ros.core.metrics import compute_metrics
from hyst_vsc_ros.core.simulate import simulate
from hyst_vsc_ros.offline import Run
from hyst_vsc_ros.studies.certify import certify, covering_design, plan_cases

CONFIG = Path(__file__).resolve().parent.parent / "config"

#: Only c_r and alpha3 uncertain: 4 vertices, a few runs of 1 s.
TWO_FACTORS = {
    **{f"rho.m_{j}": 0.0 for j in "tlrbsi"},
    **{f"rho.c_{j}": 0.0 for j in "tlb"},
    "rho.c_r": 0.35, "rho.alpha1": 0.0, "rho.alpha2": 0.0, "rho.alpha3": 8.0,
}


def test_small_designs_are_full_factorials():
    rows, name = covering_design(5)
    assert name == "full" and rows.shape == (32, 5)
    assert len({tuple(r) for r in rows}) == 32


@pytest.mark.parametrize("k", [9, 13, 15, 16])
def test_large_designs_have_strength_three_and_fold_over(k):
    rows, name = covering_design(k, max_full=256)
    assert name == "oa3" and rows.shape[1] == k and len(rows) < 2 ** k
    for cols in itertools.combinations(range(k), 3):
        assert len({tuple(r) for r in rows[:, cols]}) == 8, cols
    as_set = {tuple(r) for r in rows}
    assert all(tuple(~r) in as_set for r in rows)


def test_plan_of_the_section5_box():
    run = Run.from_file(CONFIG / "fig3.yaml")
    plan = plan_cases(run, n_random=3, laws=("theorem", "pd"), x1=(1.0,), x2=(0.0, 1.0),
                      x_ref=(0.0,))
    assert plan.design == "oa3" and len(plan.factors) == 13  # 10 hysteresis + 3 plant
    assert plan.n_vertices + plan.n_skipped_vertices == 32
    n_sets = plan.n_vertices + 3 + 1
    assert len(plan.cases) == n_sets * 2 * (2 + 1)  # theorem x (bound, bank) + pd
    box = experiment.uncertainty_box(run.params["controller"])
    lo, hi = box.interval
    rho_p = experiment.plant_bounds(run.params["plant"])
    nominal_p = experiment.plant_nominal(run.params["plant"]).params()
    for case in plan.cases:
        h = case.hysteresis.as_dict()
        if case.source == "vertex":
            assert all(h[n] in (lo[n], hi[n]) for n in plan.factors if n in h)
            assert all(abs(case.plant[n] - nominal_p[n]) == pytest.approx(rho_p[n])
                       for n in rho_p)
        else:
            assert box.contains(case.hysteresis)
            assert all(abs(case.plant[n] - nominal_p[n]) <= rho_p[n] for n in rho_p)


@pytest.fixture(scope="module")
def small_certificate():
    run = Run.from_file(CONFIG / "fig3.yaml", TWO_FACTORS)
    plan = plan_cases(run, n_random=0, laws=("theorem", "smc"), x1=(1.0,), x2=(0.0,),
                      x_ref=(0.0, 0.3))
    return run, plan, certify(run, plan, simulate_batch, duration=1.5, chunk=5)


def test_certificate_numbers_agree_with_its_runs(small_certificate):
    _, plan, cert = small_certificate
    assert plan.design == "full" and plan.n_vertices == 4
    assert len(cert.rows) == len(plan.cases) == (4 + 1) * 2 * 3
    for label, g in cert.groups.items():
        rows = [r for r in cert.rows
                if (f"{r['law']}/{r['method']}" if r["method"] else r["law"]) == label]
        assert g.n == len(rows) and g.n_success == sum(r["success"] for r in rows)
        for metric, worst in g.worst.items():
            values = [r[metric] for r in rows]
            assert worst["value"] == max(values)
            assert cert.rows[worst["case"]][metric] == worst["value"]
    pairs = cert.comparison()["theorem"]
    assert pairs["n_pairs"] == 10


def test_worst_case_is_reproduced_by_the_scalar_simulator(small_certificate):
    """The reported TRUE parameters and initial state give the reported worst error."""
    run, plan, cert = small_certificate
    worst = cert.groups["theorem/bound"].worst["max_error_tail"]
    case = plan.cases[worst["case"]]
    assert worst["true"] == {**case.hysteresis.as_dict(), **case.plant}
    plant = experiment.plant_nominal(run.params["plant"]).with_params(**case.plant)
    act = experiment.make_actuator(run.params["actuator"], case.hysteresis)
    law = experiment.make_law({**run.params["controller"], "x_ref": case.x_ref})
    res = simulate(plant, act, law, np.array(case.x0), 1.5, run.control_period, run.dt,
                   surface=law.surface)
    m = compute_metrics(res, case.hysteresis, target=case.x_ref, tail_window=0.75)
    assert m.max_error_tail == pytest.approx(worst["value"], rel=1e-12)


def test_the_paper_law_succeeds_and_the_naive_smc_fails_on_this_box(small_certificate):
    """Measured 2026-12-15: theorem 10/10 (both estimators), smc 0/10 within 0.02 rad."""
    _, _, cert = small_certificate
    assert cert.groups["theorem/bound"].success_rate == 1.0
    assert cert.groups["theorem/bank"].success_rate == 1.0
    assert cert.groups["smc"].success_rate < 1.0


def _cli(tmp_path, *extra):
    sets = [f"--set={k}={v}" for k, v in TWO_FACTORS.items()]
    return certify_cmd.main([str(CONFIG / "fig3.yaml"), "-n", "0", "--x1", "1", "--x2", "0",
                             "--x-ref", "0", "--duration", "1.5", "--law", "theorem",
                             "--methods", "bound", *sets, *extra])


def test_command_writes_json_and_png(tmp_path, capsys):
    assert _cli(tmp_path, "--out", str(tmp_path / "c")) == 0
    data = json.loads((tmp_path / "c" / "certificate.json").read_text())
    assert data["n_cases"] == 5 and data["groups"]["theorem/bound"]["success_rate"] == 1.0
    assert (tmp_path / "c" / "certificate.png").stat().st_size > 10_000
    assert "theorem/bound" in capsys.readouterr().out


def test_a_failing_paper_law_exits_1(tmp_path):
    assert _cli(tmp_path, "--tail-tol", "1e-9", "--out", str(tmp_path / "f")) == 1
    data = json.loads((tmp_path / "f" / "certificate.json").read_text())
    assert data["groups"]["theorem/bound"]["n_success"] == 0


@pytest.mark.parametrize("bad", [["--x1", "a,b"], ["--law", "theorem,foo"],
                                 ["--duration", "-1"], ["--set", "lambda=-3"]])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, bad):
    out = tmp_path / "never"
    with pytest.raises(SystemExit) as exc:  # argparse errors exit 2 themselves
        rc = _cli(tmp_path, *bad, "--out", str(out))
        raise SystemExit(rc)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err and "Traceback" not in "\n".join(err)
    assert not out.exists()


def test_chunks_run_elsewhere_give_the_same_certificate(small_certificate):
    """Chunks sent through pickle (as to another process or a Dask worker), in a
    different chunking, give the same rows, worst cases and envelopes."""
    import pickle

    run, plan, cert = small_certificate

    def mapper(fn, chunks, progress):
        return [pickle.loads(pickle.dumps(fn(pickle.loads(pickle.dumps(c))))) for c in chunks]

    other = certify(run, plan, simulate_batch, duration=1.5, chunk=7, mapper=mapper)
    assert json.dumps(other.rows) == json.dumps(cert.rows)  # nan-safe equality
    for label, g in cert.groups.items():
        h = other.groups[label]
        assert (h.n, h.n_success) == (g.n, g.n_success)
        assert {k: w["case"] for k, w in h.worst.items()} == {
            k: w["case"] for k, w in g.worst.items()}
        np.testing.assert_array_equal(h.envelope, g.envelope)
        assert [w["index"] for w in h.worst_runs] == [w["index"] for w in g.worst_runs]


def test_certificate_on_local_processes_and_on_dask_equals_the_local_run(small_certificate):
    """The chunks on a local pool of 2 processes and on a Dask LocalCluster (loopback)
    give the certificate of the in-process run."""
    distributed = pytest.importorskip(
        "distributed", reason="dask[distributed] is not installed (optional extra 'dask')")
    from hyst_vsc_ros.distributed import ChunkMapper

    run, plan, cert = small_certificate
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  protocol="tcp", host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        for mapper in (ChunkMapper(None, workers=2), ChunkMapper(cluster.scheduler_address)):
            other = certify(run, plan, simulate_batch, duration=1.5, chunk=8, mapper=mapper)
            assert json.dumps(other.rows) == json.dumps(cert.rows)
            assert {k: (g.n, g.n_success) for k, g in other.groups.items()} == {
                k: (g.n, g.n_success) for k, g in cert.groups.items()}

