"""The identification targets at full size (slow: ~3 min here).

50 TRUE sets from the paper's box with noiseless exciter data (20 s at 1 kHz): every
parameter within 1e-6 relative.  Bounded uniform noise, delta in 1e-4, 1e-3, 1e-2, 50
seeds each (a TRUE set and a noise draw per seed): the truth inside the box for every
seed.  bench/bench_identify.py runs the same with 200 seeds per bound.
"""

from __future__ import annotations

import numpy as np
import pytest

from hyst_vsc_ros.core.excitation import ExcitationSpec, excitation
from hyst_vsc_ros.core.hysteresis import ExtendedHysteresis, HysteresisParams
from hyst_vsc_ros.core.identify import identify
from hyst_vsc_ros.core.identify_path import simulate_path
from hyst_vsc_ros.core.uncertainty import UncertaintyBox

pytestmark = pytest.mark.slow

PAPER_BOX = UncertaintyBox.relative(HysteresisParams.section5())
PAPER_RHO = {**{f"m_{j}": PAPER_BOX.rho_m[j] for j in "rltbsi"},
             **{f"c_{j}": PAPER_BOX.rho_c[j] for j in "rltb"}}
_, V = excitation(ExcitationSpec.for_box(PAPER_BOX))  # 20 s at 1 kHz


def record(p: HysteresisParams) -> np.ndarray:
    return simulate_path(p.as_array(), V, *ExtendedHysteresis(p, float(V[0])).state)


def rel_error(p: HysteresisParams, q: HysteresisParams) -> float:
    return float(np.max(np.abs(p.as_array() - q.as_array()) / np.abs(q.as_array())))


def test_fifty_noiseless_sets_every_parameter_within_1e_6():
    worst = max(rel_error(identify(V, record(p)).params, p)
                for p in PAPER_BOX.sample(50, 1000))
    assert worst <= 1e-6


@pytest.mark.parametrize("delta", [1e-4, 1e-3, 1e-2])
def test_the_truth_is_inside_the_box_for_every_seed(delta):
    outside, ratio = [], 0.0
    for seed in range(50):
        p = PAPER_BOX.sample(1, 5000 + seed)[0]
        u = record(p) + np.random.default_rng(seed).uniform(-delta, delta, len(V))
        ident = identify(V, u, noise=delta)
        if not ident.contains(p):
            outside.append(seed)
        ratio = max(ratio, max(0.5 * (hi - lo) / PAPER_RHO[k]
                               for k, (lo, hi) in ident.box.items()))
    assert outside == []
    if delta <= 1e-3:
        assert ratio <= 1 / 20
