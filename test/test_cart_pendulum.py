"""The third plant, an inverted pendulum on a cart: declared in one file and registered
by name, it runs through the builders, the scalar and the batch simulators unchanged."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from reference import expm

from hyst_vsc_ros import experiment
from hyst_vsc_ros.core.batch_sim import simulate_batch
from hyst_vsc_ros.core.hysteresis import ExtendedHysteresis
from hyst_vsc_ros.core.plants import PLANTS, Plant, PlantParam, make_zoh
from hyst_vsc_ros.core.plants.cart_pendulum import CartPendulum
from hyst_vsc_ros.core.simulate import simulate
from hyst_vsc_ros.offline import Run
from hyst_vsc_ros.params_spec import SPECS

CONFIG = Path(__file__).resolve().parents[1] / "config"
FILE = CONFIG / "cart_pendulum.yaml"


def test_the_model_is_registered_by_its_declaration_and_reaches_the_parameter_table():
    assert PLANTS["cart_pendulum"] is CartPendulum
    assert list(PLANTS)[:2] == ["one_link", "mass_spring_damper"]
    assert "cart_pendulum" in SPECS["plant.model"].choices
    assert SPECS["plant.omega2"].default == 14.715 and SPECS["rho.omega2"].default == 3.67875
    assert SPECS["rho.beta"].dynamic and "plant.beta" in experiment.NODE_PARAMS["plant"]
    p = {**experiment.defaults("controller"), "plant.model": "cart_pendulum"}
    assert type(experiment.plant_nominal(p)) is CartPendulum
    assert experiment.plant_bounds(p) == {"omega2": 3.67875, "beta": 0.05}


def test_a_second_declaration_of_a_name_or_a_clashing_parameter_is_refused():
    with pytest.raises(TypeError, match="declared twice"):
        type("Other", (Plant,), {"model": "cart_pendulum", "state_names": ("a", "b"),
                                 "regressor": lambda self, x: None})
    with pytest.raises(TypeError, match="another default"):
        type("Clash", (Plant,), {"model": "clash", "state_names": ("a", "b"),
                                 "parameters": (PlantParam("beta", 9.0, "clash"),),
                                 "regressor": lambda self, x: None})
    assert "clash" not in PLANTS


@pytest.mark.parametrize("x1, x2, u", [(0.0, 0.0, 0.0), (0.3, -1.2, 2.0), (-1.4, 0.7, -3.0)])
def test_the_equations_at_chosen_points(x1, x2, u):
    p = CartPendulum(omega2=14.715, beta=0.2)
    want = (x2, 14.715 * math.sin(x1) - 0.2 * x2 + 1.5 * math.cos(x1) * u)
    got = p.f(np.array([x1, x2]), u)
    assert got[0] == want[0] and got[1] == pytest.approx(want[1], rel=1e-15, abs=1e-15)
    assert p.two_state_rhs()(x1, x2, u) == pytest.approx(want, rel=1e-15, abs=1e-15)


def test_the_drift_is_affine_in_the_parameters_through_the_regressor():
    nominal, other = CartPendulum(14.0, 0.3), CartPendulum(15.5, -0.1)
    rng = np.random.default_rng(0)
    for x in rng.uniform(-1.5, 1.5, size=(20, 2)):
        dp = np.array([1.5, -0.4])
        np.testing.assert_allclose(other.h(x) - nominal.h(x), nominal.regressor(x) @ dp,
                                   rtol=0, atol=1e-12)


def test_delta_bound_is_the_supremum_over_the_vertices_of_the_box():
    """ρ(x) of Assumption 2.2 equals the largest |ds/dx (f_true - f_nominal)| over the box."""
    nominal, rho = CartPendulum(14.715, 0.2), {"omega2": 3.0, "beta": 0.05}
    ds = np.array([5.0, 1.0])
    for x in np.random.default_rng(1).uniform(-1.5, 1.5, size=(20, 2)):
        worst = max(abs(ds @ (CartPendulum(14.715 + a * 3.0, 0.2 + b * 0.05).f(x, 0.7)
                              - nominal.f(x, 0.7)))
                    for a, b in itertools.product((-1.0, 1.0), repeat=2))
        assert nominal.delta_bound(x, ds, rho) == pytest.approx(worst, rel=1e-12)
        assert nominal.delta_bound(x, ds, rho) == pytest.approx(
            Plant.delta_bound(nominal, x, ds, rho), rel=1e-12)  # the generic regressor bound


def test_near_upright_the_open_loop_follows_its_linearisation():
    """x' = A x with A = [[0, 1], [ω², -β]] for tiny angles: it falls at rate ≈ ω."""
    p = CartPendulum(14.715, 0.2)
    advance = make_zoh(p, 1e-3, 1e-4)
    x = (1e-7, 0.0)
    for _ in range(1000):
        x = advance(x, 0.0)
    want = expm(np.array([[0.0, 1.0], [14.715, -0.2]])) @ np.array([1e-7, 0.0])
    np.testing.assert_allclose(x, want, rtol=1e-5)
    assert x[0] > 20 * 1e-7  # unstable: about cosh(3.74 t) at t = 1 s


def test_without_friction_and_input_the_energy_is_kept():
    p = CartPendulum(14.715, 0.0)
    advance = make_zoh(p, 1e-3, 1e-4)
    x = (2.5, 0.0)  # swings through the bottom and back
    energy = 0.5 * x[1] ** 2 + 14.715 * math.cos(x[0])
    for _ in range(2000):
        x = advance(x, 0.0)
        assert 0.5 * x[1] ** 2 + 14.715 * math.cos(x[0]) == pytest.approx(energy, abs=1e-9)


def test_the_parameter_file_raises_the_pendulum_into_the_boundary_layer():
    run = Run.from_file(FILE)
    res = run.simulate(3.0)
    assert not res.diverged and res.x[0, 0] == 0.5
    assert abs(res.x[-1, 0]) < 0.01 and abs(res.x[-1, 1]) < 1e-3
    s = res.x[:, 1] + 5.0 * res.x[:, 0]
    assert np.all(np.abs(s[500:]) <= 0.05)  # in the boundary layer ε = 0.05 from 0.5 s on


def test_beyond_a_right_angle_the_law_holds_its_command():
    """r(x) = κ cos x1 <= 0: the cart cannot raise the rod, the law says so and holds."""
    law = Run.from_file(FILE).build()["law"]
    out = law.compute(np.array([2.0, 0.0]))
    assert out.segment == "hold" and "not > 0" in out.reason


def test_batch_runs_equal_the_scalar_simulator_bit_for_bit():
    """The batch engine has no pendulum code: each run goes by the model's scalar forms."""
    runs = [Run.from_file(FILE, {"seed": seed, **extra}) for seed, extra in
            [(1, {}), (2, {"law": "lemma"}), (3, {"law": "smc"}), (4, {"epsilon": 0.0})]]
    built = [r.build() for r in runs]
    res = simulate_batch([b["plant"] for b in built], [b["actuator"] for b in built],
                         [b["law"] for b in built], [b["x0"] for b in built], 0.5)
    for i, (run, b) in enumerate(zip(runs, built, strict=True)):
        act = b["actuator"]
        ref = simulate(b["plant"], ExtendedHysteresis(act.params, *act.state),
                       run.build()["law"], b["x0"], 0.5)
        got = res.run(i)
        for name in ("x", "v", "u", "s"):
            assert np.array_equal(getattr(got, name), getattr(ref, name)), (i, name)
        assert list(got.segment) == list(ref.segment)
