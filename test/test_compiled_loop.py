"""The compiled whole-run loop equals the Python loop bit for bit, and hands over the rest.

:func:`hyst_vsc_ros.core.simulate.simulate` runs a configuration it knows in the
compiled loop (``compiled=None``) and anything else in Python (``compiled=False``
forces it).  Every law and plant model, the bank and the bound, the control step's
clipping, rejection and non-finite commands, divergence, holds (r <= 0, infeasible
branches) are run both ways: every field of the result (strings included) and the state
the actuator and the law are left in must be identical.  A law that raises, a custom
actuator, surface, law or plant subclass runs in Python (and ``compiled=True`` says why).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from hyst_vsc_ros.core import closed_loop
from hyst_vsc_ros.core.baseline import PDController
from hyst_vsc_ros.core.batch_sim import simulate_batch
from hyst_vsc_ros.core.hysteresis import ExtendedHysteresis
from hyst_vsc_ros.core.laws import SlidingModeLaw
from hyst_vsc_ros.core.plants import MassSpringDamper, OneLinkRobot
from hyst_vsc_ros.core.simulate import _ARRAY_FIELDS, simulate
from hyst_vsc_ros.offline import Run
from hyst_vsc_ros.params_spec import step_limits

CONFIG = Path(__file__).resolve().parents[1] / "config"
FILES = sorted(p.name for p in CONFIG.glob("*.yaml"))
LAWS = [{}, {"law": "lemma", "epsilon": 0.0}, {"law": "smc"}, {"law": "pd"},
        {"working_point.method": "bank", "working_point.bank_size": 7}]


def _run(run: Run, duration: float, compiled: bool | None, **change):
    objs = run.build()
    law = objs["law"] if not change else dataclasses.replace(objs["law"], **change)
    res = simulate(objs["plant"], objs["actuator"], law, objs["x0"], duration,
                   run.control_period, run.dt, surface=getattr(law, "surface", None),
                   step_limits=step_limits(run.params["controller"]), compiled=compiled)
    return res, objs["actuator"], law


def _law_state(law) -> list:
    out = [law.last_v]
    est = getattr(law, "estimator", None)
    if est is not None:
        out += [est.v_r_max(), est.v_l_min(), est.v]
        out += [est.table.tobytes(), est._v.tolist()] if hasattr(est, "table") else [
            est.u.tolist()]
        out.append(law._why.tobytes())
    return out


def assert_same(a, b) -> None:
    """Every field of two SimResults identical (NaN where NaN), strings included."""
    for name in _ARRAY_FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape, name
        if x.dtype == object:
            assert list(x) == list(y), name
        else:
            assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), name
    for name in ("state_names", "control_period", "dt", "diverged", "meta"):
        assert getattr(a, name) == getattr(b, name), name


def assert_both_ways_equal(run: Run, duration: float, **change):
    got, act_c, law_c = _run(run, duration, True, **change)
    ref, act_p, law_p = _run(run, duration, False, **change)
    assert_same(got, ref)
    assert act_c.state == act_p.state
    assert _law_state(law_c) == _law_state(law_p)
    return got


@pytest.mark.parametrize("name", FILES)
@pytest.mark.parametrize("law", LAWS, ids=lambda o: "-".join(map(str, o.values())) or "theorem")
def test_every_law_and_plant_runs_the_same_both_ways(name, law):
    res = assert_both_ways_equal(Run.from_file(CONFIG / name, {**law, "seed": 2}), 0.6)
    assert not res.diverged and len(res) == 601


def test_clipped_commands_are_the_same_and_counted_as_held():
    res = assert_both_ways_equal(Run.from_file(CONFIG / "fig3.yaml", {"v_max": 0.5}), 1.0)
    assert np.all(np.abs(res.v) <= 0.5) and np.max(np.abs(res.v_raw)) > 0.5
    assert np.array_equal(res.nonfinite_v, np.abs(res.v_raw) > 0.5)


def test_rejected_states_have_the_control_steps_message():
    res = assert_both_ways_equal(Run.from_file(CONFIG / "fig3.yaml", {"state_bound": 0.9}),
                                 1.0)
    rejected = [r for r in res.reason if r.startswith("rejected state")]
    assert len(rejected) > 10 and rejected[-1].endswith(f"({len(rejected)} rejected so far)")
    assert np.all(np.isnan(res.v_raw[: len(rejected)]))


@pytest.mark.parametrize("law", ["theorem", "smc"])
def test_holds_where_r_is_not_positive_have_the_laws_reason(law):
    run = Run.from_file(CONFIG / "cart_pendulum.yaml", {"initial.x1": 1.8, "law": law})
    res = assert_both_ways_equal(run, 0.5)
    assert set(res.segment) == {"hold"} and "r(x) = ds/dx g(x) = -0.34" in res.reason[0]


def test_infeasible_branches_have_the_laws_reason():
    run = Run.from_file(CONFIG / "fig3.yaml", {"seed": 5})
    res = assert_both_ways_equal(run, 1.0, segments_up=("b",), segments_down=("t",))
    held = [r for r in res.reason if "infeasible" in r]
    assert held and "empty interval" in held[0] and "hold" in set(res.segment)


def _pd_run(kp: float, x0: float, max_state: float, compiled: bool | None):
    act = ExtendedHysteresis(Run.from_file(CONFIG / "fig3.yaml").true_hysteresis())
    law = PDController(kp=kp, kd=-5.0)
    res = simulate(OneLinkRobot.section5(), act, law, [x0, 0.0], 1.0, 1e-3, 1e-4,
                   max_state=max_state, compiled=compiled)
    return res, act.state, law.last_v


def test_non_finite_commands_are_held_the_same_way():
    got, ref = _pd_run(1e308, 2.0, 1e6, True), _pd_run(1e308, 2.0, 1e6, False)
    assert_same(got[0], ref[0])
    assert got[1:] == ref[1:] or (got[1] == ref[1] and math.isnan(got[2]))
    assert got[0].nonfinite_v[0] and np.all(np.isfinite(got[0].v))


def test_diverging_runs_stop_at_the_same_sample():
    got, ref = _pd_run(-80.0, 0.5, 50.0, True), _pd_run(-80.0, 0.5, 50.0, False)
    assert_same(got[0], ref[0])
    assert got[0].diverged and len(got[0]) < 1001 and got[1:] == ref[1:]


def test_a_law_that_raises_runs_in_python_and_says_so():
    run = Run.from_file(CONFIG / "fig3.yaml")
    objs = run.build()
    bad = dataclasses.replace(objs["law"], rho_plant={**objs["law"].rho_plant, "zeta": 1.0})
    assert "bounds" in closed_loop.supported(objs["plant"], objs["actuator"], bad)
    with pytest.raises(TypeError, match="compiled loop cannot run"):
        simulate(objs["plant"], objs["actuator"], bad, objs["x0"], 0.1, compiled=True)
    res = simulate(objs["plant"], objs["actuator"], bad, objs["x0"], 0.1)
    assert res.reason[0].startswith("law failed: PlantError") and res.nonfinite_v.all()


class _Spy(ExtendedHysteresis):
    pass


class _Robot(OneLinkRobot):
    def hg2(self, x1, x2):
        h1, h2, g1, g2 = super().hg2(x1, x2)
        return h1, h2 + 1.0, g1, g2


def test_custom_objects_run_in_python():
    run = Run.from_file(CONFIG / "fig3.yaml")

    def objects(what: str):
        o = run.build()
        plant, act, law, surface = o["plant"], o["actuator"], o["law"], None
        if what == "actuator":
            act = _Spy(act.params, *act.state)
        elif what == "surface":
            surface = lambda x: float(x[0])  # noqa: E731
        elif what == "law":
            law = _Law(law)
        elif what == "plant":
            plant = _Robot(**plant.params())
        elif what == "nominal plant":
            law = dataclasses.replace(law, plant=_Robot(**plant.params()))
        return plant, act, law, o["x0"], 0.05, 1e-3, 1e-4, surface

    for what in ("actuator", "surface", "law", "plant", "nominal plant"):
        with pytest.raises(TypeError, match="compiled loop cannot run"):
            simulate(*objects(what), compiled=True)
        assert_same(simulate(*objects(what)), simulate(*objects(what), compiled=False))
    # the custom nominal plant changes the law's numbers: it did not run compiled
    assert not np.array_equal(simulate(*objects("nominal plant")).v,
                              simulate(*objects("")).v)


class _Law:
    def __init__(self, law: SlidingModeLaw) -> None:
        self.law = law

    def reset(self, v0: float = 0.0) -> None:
        self.law.reset(v0)

    def compute(self, x):
        return self.law.compute(x)


def test_the_batch_equals_the_python_loop_run_by_run_with_a_fallback_run():
    runs = [Run.from_file(CONFIG / name, {**law, "seed": 7})
            for name in ("fig3.yaml", "mass_spring_damper.yaml") for law in LAWS]
    objs = [r.build() for r in runs]
    plants = [o["plant"] for o in objs] + [_Robot(**objs[0]["plant"].params())]
    acts = [o["actuator"] for o in objs] + [objs[0]["actuator"]]
    laws = [o["law"] for o in objs] + [objs[0]["law"]]
    x0 = [o["x0"] for o in objs] + [objs[0]["x0"]]
    states = [a.state for a in acts]
    batch = simulate_batch(plants, acts, laws, x0, 0.4, 1e-3, 1e-4)
    assert [a.state for a in acts] == states
    for i in range(len(plants)):
        o = runs[i].build() if i < len(runs) else None
        law = o["law"] if o else objs[0]["law"]
        ref = simulate(plants[i], ExtendedHysteresis(acts[i].params, *states[i]), law, x0[i],
                       0.4, 1e-3, 1e-4, compiled=False)
        got = batch.run(i)
        for name in ("x", "v", "u", "s", "theta", "v_raw", "v_r_max", "v_l_min",
                     "feasible", "nonfinite_v", "t"):
            assert np.array_equal(getattr(got, name), getattr(ref, name), equal_nan=True), \
                (i, name)
        assert list(got.segment) == list(ref.segment) and list(got.region) == list(ref.region)


def test_a_mass_spring_damper_bound_is_its_regressor_bound():
    plant = MassSpringDamper(k=4.0, c=0.5, m=1.3)
    rng = np.random.default_rng(3)
    for _ in range(50):
        x, ds = rng.normal(0, 3, 2), np.array([rng.uniform(0.5, 9), 1.0])
        rho = {"k": rng.uniform(0, 2), "c": rng.uniform(0, 1)}
        phi = plant.regressor(x)
        brute = sum(abs(ds @ phi[:, j]) * b for j, b in enumerate(rho.values()))
        assert plant.delta_bound(x, ds, rho) == pytest.approx(brute, rel=1e-12)
