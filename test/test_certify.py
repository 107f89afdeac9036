"""Robustness certificate: the covering design, the plan, the numbers and the command.

Independent expectations: the combinatorial property the design promises (every triple
of factors sees all 8 combinations of extremes), the box's own bounds, a re-simulation
of the reported worst case with the scalar simulator, and maxima recomputed from the
per-run rows.  Every promise is checked against the runs re-simulated one by one: cases
that must fail (a TRUE actuator outside the box, a diverging run, non-finite commands)
reported as failing, each group's success count, worst cases and envelope, the exact
measured rate of the classic SMC, and the bound - bank differences from the rows.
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
from hyst_vsc_ros.core.hysteresis import HysteresisParams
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
    """Theorem 10/10 (both estimators), smc 2/10 within 0.02 rad (the exact counts:
    test_the_naive_smc_rate_is_exactly_as_measured)."""
    _, _, cert = small_certificate
    assert cert.groups["theorem/bound"].success_rate == 1.0
    assert cert.groups["theorem/bank"].success_rate == 1.0
    assert cert.groups["smc"].success_rate <= 0.2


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



# ------------------------------------------------------- promises, checked one by one
class _Runs:
    def __init__(self, runs: list) -> None:
        self.runs = runs

    def run(self, i: int):
        return self.runs[i]


def scalar_engine(plants, actuators, laws, x0, duration, control_period, dt, *,
                  max_state=1e6, progress=None):
    """The certificate's engine interface, run by run with the scalar simulator."""
    return _Runs([simulate(p, a, law, np.array(x), duration, control_period, dt,
                           surface=getattr(law, "surface", None), max_state=max_state)
                  for p, a, law, x in zip(plants, actuators, laws, x0, strict=True)])


class NanAt:
    """A law whose command is NaN at the given control steps (the node holds v there)."""

    def __init__(self, law, steps: range) -> None:
        self.law, self.steps, self.k = law, steps, 0
        self.surface = law.surface

    def reset(self, v0: float) -> None:
        self.k = 0
        self.law.reset(v0)

    def compute(self, x):
        import dataclasses

        out = self.law.compute(x)
        self.k += 1
        return dataclasses.replace(out, v=float("nan")) if self.k - 1 in self.steps else out


#: A TRUE actuator far outside the box of TWO_FACTORS: every slope about a tenth.
WEAK = HysteresisParams(m_r=0.8, m_l=0.9, m_t=0.07, m_b=0.05, m_s=0.1, m_i=0.1,
                        c_r=1.0, c_t=0.1, c_l=-1.0, c_b=-0.1)
#: Measured 2026-12-20 (1.5 s, x0 = (1, 0), x_ref = 0.3): the nominal case's max error
#: over the tail ~3e-3, WEAK's 0.18; with the TRUE damping alpha2 = -5 every law
#: diverges within 0.15 s (its state leaves the floats inside a control period).
MUST_FAIL = ("outside the box", "diverging", "non-finite command")


@pytest.fixture(scope="module")
def must_fail():
    """One case that succeeds and one of each kind that must fail, run by the scalar
    simulator (the non-finite commands: NaN at steps 100-104, held by the loop)."""
    from hyst_vsc_ros.studies.certify import Case, Plan

    run = Run.from_file(CONFIG / "fig3.yaml", TWO_FACTORS)
    box = experiment.uncertainty_box(run.params["controller"])
    p_nom = experiment.plant_nominal(run.params["plant"]).params()
    specs = [("nominal", box.nominal, p_nom), ("random", WEAK, p_nom),
             ("random", box.nominal, {**p_nom, "alpha2": -5.0}),
             ("nominal", box.nominal, p_nom)]
    cases = [Case(k, k, source, "theorem", "bound", h, p, (1.0, 0.0), 0.3)
             for k, (source, h, p) in enumerate(specs)]
    plan = Plan(cases, "hand-built", [], 0, 0, 0)

    def engine(plants, actuators, laws, x0, *args, **kw):
        laws = list(laws)
        laws[3] = NanAt(laws[3], range(100, 105))
        return scalar_engine(plants, actuators, laws, x0, *args, **kw)

    return run, plan, certify(run, plan, engine, duration=1.5, chunk=len(cases))


def test_cases_that_must_fail_are_reported_as_failing(must_fail):
    _, _, cert = must_fail
    ok, weak, diverging, nan = cert.rows
    assert ok["success"] and ok["max_error_tail"] <= cert.tail_tol
    assert not weak["success"] and weak["max_error_tail"] > 5 * cert.tail_tol
    assert not diverging["success"] and diverging["diverged"]
    # the run with held NaN commands still converged: only the command makes it fail
    assert not nan["success"] and not nan["diverged"]
    assert nan["max_error_tail"] <= cert.tail_tol
    g = cert.groups["theorem/bound"]
    assert (g.n, g.n_success, g.success_rate) == (4, 1, 0.25)
    assert [r["index"] for r in cert.failures()] == [1, 2, 3]
    assert g.worst["max_error_tail"]["case"] == 2  # the diverged run is the worst
    assert g.worst["max_error_tail"]["value"] == np.inf
    assert np.isinf(g.envelope).any() and np.isfinite(g.envelope[:100]).all()


def test_a_run_diverging_inside_a_period_is_diverged_in_both_simulators(must_fail):
    """alpha2 = -5: the state goes from finite to inf within one control period; the
    scalar simulator (used above) and the batch one stop at the same sample."""
    run, plan, _ = must_fail
    case = plan.cases[2]
    plant = experiment.plant_nominal(run.params["plant"]).with_params(**case.plant)
    act = experiment.make_actuator(run.params["actuator"], case.hysteresis)
    law = experiment.make_law({**run.params["controller"], "x_ref": case.x_ref})
    batch = simulate_batch([plant], [act], [law], np.array([case.x0]), 1.5,
                           run.control_period, run.dt).run(0)
    act = experiment.make_actuator(run.params["actuator"], case.hysteresis)
    law = experiment.make_law({**run.params["controller"], "x_ref": case.x_ref})
    scalar = simulate(plant, act, law, np.array(case.x0), 1.5, run.control_period, run.dt,
                      surface=law.surface)
    assert batch.diverged and scalar.diverged and len(scalar.t) == len(batch.t) < 1501
    np.testing.assert_array_equal(scalar.x, batch.x)


def _scalar_runs(run, plan, cert, label):
    """The scalar re-simulation of every case of ``label``: (case, SimResult, metrics)."""
    out = []
    for case in plan.cases:
        if (f"{case.law}/{case.method}" if case.method else case.law) != label:
            continue
        plant = experiment.plant_nominal(run.params["plant"]).with_params(**case.plant)
        act = experiment.make_actuator(run.params["actuator"], case.hysteresis)
        ctrl = {**run.params["controller"], "law": case.law, "x_ref": case.x_ref}
        if case.method:
            ctrl["working_point.method"] = case.method
        law = experiment.make_law(ctrl)
        res = simulate(plant, act, law, np.array(case.x0), cert.duration,
                       run.control_period, run.dt, surface=getattr(law, "surface", None))
        m = compute_metrics(res, case.hysteresis, target=case.x_ref, tail_window=0.75,
                            band=0.02, absolute_band=True)
        out.append((case, res, m))
    return out


def test_success_worst_cases_and_envelope_are_those_of_the_runs(small_certificate):
    """Per group: the success count (not diverged, no non-finite command, tail error
    within tail_tol), every metric's worst case and the envelope of |x1 - x_ref|, from
    the runs re-simulated one by one with the scalar simulator."""
    from hyst_vsc_ros.studies.certify import METRICS

    run, plan, cert = small_certificate
    for label, g in cert.groups.items():
        runs = _scalar_runs(run, plan, cert, label)
        assert g.n == len(runs) == 10
        succeeded = [not m.diverged and m.nonfinite_v == 0
                     and m.max_error_tail <= cert.tail_tol for _, _, m in runs]
        assert g.n_success == sum(succeeded) and g.success_rate == sum(succeeded) / 10
        for metric in METRICS:
            values = [getattr(m, metric) for _, _, m in runs]
            k = int(np.argmax(values))
            assert g.worst[metric]["value"] == pytest.approx(values[k], rel=1e-9), metric
            assert g.worst[metric]["case"] == runs[k][0].index, metric
            assert g.worst[metric]["x0"] == list(runs[k][0].x0)
            assert g.worst[metric]["true"] == {**runs[k][0].hysteresis.as_dict(),
                                               **runs[k][0].plant}
        envelope = np.max([np.abs(res.x[:, 0] - case.x_ref) for case, res, _ in runs], axis=0)
        np.testing.assert_allclose(g.envelope, envelope, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(g.t, runs[0][1].t, rtol=0, atol=1e-12)
        by_tail = sorted(runs, key=lambda r: -r[2].max_error_tail)[:3]
        assert [w["index"] for w in g.worst_runs] == [c.index for c, _, _ in by_tail]


def test_the_naive_smc_rate_is_exactly_as_measured(small_certificate):
    """Measured 2026-12-20 (and the same numbers at the commit of 2026-12-15 whose note
    said 0/10): the classic SMC meets the 0.02 rad tail on 2 of the 10 cases, the two
    vertices with the larger alpha3 at x_ref = 0.3 (tail errors 0.0185 and 0.0169);
    theorem on all 10 with both estimators."""
    _, _, cert = small_certificate
    smc = cert.groups["smc"]
    assert (smc.n, smc.n_success, smc.success_rate) == (10, 2, 0.2)
    won = [r for r in cert.rows if r["law"] == "smc" and r["success"]]
    assert [(r["source"], r["x_ref"], r["true"]["alpha3"]) for r in won] == [
        ("vertex", 0.3, 34.335 + 8.0)] * 2
    assert [round(r["max_error_tail"], 4) for r in won] == [0.0185, 0.0169]
    for label in ("theorem/bound", "theorem/bank"):
        g = cert.groups[label]
        assert (g.n, g.n_success, g.success_rate) == (10, 10, 1.0)


def test_bound_vs_bank_is_recomputed_from_the_rows(small_certificate):
    """Each bound - bank difference from the per-run rows, paired by (parameter set,
    initial state, set point)."""
    _, _, cert = small_certificate
    rows = {(r["method"], r["param_index"], tuple(r["x0"]), r["x_ref"]): r
            for r in cert.rows if r["law"] == "theorem"}
    keys = sorted({k[1:] for k in rows})
    pairs = [(rows[("bound", *k)], rows[("bank", *k)]) for k in keys]
    got = cert.comparison()["theorem"]
    assert got["n_pairs"] == len(pairs) == 10
    assert got["success_differs"] == sum(a["success"] != b["success"] for a, b in pairs)
    for m in ("final_error", "max_error_tail", "settling_time", "total_variation",
              "infeasible_fraction"):
        d = [a[m] - b[m] for a, b in pairs if np.isfinite(a[m] - b[m])]
        assert got[f"{m}.mean_diff"] == pytest.approx(sum(d) / len(d), rel=1e-9, abs=1e-15)
        assert got[f"{m}.max_abs_diff"] == pytest.approx(max(abs(x) for x in d), rel=1e-12)
    gaps = [a["mean_v_r_gap"] - b["mean_v_r_gap"] for a, b in pairs]
    assert got["v_r_max_minus_v.mean_diff"] == pytest.approx(np.mean(gaps), rel=1e-9)
    assert got["final_error.max_abs_diff"] > 0  # the estimators do differ on this box
