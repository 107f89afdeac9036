"""``hyst-vsc excite`` and ``hyst-vsc identify`` as a user runs them; bad input refused.

The excite command's TRUE actuator is the one config/fig3.yaml draws (seed 1); its log
says so, and identify's JSON compares the estimate with it.  Every refusal is one line
on stderr naming the rule, exit code 2, no traceback and nothing written.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from helpers import assert_refused, log_of_v_only

from hyst_vsc_ros import cli
from hyst_vsc_ros.core.hysteresis import PARAM_NAMES, HysteresisParams
from hyst_vsc_ros.io.yaml_config import load_params_file, node_params
from hyst_vsc_ros.offline import Run

ROOT = Path(__file__).resolve().parents[1]
FIG3 = ROOT / "config" / "fig3.yaml"


@pytest.fixture(scope="module")
def excited(tmp_path_factory):
    out = tmp_path_factory.mktemp("excite") / "run"
    assert cli.main(["excite", str(FIG3), "--out", str(out), "--duration", "20",
                     "--measurement-noise", "1e-3"]) == 0
    return out


def test_excite_writes_a_csv_and_a_log_with_the_sequence_and_the_truth(excited):
    head = (excited / "excitation.csv").read_text().splitlines()[0]
    assert head == "t,v,u,u_true"
    data = np.loadtxt(excited / "excitation.csv", delimiter=",", skiprows=1)
    assert data.shape == (20000, 4)
    assert np.max(np.abs(data[:, 2] - data[:, 3])) <= 1e-3
    from hyst_vsc_ros.io.measurements import read_record

    rec = read_record(excited / "log")
    assert np.array_equal(rec.v, data[:, 1]) and np.array_equal(rec.u, data[:, 2])
    assert rec.config["excitation"]["duration"] == 20.0
    assert rec.config["measurement_noise"]["delta"] == 1e-3
    truth = Run.from_file(FIG3).true_hysteresis()
    assert rec.config["true_hysteresis"] == truth.as_dict()


def test_identify_from_the_log_gives_a_file_certify_can_read(excited, tmp_path, capsys):
    out = tmp_path / "id"
    code = cli.main(["identify", str(excited / "log"), "--base", str(FIG3), "--out",
                     str(out), "--noise", "1e-3"])
    assert code == 0, capsys.readouterr().err
    for name in ("identified.yaml", "identify.json", "samples.csv", "identify.png"):
        assert (out / name).is_file(), name
    data = json.loads((out / "identify.json").read_text())
    assert data["truth"]["inside_box"] is True
    assert data["consistent"] is True
    assert max(data["truth"]["relative_error"].values()) < 1e-3
    assert sum(v["count"] for v in data["samples_per_line"].values()) + data["not_used"] \
        == data["samples"] == 20000
    # hysteresis.* = box centre, rho.* = half widths, the rest as in the base
    ident = node_params(load_params_file(out / "identified.yaml"), "controller")
    base = node_params(load_params_file(FIG3), "controller")
    for k in PARAM_NAMES:
        lo, hi = data["box"][k]
        assert ident[f"hysteresis.{k}"] == pytest.approx(0.5 * (lo + hi), rel=1e-12)
        assert ident[f"rho.{k}"] == pytest.approx(0.5 * (hi - lo), rel=1e-9, abs=1e-15)
    for k, value in base.items():
        if not k.startswith(("hysteresis.", "rho.m_", "rho.c_")):
            assert ident[k] == value, k
    run = Run.from_file(out / "identified.yaml")  # loads and validates as every command does
    assert run.params["controller"]["law"] == "theorem"


def test_identify_from_a_csv_without_noise_keeps_the_base_rho(excited, tmp_path, capsys):
    csv = tmp_path / "bench.csv"
    data = np.loadtxt(excited / "excitation.csv", delimiter=",", skiprows=1)
    # a bench file: extra columns in another order, the TRUE u as the measurement
    np.savetxt(csv, np.column_stack([data[:, 3], data[:, 0], data[:, 1], data[:, 0] * 0]),
               delimiter=",", header="u,t,v,temperature", comments="")
    out = tmp_path / "id"
    assert cli.main(["identify", str(csv), "--base", str(FIG3), "--out", str(out),
                     "--no-plot"]) == 0
    assert "keeps the base file's rho" in capsys.readouterr().err
    doc = yaml.safe_load((out / "identified.yaml").read_text())["/**"]["ros__parameters"]
    truth = Run.from_file(FIG3).true_hysteresis()
    got = HysteresisParams(**doc["hysteresis"])
    assert np.max(np.abs(got.as_array() - truth.as_array()) / np.abs(truth.as_array())) < 1e-6
    assert doc["rho"]["m_r"] == 0.75
    assert not (out / "identify.png").exists()


def _csv(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _rows(n: int, t=None, v=None) -> str:
    t = np.arange(n) * 1e-3 if t is None else t
    v = np.sin(np.arange(n) * 0.3) * 3 if v is None else v
    return "".join(f"{float(a)!r},{float(b)!r},{float(b) * 0.5!r}\n"
                   for a, b in zip(t, v, strict=True))


@pytest.mark.parametrize("make, rule", [
    (lambda d: _csv(d / "a.csv", _rows(50)), "the first line must be a header naming"),
    (lambda d: _csv(d / "a.csv", "t,v,u\n" + _rows(20) + "0.5,nan,1.0\n"),
     "v is not finite in data row 21"),
    (lambda d: _csv(d / "a.csv", "t,v,u\n" + _rows(20, t=np.r_[np.arange(10), np.arange(10)]
                                                   * 1e-3)),
     "t must increase strictly: data row 11"),
    (lambda d: _csv(d / "a.csv", "t,v,u\n" + _rows(9)), "9 samples; at least 10"),
    (lambda d: _csv(d / "a.csv", "t,v,u\n" + _rows(200, v=2 + np.abs(np.sin(
        np.arange(200) * 0.1)))), "one line visited"),
    (lambda d: _csv(d / "a.csv", "t,v,u\n1,x,2\n"), "line 2 has no number"),
    (lambda d: d / "missing.csv", "no such file"),
])
def test_bad_input_is_one_line_naming_the_rule_and_nothing_is_written(make, rule, tmp_path,
                                                                      capsys):
    out = tmp_path / "out"
    assert_refused(["identify", str(make(tmp_path)), "--base", str(FIG3), "--out", str(out)],
                   rule, out, capsys)


def test_a_log_without_actuator_state_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    assert_refused(["identify", str(log_of_v_only(tmp_path / "bag")), "--base", str(FIG3),
                    "--out", str(out)], "no /actuator/state topic", out, capsys)


def test_an_existing_output_is_not_overwritten_without_force(excited, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    assert cli.main(["identify", str(excited / "log"), "--base", str(FIG3), "--out",
                     str(out)]) == 2
    assert "pass --force" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]


def test_excite_refuses_a_bad_range_with_one_line(tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["excite", str(FIG3), "--out", str(out), "--v-min", "5"]) == 2
    assert "need v_min < v_max" in capsys.readouterr().err
    assert not out.exists()


def test_excite_u_true_is_the_actuator_node_s_answer_bit_for_bit(excited):
    """u_true is what the actuator node computes (its own map, sample by sample), so
    that ``resim --actuator`` of a noise-free excite log reproduces it exactly (the
    vectorised path of the identification differed by up to 3e-14 in 6042 of 20000
    samples, and resim said the recorded run was not reproduced)."""
    from hyst_vsc_ros import experiment

    data = np.loadtxt(excited / "excitation.csv", delimiter=",", skiprows=1)
    run = Run.from_file(FIG3)
    actuator = experiment.make_actuator(run.params["actuator"], run.true_hysteresis())
    assert np.array_equal(data[:, 3], actuator.run(data[:, 1]))


def test_resim_of_a_noise_free_excite_log_is_exact(tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main(["excite", str(FIG3), "--out", str(out), "--duration", "5"]) == 0
    assert cli.main(["resim", str(out / "log"), "--actuator", "--out",
                     str(tmp_path / "resim")]) == 0, capsys.readouterr().err
    doc = json.loads((tmp_path / "resim" / "resim.json").read_text())
    assert doc["actuator"]["comparisons"]["u"]["differing_steps"] == 0


def test_excite_refuses_more_reversals_than_samples_at_once(tmp_path, capsys):
    """--reversals 10**12 built way points for ever (a loop of 10^12 Python steps)."""
    out = tmp_path / "out"
    assert cli.main(["excite", str(FIG3), "--out", str(out), "--duration", "1",
                     "--reversals", str(10**12)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and ("reversals must be <= the samples of the sequence (duration x "
                              "rate_hz = 1,000), got 1,000,000,000,000") in err[0], err
    assert not out.exists()


def test_identify_from_a_recovered_log_says_so(excited, tmp_path, capsys):
    mcap = next((excited / "log").glob("*.mcap")).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(mcap[: len(mcap) * 2 // 3])
    out = tmp_path / "id"
    assert cli.main(["identify", str(cut), "--base", str(FIG3), "--out", str(out),
                     "--noise", "1e-3", "--no-plot"]) == 0
    err = capsys.readouterr().err
    assert f"hyst-vsc identify: warning: recovered log: {cut}: " in err
    doc = json.loads((out / "identify.json").read_text())
    assert len(doc["warnings"]) == 1 and doc["warnings"][0].startswith("recovered log: ")
    assert doc["samples"] < 20000


def test_excite_too_slow_to_pass_the_corners_says_so_with_exit_code_1(tmp_path, capsys):
    """Ramps of 1e-300 .. 1e-3 v/s never leave v = 0 in 20 s: excite printed the
    spec's range 'v in [-2.192, 2.557]' and exit code 0; now the samples' range, a
    warning and exit code 1 (written, but identify will miss lines)."""
    out = tmp_path / "slow"
    assert cli.main(["excite", str(FIG3), "--out", str(out), "--speed-min", "1e-300",
                     "--speed-max", "1e-3"]) == 1
    captured = capsys.readouterr()
    v = np.loadtxt(out / "excitation.csv", delimiter=",", skiprows=1)[:, 1]
    assert f"v in [{v.min():.4g}, {v.max():.4g}]" in captured.out and v.max() < 1e-100
    assert ("hyst-vsc excite: warning: the sequence reaches only v in [0, "
            in captured.err) and "so identify will miss lines" in captured.err
    assert cli.main(["excite", str(FIG3), "--out", str(tmp_path / "ok"), "--duration",
                     "5"]) == 0  # the first full loop is done in 5 s
    assert "warning" not in capsys.readouterr().err
