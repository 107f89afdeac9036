"""Parameter specs, the YAML loader and the builders (YAML → core objects)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from hyst_vsc_ros import experiment as ex
from hyst_vsc_ros.core.laws import SlidingModeLaw
from hyst_vsc_ros.io.yaml_config import (
    ParamsFileError,
    dump_params_file,
    load_params_file,
    node_params,
)
from hyst_vsc_ros.offline import Run

CONFIG = Path(__file__).resolve().parent.parent / "config"
CONFIGS = sorted(CONFIG.glob("*.yaml"))


def test_every_node_parameter_has_a_spec_with_description_and_a_typed_default():
    for node, names in ex.NODE_PARAMS.items():
        for name in names:
            spec = ex.SPECS[name]
            assert spec.description, name
            assert spec.kind in (float, int, str, bool), name
            if spec.lo is not None:
                assert spec.lo <= spec.default <= spec.hi, name
            if spec.choices:
                assert spec.default in spec.choices, name
        ex.check(ex.defaults(node), node)


def test_the_uncertainty_bounds_lambda_epsilon_theta_and_set_point_are_live():
    live = {"lambda", "epsilon", "x_ref", "theta_rule", "theta_fraction", "theta_offset",
            "rho.d", *(n for n in ex.SPECS if n.startswith("rho."))}
    assert live <= ex.DYNAMIC
    assert not {n for n in ex.SPECS if n.startswith("hysteresis.")} & ex.DYNAMIC


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_config_files_are_ros_params_files_that_build(path):
    sections = load_params_file(path)
    assert {"/**", "plant", "actuator", "controller"} <= set(sections)
    for node in ("plant", "actuator", "controller"):
        p = node_params(sections, node)
        unknown = set(sections[node]) - set(ex.SPECS)
        assert not unknown, unknown
        ex.check(p, node)
    run = Run.from_file(path)
    assert run.control_period == pytest.approx(1e-3)


def test_node_section_overrides_the_wildcard_and_dump_round_trips(tmp_path):
    text = dump_params_file({"/**": {"lambda": 3.0, "rho.m_r": 0.5},
                             "/controller": {"lambda": 9.0}})
    f = tmp_path / "p.yaml"
    f.write_text(text)
    sections = load_params_file(f)
    assert node_params(sections, "controller") == {"lambda": 9.0, "rho.m_r": 0.5}
    assert node_params(sections, "plant") == {"lambda": 3.0, "rho.m_r": 0.5}


@pytest.mark.parametrize(("text", "match"), [
    ("controller: {lambda: 1}", "ros__parameters"),
    ("[1, 2]", "mapping"),
    ("a: [", "not valid YAML"),
])
def test_bad_params_files_are_rejected_with_the_file_named(tmp_path, text, match):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(ParamsFileError, match=match) as info:
        load_params_file(f)
    assert "bad.yaml" in str(info.value)


@pytest.mark.parametrize(("changes", "match"), [
    ({"rho.m_s": 1.5}, "m̂_s - rho_ms > 0"),
    ({"rho.c_r": -0.1}, "rho.c_r must be >= 0"),
    ({"lambda": math.nan}, "lambda must be finite"),
    ({"lambda": "fast"}, "lambda must be a number"),
    ({"law": "magic"}, "law must be one of"),
    ({"theta_fraction": 1.5}, "theta_fraction must be <="),
    ({"hysteresis.m_r": 0.6}, "m_r must exceed m_t and m_b"),
    ({"hysteresis.c_l": 3.0}, "corner order violated"),
    ({"rho.m_r": 4.5}, "min m_r > max"),
])
def test_invalid_values_name_the_violated_condition(changes, match):
    p = {**ex.defaults("controller"), **changes}
    with pytest.raises(ex.ConfigError, match=match):
        ex.check(p, "controller")


def test_integer_for_a_double_is_accepted():
    p = {**ex.defaults("controller"), "lambda": 7}
    law = ex.make_law(p)
    assert law.surface.lam == 7.0 and isinstance(law.surface.lam, float)


def test_truth_is_reproducible_from_the_seed_and_inside_the_box():
    p = ex.defaults("actuator")
    a = ex.true_hysteresis({**p, "seed": 3})
    b = ex.true_hysteresis({**p, "seed": 3})
    c = ex.true_hysteresis({**p, "seed": 4})
    assert a == b and a != c
    ex.uncertainty_box(p).check(a)
    assert ex.true_hysteresis({**p, "seed": -1}) == ex.hysteresis_nominal(p)
    plant_p = ex.defaults("plant")
    tp = ex.true_plant({**plant_p, "seed": 3}).params()
    nominal = ex.plant_nominal(plant_p).params()
    bounds = ex.plant_bounds(plant_p)
    assert tp != nominal
    assert all(abs(tp[k] - nominal[k]) <= bounds[k] for k in nominal)


def test_update_law_keeps_the_working_point_unless_the_box_changes():
    p = ex.defaults("controller")
    law = ex.make_law(p)
    import numpy as np

    for x1 in (0.8, 0.6, 0.4):
        law.compute(np.array([x1, -1.0]))
    kept = ex.update_law(law, {**p, "lambda": 5.0})
    assert isinstance(kept, SlidingModeLaw) and kept.surface.lam == 5.0
    assert kept.estimator is law.estimator
    rebuilt = ex.update_law(law, {**p, "rho.c_r": 0.2})
    assert rebuilt.estimator is not law.estimator
    assert rebuilt.estimator.v == pytest.approx(law._last_v)
