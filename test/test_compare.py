"""``hyst-vsc report A --compare B`` on two different runs: every reported difference.

The logs are two offline runs of ``config/fig3.yaml`` that differ (another seed, so
other TRUE parameters; another λ).  The expectations come from the simulations
themselves, not from the log reader or the command: the runs are simulated here
(:meth:`hyst_vsc_ros.offline.Run.simulate`) and the state differences are taken
sample by sample on the samples the command's 501-point grid falls on (both runs are
sampled at 1 kHz and the grid's step, 2 s / 500, is 4 samples); the metrics of each
side are those of its own simulation.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hyst_vsc_ros.cli import main as cli
from hyst_vsc_ros.core.metrics import compute_metrics
from hyst_vsc_ros.offline import Run

FIG3 = Path(__file__).resolve().parent.parent / "config" / "fig3.yaml"
DURATION = 2.0
#: The runs compared with the file's own (fig3: seed 1, λ = 7).
OTHERS = {"seed": {"seed": 7}, "lambda": {"lambda": 4.0}}


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("compare")
    out = {}
    for name, sets in {"fig3": {}, **OTHERS}.items():
        args = [f"--set={k}={v}" for k, v in sets.items()]
        assert cli(["simulate", str(FIG3), "--out", str(root / name), "--duration",
                    str(DURATION), "--no-report", *args]) == 0
        out[name] = root / name / "log"
    return out


@pytest.mark.parametrize("other", sorted(OTHERS))
def test_compare_reports_the_differences_of_the_two_runs(logs, tmp_path, other, capsys):
    assert cli(["report", str(logs["fig3"]), "--compare", str(logs[other]),
                "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "compare.json").read_text())
    run_a, run_b = Run.from_file(FIG3), Run.from_file(FIG3, OTHERS[other])
    a, b = run_a.simulate(DURATION), run_b.simulate(DURATION)
    assert len(a.t) == len(b.t) == 2001
    assert summary["compared_until_s"] == pytest.approx(DURATION, abs=1e-12)
    for j, name in enumerate(("x1", "x2")):
        expected = float(np.max(np.abs(a.x[::4, j] - b.x[::4, j])))
        assert expected > 1e-3, name  # the two runs do differ
        assert summary[f"max_abs_diff_{name}"] == pytest.approx(expected, rel=1e-9,
                                                                  abs=1e-12), name
    ma = compute_metrics(a, run_a.true_hysteresis()).as_dict()
    mb = compute_metrics(b, run_b.true_hysteresis()).as_dict()
    keys = ("settling_time", "final_error", "max_error_tail", "total_variation",
            "control_effort", "interior_fraction")
    for key in keys:
        got = summary["metrics"][key]
        assert got["a"] == pytest.approx(ma[key], rel=1e-9, abs=1e-15), key
        assert got["b"] == pytest.approx(mb[key], rel=1e-9, abs=1e-15), key
    assert any(ma[k] != pytest.approx(mb[k], rel=1e-6) for k in keys)
    printed = capsys.readouterr().out
    assert f"max |x1_A - x1_B| = {summary['max_abs_diff_x1']:.3g}" in printed
