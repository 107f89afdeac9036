"""The batch simulator equals the scalar reference simulator, run by run.

One mixed batch of 60 runs: Theorem 3.1 (ε > 0, ε = 0, Θ rule ``margin``, a working-
point margin, another bank size, a set point), Lemma 3.1, the classic SMC (ε > 0 and
ε = 0) and PD baselines, the backlash and dead-zone configs, the mass-spring-damper,
and runs that diverge; every run has its own TRUE plant and actuator (seed), and is
compared sample by sample with :func:`hyst_vsc_ros.core.simulate.simulate`'s Python
loop on the same objects: bit for bit, the same labels, divergence and metrics.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hyst_vsc_ros.core.baseline import PDController
from hyst_vsc_ros.core.batch import BatchBank
from hyst_vsc_ros.core.batch_sim import simulate_batch
from hyst_vsc_ros.core.hysteresis import ExtendedHysteresis
from hyst_vsc_ros.core.metrics import compute_metrics
from hyst_vsc_ros.core.plants import MassSpringDamper, OneLinkRobot
from hyst_vsc_ros.core.simulate import simulate
from hyst_vsc_ros.core.working_point import WorkingPointEstimator
from hyst_vsc_ros.offline import Run

CONFIG = Path(__file__).resolve().parents[1] / "config"
DURATION = 1.2
MAX_STATE = 50.0

#: (file, overrides); each case is run with several seeds (TRUE plant and actuator).
CASES = [
    ("fig3.yaml", {}),
    ("fig3.yaml", {"epsilon": 0.0}),
    ("fig3.yaml", {"law": "lemma"}),
    ("fig3.yaml", {"law": "lemma", "epsilon": 0.0}),
    ("fig3.yaml", {"law": "smc"}),
    ("fig3.yaml", {"law": "smc", "epsilon": 0.0}),
    ("fig3.yaml", {"law": "pd"}),
    ("fig3.yaml", {"theta_rule": "margin", "working_point.margin": 0.05}),
    ("fig3.yaml", {"working_point.bank_size": 9, "x_ref": 0.3, "lambda": 4.0}),
    ("backlash.yaml", {}),
    ("deadzone.yaml", {}),
    ("mass_spring_damper.yaml", {}),
    ("mass_spring_damper.yaml", {"law": "lemma", "epsilon": 0.0}),
    ("mass_spring_damper.yaml", {"law": "smc"}),
]
SEEDS = (3, 4, 5, 6)


def _diverging(i: int):
    """A PD loop with positive feedback: leaves |x| <= MAX_STATE within the run."""
    plant = OneLinkRobot.section5() if i % 2 else MassSpringDamper(k=4.0, c=0.5)
    run = Run.from_file(CONFIG / "fig3.yaml", {"seed": 20 + i})
    act = run.build()["actuator"]
    law = PDController(kp=-60.0 - 10 * i, kd=-5.0)
    return plant, act, law, np.array([0.5, 0.0])


def _cases(seeds=SEEDS):
    out = []
    for name, overrides in CASES:
        for seed in seeds:
            run = Run.from_file(CONFIG / name, {**overrides, "seed": seed})
            out.append((run, run.build()))
    return out


def _mixed_batch(seeds=SEEDS, n_diverging=4):
    """(plants, actuators, x0, BatchResult, progress calls) of every case with every
    seed, then ``n_diverging`` diverging runs."""
    built = _cases(seeds)
    plants = [b["plant"] for _, b in built]
    acts = [b["actuator"] for _, b in built]
    laws = [b["law"] for _, b in built]
    x0 = [b["x0"] for _, b in built]
    for i in range(n_diverging):
        p, a, law, x = _diverging(i)
        plants.append(p)
        acts.append(a)
        laws.append(law)
        x0.append(x)
    states = [a.state for a in acts]
    calls = []
    res = simulate_batch(plants, acts, laws, x0, DURATION, 1e-3, 1e-4, max_state=MAX_STATE,
                         progress=lambda done, total: calls.append((done, total)))
    # the inputs were read, not changed
    assert [a.state for a in acts] == states
    return plants, acts, x0, res, calls


@pytest.fixture(scope="module")
def mixed():
    return _mixed_batch()


def _scalar(plant, act, law_factory, x0):
    law = law_factory()
    return simulate(plant, ExtendedHysteresis(act.params, *act.state), law, x0, DURATION,
                    1e-3, 1e-4, max_state=MAX_STATE, compiled=False)


def _law_factories(seeds=SEEDS, n_diverging=4):
    out = [lambda run=run: run.build()["law"] for run, _ in _cases(seeds)]
    out += [lambda i=i: _diverging(i)[2] for i in range(n_diverging)]
    return out


@pytest.mark.slow
def test_every_run_equals_the_scalar_simulator(mixed):
    plants, acts, x0, res, _ = mixed
    assert len(res) == len(CASES) * len(SEEDS) + 4 >= 50
    _assert_each_run_equals_the_scalar_simulator(plants, acts, _law_factories(), x0, res)


def test_one_run_of_each_case_equals_the_scalar_simulator():
    """The fast tier's share of the test above: one seed of every case and one
    diverging run, in one batch, against the scalar simulator."""
    plants, acts, x0, res, _ = _mixed_batch(SEEDS[:1], 1)
    assert len(res) == len(CASES) + 1 and list(np.flatnonzero(res.diverged)) == [len(CASES)]
    _assert_each_run_equals_the_scalar_simulator(plants, acts, _law_factories(SEEDS[:1], 1),
                                                 x0, res)


def _assert_each_run_equals_the_scalar_simulator(plants, acts, factories, x0, res):
    for i, (plant, act, make, x) in enumerate(zip(plants, acts, factories, x0, strict=True)):
        ref = _scalar(plant, act, make, x)
        got = res.run(i)
        assert len(got) == len(ref), i
        assert got.diverged == ref.diverged, i
        for name in ("x", "v", "u", "s", "theta", "v_raw", "v_r_max", "v_l_min", "feasible",
                     "nonfinite_v", "t"):
            assert np.array_equal(getattr(got, name), getattr(ref, name), equal_nan=True), \
                (i, name)
        assert list(got.segment) == list(ref.segment), i
        assert list(got.region) == list(ref.region), i
        mine = compute_metrics(got, act.params).as_dict()
        theirs = compute_metrics(ref, act.params).as_dict()
        assert mine.keys() == theirs.keys()
        for k, a in mine.items():
            b = theirs[k]
            assert a == b or (a != a and b != b), (i, k)


@pytest.mark.slow
def test_the_batch_covers_what_it_claims(mixed):
    _, _, _, res, calls = mixed
    labels = set()
    for i in range(len(res)):
        labels |= set(res.run(i).segment)
    # Theorem segments, the blend, both baselines
    assert {"blend", "pd", "smc", "s", "i"} <= labels
    assert len(labels & {"b", "r", "t", "l"}) >= 1
    div = np.flatnonzero(res.diverged)
    assert set(div) == set(range(len(res) - 4, len(res)))  # exactly the four PD+ runs
    for i in div:
        run = res.run(i)
        assert len(run) < len(res.t) and np.all(np.abs(run.x) <= MAX_STATE)
    assert not res.diverged[: len(res) - 4].any()
    # metrics of the batch = core.metrics of each run
    mets = res.metrics()
    assert mets[0] == compute_metrics(res.run(0), res.hyst[0])
    # progress: increasing step counts up to the total
    done = [d for d, _ in calls]
    assert done == sorted(done) and calls[-1] == (round(DURATION / 1e-3),) * 2


@pytest.mark.parametrize("compiled", [False, True])
def test_batch_bank_equals_the_scalar_estimators(compiled):
    if compiled:
        pytest.importorskip("numba")
    run = Run.from_file(CONFIG / "fig3.yaml")
    box = run.build()["law"].box
    ests = [WorkingPointEstimator(box, size, seed, margin, v0) for size, seed, margin, v0 in
            ((32, 0, 0.0, 0.0), (5, 1, 0.02, 0.4), (1, 0, 0.0, -0.3), (17, 2, 0.1, 1.5))]
    bank = BatchBank.from_estimators(ests, compiled=compiled)
    rng = np.random.default_rng(0)
    vs = np.cumsum(rng.normal(0.0, 0.15, (400, len(ests))), axis=0)
    vs[50:60] = vs[49]  # repeated inputs: no move
    vs[200:205, 1] = 9.0  # far right (half line s) then back
    for k, v in enumerate(vs):
        if k == 300:
            bank.reset(v)
            for e, vi in zip(ests, v, strict=True):
                e.reset(vi)
        want_r = [e.v_r_max() for e in ests]
        want_l = [e.v_l_min() for e in ests]
        assert list(bank.v_r_max()) == want_r, k
        assert list(bank.v_l_min()) == want_l, k
        bank.update(v)
        for e, vi in zip(ests, v, strict=True):
            e.update(vi)


def test_bad_inputs_are_rejected():
    run = Run.from_file(CONFIG / "fig3.yaml")
    b = run.build()
    with pytest.raises(ValueError, match="shape"):
        simulate_batch([b["plant"]], [b["actuator"]], [b["law"]], [[1.0, 0.0, 0.0]], 0.1)
    with pytest.raises(ValueError, match="as many"):
        simulate_batch([b["plant"]] * 2, [b["actuator"]], [b["law"]], [[1.0, 0.0]], 0.1)
    with pytest.raises(ValueError, match="duration"):
        simulate_batch([b["plant"]], [b["actuator"]], [b["law"]], [[1.0, 0.0]], -1.0)
    with pytest.raises(ValueError, match="finite"):
        simulate_batch([b["plant"]], [b["actuator"]], [b["law"]], [[math.nan, 0.0]], 0.1)
    with pytest.raises(TypeError, match="ExtendedHysteresis"):
        simulate_batch([b["plant"]], [object()], [b["law"]], [[1.0, 0.0]], 0.1)
