"""Plants (eq. 1, eq. 11), the bound ρ(x) of Assumption 2.2, and the RK4/ZOH integrator."""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference import expm

from hyst_vsc_ros.core.plants import (
    MassSpringDamper,
    OneLinkRobot,
    Plant,
    PlantError,
    integrate_zoh,
    make_zoh,
    rk4_step,
    substeps,
)


# ------------------------------------------------------------------ helpers
def exact_zoh(plant: MassSpringDamper, x0, u: float, period: float) -> np.ndarray:
    """x(T) of x' = A x + B u with u constant: exp of the augmented matrix [[A, B], [0, 0]]."""
    aug = np.zeros((3, 3))
    aug[:2, :2] = plant.A()
    aug[:2, 2] = plant.B()
    e = expm(aug * period)
    return e[:2, :2] @ np.asarray(x0, float) + e[:2, 2] * u


class NoFastPath(MassSpringDamper):
    """The same plant without the scalar fast paths (exercises the generic integrator)."""

    def two_state_rhs(self):
        return None

    def zoh_kernel(self, steps):
        return None


class NoKernel(OneLinkRobot):
    """Eq. (11) without the compiled kernel (exercises the Python form of the one RK4)."""

    def zoh_kernel(self, steps):
        return None


class Chain3(Plant):
    """x1' = x2, x2' = x3, x3' = -a x1 - b x2 - x3 + u: a 3-state linear plant."""

    n = 3
    state_names = ("x1", "x2", "x3")
    param_names = ("a", "b")

    def __init__(self, a: float, b: float) -> None:
        self._set_params({"a": a, "b": b})

    def h(self, x):
        return np.array([x[1], x[2], -self.a * x[0] - self.b * x[1] - x[2]])

    def g(self, x):
        return np.array([0.0, 0.0, 1.0])

    def regressor(self, x):
        return np.array([[0.0, 0.0], [0.0, 0.0], [-x[0], -x[1]]])


# ------------------------------------------------------------------ expm sanity
def test_expm_helper_matches_rotation():
    th = 1.3
    got = expm(np.array([[0.0, th], [-th, 0.0]]))
    np.testing.assert_allclose(got, [[math.cos(th), math.sin(th)],
                                     [-math.sin(th), math.cos(th)]], atol=1e-13)


# ------------------------------------------------------------------ RK4 / ZOH
@pytest.mark.parametrize("k, c, m", [(4.0, 0.6, 1.0), (25.0, 2.0, 2.5), (1.0, 0.0, 0.5)])
def test_integrate_zoh_matches_matrix_exponential(k, c, m):
    plant = MassSpringDamper(k=k, c=c, m=m)
    x0, u = np.array([0.7, -0.3]), 1.7
    got = integrate_zoh(plant, x0, u, period=0.5, dt=1e-3)
    np.testing.assert_allclose(got, exact_zoh(plant, x0, u, 0.5), rtol=0, atol=1e-11)


def test_zoh_input_is_held_over_the_period():
    plant = MassSpringDamper(k=4.0, c=0.5)
    x0 = np.array([0.0, 0.0])
    # from rest, only the held input acts: x(T) = (∫ e^{As} ds) B u, linear in u
    x_a = integrate_zoh(plant, x0, 1.0, 0.3, 1e-3)
    x_b = integrate_zoh(plant, x0, 3.0, 0.3, 1e-3)
    np.testing.assert_allclose(x_b, 3.0 * x_a, rtol=1e-12)
    np.testing.assert_allclose(x_a, exact_zoh(plant, x0, 1.0, 0.3), atol=1e-12)
    assert x_a[0] > 0 and x_a[1] > 0


def test_rk4_convergence_order_is_four_on_linear_plant():
    plant = MassSpringDamper(k=9.0, c=0.8)
    x0, u, T = np.array([1.0, 0.5]), -0.4, 2.0
    exact = exact_zoh(plant, x0, u, T)
    errs = [np.linalg.norm(integrate_zoh(plant, x0, u, T, dt) - exact)
            for dt in (0.2, 0.1, 0.05, 0.025)]
    orders = [math.log2(errs[i] / errs[i + 1]) for i in range(len(errs) - 1)]
    assert all(3.7 < p < 4.3 for p in orders), orders


def test_rk4_convergence_order_is_four_on_one_link_robot():
    plant = OneLinkRobot.section5()
    x0, u, T = np.array([0.8, 0.5]), 3.0, 0.5
    ref = integrate_zoh(plant, x0, u, T, 1e-4)
    errs = [np.linalg.norm(integrate_zoh(plant, x0, u, T, dt) - ref)
            for dt in (0.0125, 0.00625, 0.003125)]
    orders = [math.log2(errs[i] / errs[i + 1]) for i in range(len(errs) - 1)]
    assert all(3.7 < p < 4.3 for p in orders), orders


def test_rk4_step_is_exact_for_cubic_solution():
    # x' = 3 t^2 written autonomously: x = (t, y), t' = 1, y' = 3 t^2; RK4 is exact for it
    def f(x, u):
        return np.array([1.0, 3.0 * x[0] ** 2])

    got = rk4_step(f, np.array([0.5, 0.0]), 0.0, 0.7)
    np.testing.assert_allclose(got, [1.2, 1.2**3 - 0.5**3], atol=1e-14)


def test_substeps_shorten_only_the_last_step():
    steps = substeps(1e-3, 3e-4)
    assert len(steps) == 4
    assert steps[:3] == [3e-4] * 3
    assert steps[3] == pytest.approx(1e-4, rel=1e-9)
    assert sum(steps) == pytest.approx(1e-3, rel=1e-14)
    # a period that is a multiple of dt up to rounding: no spurious tiny last step
    assert len(substeps(1e-3, 1e-4)) == 10
    assert substeps(1e-3, 1e-4)[-1] == pytest.approx(1e-4, rel=1e-9)
    # dt longer than the period: one step of exactly the period
    assert substeps(1e-3, 5e-3) == [1e-3]
    for bad in ((0.0, 1e-4), (1e-3, 0.0), (1e-3, -1.0), (math.nan, 1e-4)):
        with pytest.raises(PlantError):
            substeps(*bad)


def test_zoh_lands_exactly_on_the_period_when_dt_does_not_divide_it():
    plant = MassSpringDamper(k=4.0, c=0.3)
    x0, u = np.array([1.0, 2.0]), 0.5
    # 0.1 = 3 * 0.03 + 0.01; overshooting to 0.12 would be off by ~0.04 in x1
    got = integrate_zoh(plant, x0, u, 0.1, 0.03)
    np.testing.assert_allclose(got, exact_zoh(plant, x0, u, 0.1), atol=1e-7)


@pytest.mark.parametrize("plant", [OneLinkRobot.section5(), OneLinkRobot(0.8, 4.1, 30.0),
                                   NoKernel(0.8, 4.1, 30.0), MassSpringDamper(k=3.0, c=0.4, m=2.0),
                                   NoFastPath(k=3.0, c=0.4, m=2.0), Chain3(2.0, 3.0)])
def test_fast_zoh_matches_reference(plant):
    rng = np.random.default_rng(5)
    for period, dt in ((1e-3, 1e-4), (1e-3, 3e-4), (0.02, 0.02)):
        advance = make_zoh(plant, period, dt)
        for _ in range(20):
            x = rng.uniform(-2, 2, plant.n)
            u = float(rng.uniform(-5, 5))
            got = np.array(advance(tuple(x), u))
            np.testing.assert_allclose(got, integrate_zoh(plant, x, u, period, dt),
                                       rtol=1e-12, atol=1e-13)
            assert isinstance(advance(tuple(x), u), tuple)


# ------------------------------------------------------------------ eq. (11)
def test_section5_nominal_values():
    p = OneLinkRobot.section5()
    assert p.params() == pytest.approx({"alpha1": 1.0, "alpha2": 3.5, "alpha3": 34.335})
    q = OneLinkRobot.section5(T=0.5, m=2.0, a=1.0, g=10.0)
    assert q.params() == pytest.approx({"alpha1": 2.0, "alpha2": 2.0, "alpha3": 20.0})
    with pytest.raises(PlantError):
        OneLinkRobot.section5(T=0.0)


@pytest.mark.parametrize("x, u, expected", [
    ((0.0, 0.0), 0.0, (0.0, 0.0)),
    ((0.0, 1.0), 0.0, (1.0, -1.0 + 3.5)),
    ((math.pi / 2, 2.0), 0.5, (2.0, -2.0 + 0.0 - 34.335 + 0.5)),
    ((math.pi, -1.0), -2.0, (-1.0, 1.0 - 3.5 - 0.0 - 2.0)),
    ((-math.pi / 6, 0.5), 1.0, (0.5, -0.5 + 3.5 * 0.25 * math.cos(math.pi / 6)
                                 + 34.335 * 0.5 + 1.0)),
])
def test_one_link_equations_at_chosen_points(x, u, expected):
    p = OneLinkRobot.section5()
    x = np.array(x)
    np.testing.assert_allclose(p.f(x, u), expected, atol=1e-12)
    np.testing.assert_allclose(p.h(x) + p.g(x) * u, expected, atol=1e-12)
    np.testing.assert_array_equal(p.g(x), [0.0, 1.0])
    np.testing.assert_allclose(p.two_state_rhs()(x[0], x[1], u), expected, atol=1e-12)


def test_f_uses_this_instances_parameters():
    nominal = OneLinkRobot.section5()
    other = nominal.with_params(alpha3=10.0)
    x = np.array([math.pi / 2, 0.0])
    assert nominal.f(x, 0.0)[1] == pytest.approx(-34.335)
    assert other.f(x, 0.0)[1] == pytest.approx(-10.0)
    assert nominal.params()["alpha3"] == pytest.approx(34.335)  # the original is unchanged


def test_regressor_reproduces_h():
    rng = np.random.default_rng(0)
    for plant in (OneLinkRobot(1.3, 2.7, 30.0), MassSpringDamper(2.0, 0.7, m=3.0)):
        theta = np.array(list(plant.params().values()))
        zero = plant.with_params(**{k: 0.0 for k in plant.param_names})
        for _ in range(20):
            x = rng.uniform(-3, 3, 2)
            np.testing.assert_allclose(plant.h(x), zero.h(x) + plant.regressor(x) @ theta,
                                       atol=1e-12)


# ------------------------------------------------------------------ ρ(x)
@pytest.mark.parametrize("make", [
    lambda: (OneLinkRobot.section5(), {"alpha1": 0.25, "alpha2": 0.875, "alpha3": 8.58}),
    lambda: (MassSpringDamper(4.0, 0.5, m=2.0), {"k": 1.0, "c": 0.2}),
])
def test_delta_bound_bounds_the_true_mismatch(make):
    nominal, rho = make()
    rng = np.random.default_rng(11)
    worst_ratio = 0.0
    for _ in range(1000):
        true = nominal.with_params(**{k: getattr(nominal, k) + rho[k] * rng.uniform(-1, 1)
                                      for k in nominal.param_names})
        x = rng.uniform(-4, 4, 2)
        u = float(rng.uniform(-20, 20))
        ds = np.array([rng.uniform(0.5, 10.0), rng.uniform(0.2, 2.0)])
        mismatch = abs(ds @ (true.f(x, u) - nominal.f(x, u)))
        bound = nominal.delta_bound(x, ds, rho)
        assert mismatch <= bound * (1 + 1e-12) + 1e-12
        worst_ratio = max(worst_ratio, mismatch / bound)
    assert worst_ratio > 0.5  # the random instances come close to the bound


def test_delta_bound_is_attained_at_a_vertex_and_matches_closed_form():
    nominal = OneLinkRobot.section5()
    rho = {"alpha1": 0.25, "alpha2": 0.875, "alpha3": 8.58}
    x = np.array([0.4, -1.5])
    ds = np.array([7.0, 1.0])
    closed = 1.0 * (0.25 * 1.5 + 0.875 * 2.25 * math.cos(0.4) + 8.58 * math.sin(0.4))
    assert nominal.delta_bound(x, ds, rho) == pytest.approx(closed, rel=1e-14)
    # the generic regressor-based bound of the base class gives the same value
    assert Plant.delta_bound(nominal, x, ds, rho) == pytest.approx(closed, rel=1e-12)
    # the vertex that aligns every term: -Δα1 x2 > 0, Δα2 > 0, -Δα3 sin x1 > 0
    vertex = nominal.with_params(alpha1=1.0 + 0.25, alpha2=3.5 + 0.875, alpha3=34.335 - 8.58)
    mismatch = abs(ds @ (vertex.f(x, 0.0) - nominal.f(x, 0.0)))
    assert mismatch == pytest.approx(closed, rel=1e-12)
    # ∂s/∂x2 scales the bound; ∂s/∂x1 does not enter (x1' has no uncertain term)
    assert nominal.delta_bound(x, np.array([100.0, 2.0]), rho) == pytest.approx(2 * closed)


def test_delta_bound_validates_the_bounds():
    p = OneLinkRobot.section5()
    x, ds = np.zeros(2), np.array([1.0, 1.0])
    assert p.delta_bound(np.array([1.0, 1.0]), ds, {"alpha3": 2.0}) == pytest.approx(
        2.0 * math.sin(1.0))  # missing keys: known exactly
    with pytest.raises(PlantError, match="unknown"):
        p.delta_bound(x, ds, {"beta": 1.0})
    with pytest.raises(PlantError):
        p.delta_bound(x, ds, {"alpha1": -1.0})
    with pytest.raises(PlantError):
        p.delta_bound(x, ds, {"alpha1": math.inf})


# ------------------------------------------------------------------ parameters
def test_perturbed_draws_within_relative_box_and_reproducibly():
    nominal = OneLinkRobot.section5()
    draws = np.array([list(nominal.perturbed(np.random.default_rng(i), 0.25).params().values())
                      for i in range(2000)])
    nom = np.array(list(nominal.params().values()))
    rel = np.abs(draws - nom) / np.abs(nom)
    assert np.all(rel <= 0.25 + 1e-12)
    assert np.all(rel.max(axis=0) > 0.24)  # the whole interval is used
    np.testing.assert_allclose(draws.mean(axis=0), nom, rtol=0.02)
    a = nominal.perturbed(42, 0.25).params()
    assert a == nominal.perturbed(42, 0.25).params()
    assert a != nominal.perturbed(43, 0.25).params()
    only3 = nominal.perturbed(1, {"alpha3": 0.1})
    assert only3.alpha1 == nominal.alpha1 and only3.alpha2 == nominal.alpha2
    assert only3.alpha3 != nominal.alpha3
    with pytest.raises(PlantError):
        nominal.perturbed(1, {"gamma": 0.1})
    with pytest.raises(PlantError):
        nominal.perturbed(1, -0.1)


def test_relative_bounds():
    p = OneLinkRobot.section5()
    assert p.relative_bounds(0.25) == pytest.approx(
        {"alpha1": 0.25, "alpha2": 0.875, "alpha3": 0.25 * 34.335})


def test_with_params_validates_and_keeps_known_constants():
    p = MassSpringDamper(k=4.0, c=0.5, m=2.0)
    q = p.with_params(k=9.0)
    assert (q.k, q.c, q.m) == (9.0, 0.5, 2.0)
    assert p.k == 4.0
    np.testing.assert_allclose(q.A(), [[0.0, 1.0], [-4.5, -0.25]])
    with pytest.raises(PlantError, match="unknown"):
        p.with_params(m=3.0)  # m is a known constant, not an uncertain parameter
    with pytest.raises(PlantError):
        p.with_params(k=math.nan)
    with pytest.raises(PlantError):
        MassSpringDamper(k=1.0, c=1.0, m=0.0)
    with pytest.raises(PlantError, match="missing"):
        Chain3.__new__(Chain3)._set_params({"a": 1.0})


def test_mass_spring_damper_is_the_linear_system():
    p = MassSpringDamper(k=3.0, c=0.4, m=2.0)
    rng = np.random.default_rng(3)
    for _ in range(10):
        x = rng.normal(size=2)
        u = float(rng.normal())
        np.testing.assert_allclose(p.f(x, u), p.A() @ x + p.B() * u, atol=1e-14)
    assert p.state_names == ("position", "velocity")
    assert p.param_names == ("k", "c")
    # ρ(x) = |∂s/∂x2| (ρ_k |x1| + ρ_c |x2|) / m
    assert p.delta_bound(np.array([2.0, -1.0]), np.array([5.0, 3.0]),
                         {"k": 0.5, "c": 0.1}) == pytest.approx(3.0 * (1.0 + 0.1) / 2.0)


def test_generic_plant_interface_on_three_states():
    p = Chain3(2.0, 3.0)
    x = np.array([1.0, -1.0, 0.5])
    np.testing.assert_allclose(p.f(x, 2.0), [-1.0, 0.5, -2.0 + 3.0 - 0.5 + 2.0])
    # ρ(x) for ds/dx = (1, 2, 3): 3 (ρ_a |x1| + ρ_b |x2|)
    assert p.delta_bound(x, np.array([1.0, 2.0, 3.0]), {"a": 0.1, "b": 0.2}) == pytest.approx(
        3.0 * (0.1 + 0.2))
    assert "Chain3(a=2" in repr(p)
