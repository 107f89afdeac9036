"""Laws by registry: the ``law`` parameter, the builder and the batch engine read
core.laws.LAWS; a law class the batch engine has no batch form for runs in it anyway."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hyst_vsc_ros import experiment
from hyst_vsc_ros.core.baseline import ClassicSMC, PDController
from hyst_vsc_ros.core.batch_sim import simulate_batch
from hyst_vsc_ros.core.hysteresis import ExtendedHysteresis
from hyst_vsc_ros.core.laws import LAWS, LawKind, LawOutput, SlidingModeLaw, register_law
from hyst_vsc_ros.core.simulate import simulate
from hyst_vsc_ros.offline import Run
from hyst_vsc_ros.params_spec import SPECS

CONFIG = Path(__file__).resolve().parents[1] / "config"


def test_the_law_parameter_offers_the_registered_laws():
    assert list(LAWS) == ["theorem", "lemma", "smc", "pd"]
    assert SPECS["law"].choices == tuple(LAWS)
    assert SPECS["law"].description == ("control law: theorem (Th. 3.1), lemma (Lemma 3.1), "
                                        "smc (classic SMC assuming u = v) or pd")


@pytest.mark.parametrize("name, cls, segments", [
    ("theorem", SlidingModeLaw, ("i", "b", "r", "s")), ("lemma", SlidingModeLaw, ("s",)),
    ("smc", ClassicSMC, None), ("pd", PDController, None)])
def test_each_name_builds_its_law(name, cls, segments):
    p = {**experiment.defaults("controller"), "law": name, "baseline.kp": 33.0}
    law = experiment.make_law(p)
    assert type(law) is cls
    if segments:
        assert law.segments_up == segments
    if name == "pd":
        assert law.kp == 33.0


def test_a_name_is_registered_once():
    with pytest.raises(ValueError, match="registered twice"):
        register_law(LawKind("pd", "", lambda ctx: None))
    assert LAWS["pd"].description == ""


class BangBang:
    """v = -V sign(s) on s = x2 + λ x1; raises at one step (a law failure is held)."""

    def __init__(self, amplitude: float, lam: float, fail_at: int) -> None:
        self.amplitude, self.lam, self.fail_at = amplitude, lam, fail_at
        self.k, self.last_v = 0, 0.0

    def reset(self, v0: float = 0.0) -> None:
        self.k, self.last_v = 0, float(v0)

    def compute(self, x: np.ndarray) -> LawOutput:
        self.k += 1
        if self.k == self.fail_at:
            raise RuntimeError("one bad step")
        s = float(x[1] + self.lam * x[0])
        self.last_v = -self.amplitude * math.copysign(1.0, s)
        return LawOutput(v=self.last_v, s=s, segment="smc", theta=math.nan, feasible=True,
                         reason="", v_r_max=math.nan, v_l_min=math.nan)


def test_a_law_without_a_batch_form_runs_in_the_batch_engine_with_the_scalar_numbers():
    runs = [Run.from_file(CONFIG / name, {"seed": seed}) for name, seed in
            [("fig3.yaml", 1), ("mass_spring_damper.yaml", 2), ("fig3.yaml", 3)]]
    built = [r.build() for r in runs]
    specs = [(12.0, 5.0, 40), (6.0, 3.0, 10**9), None]
    laws = [BangBang(*sp) if sp else b["law"] for sp, b in zip(specs, built, strict=True)]
    res = simulate_batch([b["plant"] for b in built], [b["actuator"] for b in built], laws,
                         [b["x0"] for b in built], 0.3)
    for i, b in enumerate(built):
        act = b["actuator"]
        law = BangBang(*specs[i]) if specs[i] else runs[i].build()["law"]
        ref = simulate(b["plant"], ExtendedHysteresis(act.params, *act.state), law, b["x0"],
                       0.3)
        got = res.run(i)
        for name in ("x", "v", "u"):
            assert np.array_equal(getattr(got, name), getattr(ref, name)), (i, name)
        assert np.array_equal(got.nonfinite_v, ref.nonfinite_v), i
    assert res.nonfinite_v[0].sum() == 1 and res.nonfinite_v[0, 39]  # the failed step, held
    assert laws[0].k == 0  # the batch engine ran a copy: the given law is untouched
