"""Every command's JSON result is strict JSON (RFC 8259): non-finite numbers are null.

Independent expectation: the standard library's parser with ``parse_constant`` set to
reject ``NaN``/``Infinity``/``-Infinity`` (what jq, JavaScript and serde do).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from hyst_vsc_ros.commands._common import json_text

CONFIG = Path(__file__).resolve().parents[1] / "config"


def _strict(text: str):
    def reject(name: str):
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=reject)


def test_non_finite_values_become_null_at_any_depth_and_finite_ones_stay_exact():
    data = {"a": math.nan, "b": [1.5, math.inf, -math.inf, (2.0, np.float64("nan"))],
            "c": {"d": np.array([0.1, np.inf]), "e": np.float32(0.5), "f": np.int64(3)},
            "g": "nan", "h": None, "i": True, "j": 1e-300}
    back = _strict(json_text(data))
    assert back == {"a": None, "b": [1.5, None, None, [2.0, None]],
                    "c": {"d": [0.1, None], "e": 0.5, "f": 3},
                    "g": "nan", "h": None, "i": True, "j": 1e-300}


def test_plain_json_dumps_would_not_be_strict():
    """The failure json_text prevents: the default writer emits NaN."""
    with pytest.raises(ValueError, match="NaN"):
        _strict(json.dumps({"a": math.nan}))


def test_sweep_json_is_strict_with_its_unreached_metrics_null(tmp_path):
    from hyst_vsc_ros.commands import sweep

    out = tmp_path / "out"
    code = sweep.main([str(CONFIG / "fig3.yaml"), "-n", "5", "--seed", "11",
                       "--duration", "0.4", "--out", str(out), "--engine", "scalar"])
    assert code in (0, 1)  # 1: not every short run settles
    doc = _strict((out / "sweep.json").read_text())
    values = [v for row in doc["runs"] for v in row.values()]
    assert all(not isinstance(v, float) or math.isfinite(v) for v in values)
    assert None in values  # 0.4 s runs do not all settle: their settling time is null
