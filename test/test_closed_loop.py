"""Closed-loop behaviour of the paper's laws on the Section 5 plant.

Every bound asserted here was measured first (numbers in each docstring), with a
margin; the expectations are the paper's claims: sliding is reached and kept, x
converges, without boundary layer the inner part of the loop is never entered, the
backlash law reduces to the l and r segments, Theorem 3.1 chatters less than Lemma
3.1 near an equilibrium inside the loop, and ignoring the hysteresis costs accuracy.
"""

from __future__ import annotations

import multiprocessing as mp
from pathlib import Path

import numpy as np
import pytest

from hyst_vsc_ros.core.metrics import compute_metrics, interior_mask, total_variation
from hyst_vsc_ros.offline import Run

CONFIG = Path(__file__).resolve().parent.parent / "config"

#: A box with 3% on the slopes and 0.05 on the offsets: small enough that the r, l
#: (and b, t) segments of Theorem 3.1 have non-empty robust intervals near x = 0.
SMALL_BOX = {
    **{f"rho.m_{j}": 0.03 * m for j, m in
       {"r": 5.0, "l": 8.0, "t": 0.7, "b": 0.5, "s": 1.0, "i": 1.0}.items()},
    **{f"rho.c_{j}": 0.05 for j in "rltb"},
}


def _fig3_draw(seed: int) -> tuple[float, float, float, float, bool]:
    run = Run.from_file(CONFIG / "fig3.yaml", {"seed": seed})
    res = run.simulate(2.0)
    m = compute_metrics(res, run.true_hysteresis())
    after = res.t > m.reaching_time + 0.05
    return (m.reaching_time, m.settling_time, m.max_error_tail,
            float(np.abs(res.s[after]).max()), m.diverged)


def _switching_draw(seed: int) -> tuple[float, float]:
    run = Run.from_file(CONFIG / "fig4_switching.yaml", {"seed": seed})
    res = run.simulate(2.0)
    m = compute_metrics(res, run.true_hysteresis())
    after = res.t > m.reaching_time
    inside = interior_mask(run.true_hysteresis(), res.v, res.u)
    return float(inside[after].mean()), m.final_error


def _pool_map(fn, items):
    ctx = mp.get_context("fork")
    with ctx.Pool(2) as pool:
        return pool.map(fn, items)


def test_nominal_fig3_reaches_sliding_and_converges():
    """seed = -1 (true = nominal).  Measured: reaching 0.077 s, settling 0.61 s,
    final |x1| 0.0039 (the boundary layer leaves a neighbourhood of the origin)."""
    run = Run.from_file(CONFIG / "fig3.yaml", {"seed": -1})
    res = run.simulate()
    m = compute_metrics(res, run.true_hysteresis())
    assert not m.diverged
    assert m.reaching_time < 0.15
    assert m.settling_time < 1.0
    assert m.max_error_tail < 0.01
    eps = run.value("controller", "epsilon")
    assert np.abs(res.s[res.t > m.reaching_time + 0.05]).max() <= eps
    assert abs(res.x[-1, 1]) < 0.01


@pytest.mark.slow
def test_fig3_200_random_draws_from_the_box_all_converge():
    """Plant ±25 %, c_j ±35 %, m_j ±15 %, seeds 0..199, 2 s each.

    Measured over the 200 draws: reaching time <= 0.087 s, settling <= 0.63 s,
    max |x1| over the last second <= 0.0055, |s| after reaching <= 0.038 < ε = 0.05.
    """
    rows = np.array(_pool_map(_fig3_draw, range(200)), dtype=float)
    reach, settle, tail, s_after, diverged = rows.T
    assert not diverged.any()
    assert reach.max() < 0.15
    assert settle.max() < 1.0
    assert tail.max() < 0.01
    assert s_after.max() <= 0.05  # sliding (within the boundary layer) is kept


@pytest.mark.slow
def test_without_boundary_layer_the_loop_interior_is_never_used_after_reaching():
    """ε = 0 (Fig. 4 d): 50 draws; measured interior fraction after reaching: exactly 0,
    and final |x1(2 s)| <= 2e-4."""
    rows = np.array(_pool_map(_switching_draw, range(50)), dtype=float)
    assert rows[:, 0].max() == 0.0
    assert rows[:, 1].max() < 1e-3


class _Recorder:
    """Wraps a law and keeps what it did at every step."""

    def __init__(self, law):
        self.law, self.outputs = law, []

    def __getattr__(self, name):
        return getattr(self.law, name)

    def reset(self, v0=0.0):
        self.law.reset(v0)

    def compute(self, x):
        out = self.law.compute(x)
        self.outputs.append(out)
        return out

    def decide(self, x):  # what ControlStep calls (then the law's commit)
        out = self.law.decide(x)
        self.outputs.append(out)
        return out


@pytest.mark.parametrize("seed", [-1, 0, 1, 2])
def test_backlash_uses_only_the_l_and_r_segments(seed):
    """Section 4: with m_t = m_b = 0 and c_t, c_b beyond the operating range the law
    reduces to the l and r segments (ref. [3]); checked for both branches of every
    boundary-layer blend too."""
    run = Run.from_file(CONFIG / "backlash.yaml", {"seed": seed})
    objs = run.build()
    from hyst_vsc_ros.core.simulate import simulate

    law = _Recorder(objs["law"])
    res = simulate(objs["plant"], objs["actuator"], law, objs["x0"], 3.0,
                   control_period=run.control_period, dt=run.dt, surface=law.surface)
    used = set()
    for out in law.outputs:
        used |= {out.segment_up, out.segment_down} - {""}
    assert used <= {"l", "r"}, used
    assert used == {"l", "r"}
    assert compute_metrics(res).max_error_tail < 0.02


def _chatter(law: str, x_ref: float, seed: int) -> tuple[float, float, float]:
    run = Run.from_file(CONFIG / "fig3.yaml", {"law": law, "x_ref": x_ref, "seed": seed,
                                               "epsilon": 0.0, **SMALL_BOX})
    res = run.simulate(4.0)
    tail = res.t > res.t[-1] - 2.0
    return (total_variation(res.u[tail]), float(np.ptp(res.v[tail])),
            total_variation(res.v[tail]))


@pytest.mark.parametrize(("x_ref", "seed"), [(0.0, -1), (0.0, 1), (0.03, -1), (0.03, 1)])
def test_theorem_chatters_less_than_lemma_near_an_equilibrium_inside_the_loop(x_ref, seed):
    """Equilibria inside the loop: u = α3 sin(x_ref) is 0 (x_ref = 0, inside [b(0), t(0)])
    or ≈ 1.03 (x_ref = 0.03).  ε = 0 (pure switching), λ = 7, small box, last 2 s of 4 s.
    Lemma 3.1 must jump between the half lines s and i; Theorem 3.1 uses r or t.

    Chattering measured as the total variation of the torque u the plant receives and
    the peak-to-peak amplitude of v.  Measured ratios theorem / lemma:
    TV(u) 0.63, 0.72, 0.48, 0.44; ptp(v) 0.90, 0.90, 0.81, 0.81.  (TV(v) itself is
    not always smaller: 0.76-0.90 here, but 1.2-1.3 at x_ref = -0.03, where the
    theorem switches more often with smaller jumps.)
    """
    tvu_th, pp_th, _ = _chatter("theorem", x_ref, seed)
    tvu_le, pp_le, _ = _chatter("lemma", x_ref, seed)
    assert tvu_th < 0.8 * tvu_le
    assert pp_th < 0.95 * pp_le


def _tail_error(law: str, epsilon: float) -> float:
    run = Run.from_file(CONFIG / "fig3.yaml", {"law": law, "epsilon": epsilon, "seed": 1})
    res = run.simulate(4.0)
    return compute_metrics(res).max_error_tail


def test_baselines_that_ignore_the_hysteresis_do_worse():
    """Metric: max |x1| over the last second, fig3 config, seed 1.

    Measured: theorem (ε = 0) 3e-5, theorem (ε = 0.05) 0.0063; PD (kp 40, kd 10) 0.0092;
    classic SMC assuming u = v 0.0055-0.05 with a limit cycle.  The PD baseline's
    steady-state error is 300 times the switching theorem's.
    """
    theorem = _tail_error("theorem", 0.0)
    pd = _tail_error("pd", 0.0)
    smc = _tail_error("smc", 0.0)
    assert pd > 30 * theorem
    assert smc > 30 * theorem


@pytest.mark.parametrize("seed", [-1, 3])
def test_second_plant_mass_spring_damper_is_stabilised_by_the_same_law(seed):
    """The plant interface is general: the same Theorem 3.1 law, built from
    config/mass_spring_damper.yaml, regulates a linear plant.  Measured (seed -1):
    reaching 0.145 s, settling 0.89 s, max |x1| over the last second 0.0044."""
    run = Run.from_file(CONFIG / "mass_spring_damper.yaml", {"seed": seed})
    res = run.simulate(3.0)
    m = compute_metrics(res, run.true_hysteresis())
    assert type(run.build()["plant"]).__name__ == "MassSpringDamper"
    assert m.reaching_time < 0.3
    assert m.settling_time < 1.5
    assert m.max_error_tail < 0.01


@pytest.mark.parametrize("config", ["fig3.yaml", "backlash.yaml", "fig4_switching.yaml"])
def test_both_working_point_methods_stabilise_and_the_bound_encloses_the_bank(config):
    """The default ``working_point.method: bound`` and the ``bank`` give the same
    qualitative result (measured 2026-12-15, 2 s, seed 3: final errors within 1e-3 of
    each other, e.g. fig3 0.0036 both); along the bound's run, a bank fed with the same
    commands never reports a later hit than the bound (its members lie in the box)."""
    from hyst_vsc_ros.core.working_point import WorkingPointEstimator

    results = {}
    for method in ("bank", "bound"):
        run = Run.from_file(CONFIG / config, {"seed": 3, "working_point.method": method})
        res = run.simulate(2.0)
        results[method] = (res, compute_metrics(res, run.true_hysteresis()))
        assert not results[method][1].diverged
        assert results[method][1].final_error < 0.02
    assert abs(results["bank"][1].final_error - results["bound"][1].final_error) < 1e-3
    res = results["bound"][0]
    law = run.build()["law"]
    bank = WorkingPointEstimator(law.box, 32, 0, 0.0, float(run.value("controller",
                                                                      "initial.v")))
    for k in range(len(res.v)):  # v_r_max[k] is what the law saw before command v[k]
        assert bank.v_r_max() <= res.v_r_max[k] + 1e-12
        assert bank.v_l_min() >= res.v_l_min[k] - 1e-12
        bank.update(res.v[k])
