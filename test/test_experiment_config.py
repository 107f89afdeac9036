"""Parameter specs, the YAML loader and the builders (YAML → core objects)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from hyst_vsc_ros import experiment as ex
from hyst_vsc_ros.core.control_step import carry_over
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
    # one /** section only: it applies under any namespace and '-p' after the file wins
    assert set(sections) == {"/**"}
    assert set(sections["/**"]) <= set(ex.SPECS)
    for node in ("plant", "actuator", "controller"):
        p = node_params(sections, node)
        assert set(ex.NODE_PARAMS[node]) <= set(p), node  # every value is written out
        ex.check(p, node)
        assert node_params(sections, node, namespace="/robot1/arm") == p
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


@pytest.mark.parametrize(("section", "fqn", "applies"), [
    ("/**", "/controller", True),
    ("/**", "/a/b/controller", True),
    ("/**/controller", "/controller", True),
    ("/**/controller", "/robot1/controller", True),
    ("/**/controller", "/a/b/controller", True),
    ("/**/controller", "/robot1/plant", False),
    ("/*/controller", "/robot1/controller", True),
    ("/*/controller", "/controller", False),
    ("/*/controller", "/a/b/controller", False),
    ("controller", "/controller", True),
    ("controller", "/robot1/controller", False),
    ("/robot1/controller", "/robot1/controller", True),
    ("/robot1/controller", "/robot2/controller", False),
    ("/robot1/*", "/robot1/plant", True),
])
def test_sections_match_node_names_as_rcl_matches_them(section, fqn, applies):
    from hyst_vsc_ros.io.yaml_config import matches

    assert matches(section, fqn) is applies


def test_later_matching_sections_win_in_file_order(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("/**/controller: {ros__parameters: {lambda: 7.0, x_ref: 2.0}}\n"
                 "/**: {ros__parameters: {lambda: 1.0}}\n"
                 "/*/controller: {ros__parameters: {x_ref: 9.0}}\n")
    sections = load_params_file(f)
    assert node_params(sections, "controller") == {"lambda": 1.0, "x_ref": 2.0}
    assert node_params(sections, "controller", "/robot1") == {"lambda": 1.0, "x_ref": 9.0}


@pytest.mark.parametrize(("text", "message"), [
    ("controller: {ros__parameters: {lamda: 3.0}}",
     "unknown parameter 'lamda' in section controller; did you mean 'lambda'?"),
    ("/**: {ros__parameters: {rho: {m_tt: 0.1}}}",
     "unknown parameter 'rho.m_tt' in section /**; did you mean 'rho.m_t'"),
    ("/**: {ros__parameters: {sede: 3}}",
     "unknown parameter 'sede' in section /**; did you mean 'seed'?"),
    ("/**/controller: {ros__parameters: {zzz: 3}}",
     "unknown parameter 'zzz' in section /**/controller"),
    ("controler: {ros__parameters: {lambda: 3.0}}",
     "unknown section 'controler'"),
    ("controller: {ros__parameters: {plant_rate_hz: 100.0}}",
     "parameter 'plant_rate_hz' in section controller is not a parameter of the controller "
     "(read by: plant); put it under /**"),
])
def test_unknown_keys_are_errors_naming_the_section_and_the_closest_names(
        tmp_path, text, message):
    f = tmp_path / "typo.yaml"
    f.write_text(text)
    with pytest.raises(ParamsFileError) as info:
        load_params_file(f)
    assert str(info.value).startswith(f"{f}: {message}")
    with pytest.raises(ParamsFileError):
        Run.from_file(f)
    assert "controller" in str(info.value) or "/**" in str(info.value)


def test_rclpy_parameters_are_not_unknown(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("/**: {ros__parameters: {use_sim_time: true, qos_overrides: "
                 "{/v: {publisher: {depth: 20}}}}}\n")
    assert load_params_file(f)["/**"]["use_sim_time"] is True


@pytest.mark.parametrize("command", ["simulate", "bringup"])
def test_a_typo_in_a_file_stops_the_entry_points_with_exit_2(tmp_path, capsys, command):
    from hyst_vsc_ros import cli

    f = tmp_path / "typo.yaml"
    f.write_text((CONFIG / "fig3.yaml").read_text().replace("lambda: 7.0", "lamda: 7.0"))
    out = tmp_path / "out"
    argv = [command, str(f)] + (["--out", str(out)] if command == "simulate" else [])
    with pytest.raises(SystemExit) as info:
        code = cli.main(argv)
        raise SystemExit(code)
    err = capsys.readouterr().err
    assert info.value.code == 2
    assert "unknown parameter 'lamda' in section /**; did you mean 'lambda'?" in err
    assert "Traceback" not in err and not out.exists()


def test_a_number_written_as_text_is_a_number_offline_as_in_rcl(tmp_path):
    # PyYAML (YAML 1.1) reads 1e-3 as a string; rcl's parser reads it as a double
    f = tmp_path / "p.yaml"
    f.write_text((CONFIG / "fig3.yaml").read_text().replace("epsilon: 0.05", "epsilon: 1e-3"))
    assert load_params_file(f)["/**"]["epsilon"] == "1e-3"
    assert Run.from_file(f).build()["law"].epsilon == 1e-3
    with pytest.raises(ex.ConfigError, match="epsilon must be finite"):
        ex.checked_value({"epsilon": "nan"}, "epsilon")
    with pytest.raises(ex.ConfigError, match="epsilon must be a number"):
        ex.checked_value({"epsilon": "small"}, "epsilon")


def test_theta_fraction_error_states_the_bound_it_enforces():
    spec = ex.SPECS["theta_fraction"]
    with pytest.raises(ex.ConfigError) as info:
        ex.checked_value({"theta_fraction": 1.0}, "theta_fraction")
    assert str(info.value) == "theta_fraction must be <= 0.999999999, got 1.0"
    assert float("0.999999999") == spec.hi


def _comment(path: Path) -> str:
    return " ".join(line.lstrip("# ") for line in path.read_text().splitlines()
                    if line.startswith("#"))


@pytest.mark.parametrize("name", ["backlash.yaml", "deadzone.yaml"])
def test_comments_of_backlash_and_deadzone_match_their_values(name):
    import re

    path = CONFIG / name
    p = node_params(load_params_file(path), "actuator")
    text = _comment(path)
    m_s = float(re.search(r"m_s = m_i = ([0-9.]+)", text).group(1))
    assert p["hysteresis.m_s"] == p["hysteresis.m_i"] == m_s
    exact = re.search(r";([^;]*) (?:are|is) exact \(rho = 0\)", text).group(1)
    for key in re.findall(r"\b([mc]_[a-z])\b", exact):
        assert p[f"rho.{key}"] == 0.0, key
    slopes = re.search(r"plant ±25%, ((?:m_[a-z],? )+)±15%", text).group(1)
    for key in re.findall(r"m_[a-z]", slopes):
        assert p[f"rho.{key}"] == pytest.approx(0.15 * p[f"hysteresis.{key}"]), key
    for key in ("c_r", "c_l"):
        assert p[f"rho.{key}"] == pytest.approx(0.35 * abs(p[f"hysteresis.{key}"])), key
    plant = node_params(load_params_file(path), "plant")
    for key in ("alpha1", "alpha2", "alpha3", "k", "c"):
        assert plant[f"rho.{key}"] == pytest.approx(0.25 * plant[f"plant.{key}"]), key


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


def test_carry_over_keeps_the_working_point_unless_the_box_changes():
    p = ex.defaults("controller")
    law = ex.make_law(p)
    import numpy as np

    for x1 in (0.8, 0.6, 0.4):
        law.compute(np.array([x1, -1.0]))
    kept = ex.make_law({**p, "lambda": 5.0})
    carry_over(kept, law)
    assert isinstance(kept, SlidingModeLaw) and kept.surface.lam == 5.0
    assert kept.estimator is law.estimator
    rebuilt = ex.make_law({**p, "rho.c_r": 0.2})
    carry_over(rebuilt, law)
    assert rebuilt.estimator is not law.estimator
    assert rebuilt.estimator.v == pytest.approx(law._last_v)
