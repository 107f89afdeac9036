"""Identification of the plant: data with a known truth, the box checked against it.

The TRUE plant is drawn from the paper's box (±25 % around the nominal values of each
model), the data are the package's own ZOH RK4 integration of it under a stabilising
feedback plus a random perturbation (core/identify_plant_excitation.py; the input is
recorded, so feedback data are fine), with or without bounded uniform noise on x1, x2
and u.  Independent checks:
the strip LPs against closed forms, the identified parameters against the truth.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_refused, log_of_v_only

from hyst_vsc_ros import cli
from hyst_vsc_ros.core.identify_box import BoxError, strip_box
from hyst_vsc_ros.core.identify_plant import PlantIdentifyError, identify_plant
from hyst_vsc_ros.core.identify_plant_excitation import plant_record
from hyst_vsc_ros.core.plants import PLANTS, Plant

ROOT = Path(__file__).resolve().parents[1]
FIG3 = ROOT / "config" / "fig3.yaml"
RATE = 1000.0


def nominal(model: str) -> Plant:
    cls = PLANTS[model]
    return cls(**{p.name: p.default for p in cls.parameters})


def record(true: Plant, duration: float, seed: int) -> tuple[np.ndarray, ...]:
    """(t, x, u) of the TRUE plant under the nominal model's feedback linearisation
    towards a random reference plus a random perturbation (the package's ZOH RK4)."""
    return plant_record(true, nominal(true.model), duration, seed, rate_hz=RATE)


def noisy(x: np.ndarray, u: np.ndarray, dx: float, du: float, seed: int
          ) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(10_000 + seed)
    return x + rng.uniform(-dx, dx, x.shape), u + rng.uniform(-du, du, u.shape)


def rel_error(got: dict[str, float], true: Plant) -> float:
    return max(abs(got[k] - v) / abs(v) for k, v in true.params().items())


# ------------------------------------------------------------------ the strip LPs
def test_strip_box_of_axis_strips_and_a_diagonal_is_the_closed_form():
    # |p1 - 1| <= 0.1, |p2 - 2| <= 0.1 and |p1 + p2 - y3| <= 0.05: with y3 = 3 the
    # diagonal cuts corners only (the square's extremes stay); with y3 = 2.9 it moves
    # the top of p1 to 2.95 - 1.9 = 1.05 (and of p2 to 2.95 - 0.9 = 2.05)
    a = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    box, _ = strip_box(a, np.array([1.0, 2.0, 3.0]), np.array([0.1, 0.1, 0.05]))
    assert box[0] == pytest.approx((0.9, 1.1), abs=1e-8)
    assert box[1] == pytest.approx((1.9, 2.1), abs=1e-8)
    box, _ = strip_box(a, np.array([1.0, 2.0, 2.9]), np.array([0.1, 0.1, 0.05]))
    assert box[0] == pytest.approx((0.9, 1.05), abs=1e-8)
    assert box[1] == pytest.approx((1.9, 2.05), abs=1e-8)
    assert box[0][0] <= 0.9 and box[0][1] >= 1.05  # padded outwards, never inwards


def test_strip_box_refuses_disjoint_strips_and_leaves_an_unseen_direction_open():
    a = np.array([[1.0, 0.0], [1.0, 0.0]])
    with pytest.raises(BoxError, match="no point is within"):
        strip_box(a, np.array([0.0, 1.0]), np.array([0.1, 0.1]))
    box, _ = strip_box(a, np.array([0.0, 0.05]), np.array([0.1, 0.1]))
    assert box[0] == pytest.approx((-0.05, 0.1), abs=1e-8)
    assert box[1] == (-np.inf, np.inf)


def test_strip_box_many_rows_equals_the_lp_over_every_row():
    rng = np.random.default_rng(0)
    p = np.array([0.5, -2.0, 3.0])
    a = rng.normal(size=(5000, 3))
    y = a @ p + rng.uniform(-0.01, 0.01, 5000)
    box, used = strip_box(a, y, np.full(5000, 0.01))
    assert used < 5000 and all(lo <= v <= hi for (lo, hi), v in zip(box, p, strict=True))
    from scipy.optimize import linprog

    full = linprog([1, 0, 0], A_ub=np.vstack([a, -a]), b_ub=np.r_[y + 0.01, 0.01 - y],
                   bounds=[(None, None)] * 3, method="highs")
    assert box[0][0] == pytest.approx(full.x[0], abs=1e-8)


# ------------------------------------------------------------------ targets
@pytest.mark.parametrize("model", sorted(PLANTS))
def test_noiseless_records_give_every_parameter_within_1e_6(model):
    true = nominal(model).perturbed(1, 0.25)
    t, x, u = record(true, 3.0, 0)
    ident = identify_plant(nominal(model), t, x, u)
    assert rel_error(ident.fit, true) <= 1e-6, (ident.fit, true.params())
    # and a box for a rounding-level bound holds the truth
    boxed = identify_plant(nominal(model), t, x, u, noise_x=(1e-9, 1e-9))
    assert boxed.contains(true.params()), (boxed.box, true.params())


@pytest.mark.parametrize("model, seeds", [("one_link", range(8)),
                                          ("mass_spring_damper", range(3)),
                                          ("cart_pendulum", range(3))])
def test_with_bounded_noise_on_x1_x2_and_u_the_truth_is_inside_the_box(model, seeds):
    outside = []
    for seed in seeds:
        plant = nominal(model)
        true = plant.perturbed(100 + seed, 0.25)
        t, x, u = record(true, 3.0, seed)
        delta = (1e-4, 1e-3)[seed % 2]
        xn, un = noisy(x, u, delta, delta, seed)
        ident = identify_plant(plant, t, xn, un, noise_x=(delta, delta), noise_u=delta,
                               prior_rho=plant.relative_bounds(0.25))
        if not ident.contains(true.params()):
            outside.append((seed, ident.box, true.params()))
        # a real box: narrower than the prior's
        for k, half in ident.half_widths().items():
            assert half < 0.25 * abs(getattr(plant, k)), (k, half)
    assert outside == []


@pytest.mark.slow
def test_one_hundred_noisy_seeds_truth_inside_the_box_every_time():
    plant = nominal("one_link")
    outside = []
    for seed in range(100):
        true = plant.perturbed(1000 + seed, 0.25)
        t, x, u = record(true, 2.0, seed)
        delta = (1e-4, 1e-3, 1e-2)[seed % 3]
        xn, un = noisy(x, u, delta, delta, seed)
        ident = identify_plant(plant, t, xn, un, noise_x=(delta, delta), noise_u=delta,
                               prior_rho=plant.relative_bounds(0.25))
        if not ident.contains(true.params()):
            outside.append(seed)
    assert outside == []


def test_the_box_shrinks_as_the_data_grow():
    plant = nominal("one_link")
    true = plant.perturbed(7, 0.25)
    t, x, u = record(true, 8.0, 3)
    xn, un = noisy(x, u, 1e-3, 1e-3, 3)
    widths = []
    for n in (2000, 8000):
        ident = identify_plant(plant, t[: n + 1], xn[: n + 1], un[:n], noise_x=(1e-3, 1e-3),
                               noise_u=1e-3, prior_rho=plant.relative_bounds(0.25))
        assert ident.contains(true.params())
        widths.append(np.array(list(ident.half_widths().values())))
    assert np.all(widths[1] <= widths[0] * 1.01)
    assert np.sum(widths[1] / widths[0]) < 0.85 * len(widths[0])


# ------------------------------------------------------------------ refusals
def test_a_plant_at_rest_is_refused_naming_the_parameter():
    t = np.arange(100) / RATE
    x = np.zeros((100, 2))
    with pytest.raises(PlantIdentifyError, match="parameter alpha1 is not excited"):
        identify_plant(nominal("one_link"), t, x, np.zeros(99))


def test_a_noise_bound_too_small_is_refused():
    plant = nominal("one_link")
    t, x, u = record(plant.perturbed(2, 0.25), 1.0, 1)
    xn, un = noisy(x, u, 1e-2, 1e-2, 1)
    with pytest.raises(PlantIdentifyError, match="no plant parameters are consistent"):
        identify_plant(plant, t, xn, un, noise_x=(1e-6, 1e-6), noise_u=1e-6)


def test_a_noise_bound_beyond_the_signal_is_refused():
    plant = nominal("one_link")
    t, x, u = record(plant, 0.2, 1)
    with pytest.raises(PlantIdentifyError, match=r"noise bound of x2 .* is not below the range"):
        identify_plant(plant, t, x, u, noise_x=(0.0, 1e300))


def test_windows_that_are_all_longer_than_the_record_are_refused():
    """A record of 201 samples has 200 intervals: a window of 200 fits, 201 does not
    (no strip at all: the fit had nothing to concatenate)."""
    plant = nominal("one_link")
    t, x, u = record(plant, 0.2, 1)
    assert len(t) == 201
    identify_plant(plant, t, x, u, windows=(200, 5000))  # the 200 fits, 5000 is skipped
    with pytest.raises(PlantIdentifyError, match="every window is longer than the record: "
                                                 "the shortest is 201 samples, the record "
                                                 "has 200 intervals"):
        identify_plant(plant, t, x, u, windows=(201, 5000))


# ------------------------------------------------------------------ the command
def _csv(path: Path, t: np.ndarray, x: np.ndarray, u: np.ndarray) -> Path:
    uu = np.append(u, u[-1])
    np.savetxt(path, np.column_stack([t, x, uu]), delimiter=",", header="t,x1,x2,u",
               comments="", fmt="%.17g")
    return path


def test_identify_plant_from_a_csv_writes_the_plant_part_of_a_parameter_file(tmp_path,
                                                                          capsys):
    import json

    import yaml

    from hyst_vsc_ros.offline import Run

    plant = nominal("one_link")
    true = plant.perturbed(5, 0.25)
    t, x, u = record(true, 3.0, 5)
    xn, un = noisy(x, u, 1e-4, 1e-4, 5)
    out = tmp_path / "id"
    code = cli.main(["identify-plant", str(_csv(tmp_path / "r.csv", t, xn, un)), "--base",
                     str(FIG3), "--out", str(out), "--noise-x1", "1e-4", "--noise-x2", "1e-4",
                     "--noise-u", "1e-4"])
    assert code == 0, capsys.readouterr().err
    data = json.loads((out / "identify_plant.json").read_text())
    doc = yaml.safe_load((out / "identified.yaml").read_text())["/**"]["ros__parameters"]
    for k, v in true.params().items():
        lo, hi = data["box"][k]
        assert lo <= v <= hi
        assert doc["plant"][k] == pytest.approx(0.5 * (lo + hi), rel=1e-12)
        assert doc["rho"][k] == pytest.approx(0.5 * (hi - lo), rel=1e-9)
    assert doc["rho"]["m_r"] == 0.75  # the hysteresis part copied from the base
    assert (out / "identify_plant.png").is_file()
    run = Run.from_file(out / "identified.yaml")  # a file every command reads
    assert run.params["plant"]["plant.model"] == "one_link"


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "run"
    assert cli.main(["simulate", str(FIG3), "--out", str(out), "--duration", "3",
                     "--no-report"]) == 0
    return out / "log"


def test_identify_plant_from_a_run_log_holds_the_true_plant(simulated, tmp_path, capsys):
    import json

    out = tmp_path / "id"
    code = cli.main(["identify-plant", str(simulated), "--base", str(FIG3), "--out",
                     str(out), "--noise-x2", "1e-9", "--no-plot"])
    assert code == 0, capsys.readouterr().err
    truth = json.loads((out / "identify_plant.json").read_text())["truth"]
    assert truth["inside_box"] is True
    assert max(truth["relative_error_fit"].values()) < 1e-6


def test_a_log_of_another_plant_model_than_the_base_s_is_refused(simulated, tmp_path,
                                                                capsys):
    """A one_link run identified as a mass_spring_damper gave a fit, exit code 0 and
    ``consistent: true``: a model the data are not of, said nowhere."""
    out = tmp_path / "out"
    assert_refused(["identify-plant", str(simulated), "--base",
                    str(ROOT / "config" / "mass_spring_damper.yaml"), "--out", str(out)],
                   f"{simulated} is a run of a one_link plant (its logged configuration); "
                   f"--base {ROOT / 'config' / 'mass_spring_damper.yaml'} names plant.model "
                   f"mass_spring_damper", out, capsys)


def test_a_recovered_log_is_named_on_stderr_in_the_json_and_the_title(simulated, tmp_path,
                                                                     capsys, monkeypatch):
    """A log cut short is read up to its last whole chunk, and the result says so."""
    import json

    from hyst_vsc_ros.plotting import identify_plant as plot

    mcap = next(simulated.glob("*.mcap")).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(mcap[: len(mcap) * 2 // 3])
    titles: list[str] = []
    draw = plot.identify_plant_figure
    monkeypatch.setattr(plot, "identify_plant_figure",
                        lambda *a, title="", **kw: titles.append(title) or draw(
                            *a, title=title, **kw))
    out = tmp_path / "id"
    assert cli.main(["identify-plant", str(cut), "--base", str(FIG3), "--out",
                     str(out)]) == 0
    err = capsys.readouterr().err
    line = next(x for x in err.splitlines() if "warning: recovered log" in x)
    assert line.startswith(f"hyst-vsc identify-plant: warning: recovered log: {cut}: ")
    assert line.endswith("only the part before the cut is used")
    doc = json.loads((out / "identify_plant.json").read_text())
    assert doc["warnings"] == [line.split("warning: ", 1)[1]]
    assert 0 < doc["duration_s"] < 3.0
    assert titles and titles[0].startswith("RECOVERED (truncated) log - ")
    whole = cli.main(["identify-plant", str(simulated), "--base", str(FIG3), "--out",
                      str(tmp_path / "whole")])
    assert whole == 0 and "recovered" not in capsys.readouterr().err
    assert json.loads((tmp_path / "whole" / "identify_plant.json").read_text())[
        "warnings"] == []


def _rows(n: int, t: np.ndarray | None = None) -> str:
    t = np.arange(n) * 1e-3 if t is None else t
    return "".join(f"{a!r},{math.sin(a)!r},{math.cos(a)!r},1.0\n" for a in map(float, t))


@pytest.mark.parametrize("make, rule", [
    (lambda d: d / "a.csv", "no such file"),
    (lambda d: (d / "a.csv").write_text(_rows(50)) and d / "a.csv",
     "the first line must be a header naming the columns t, x1, x2 and u"),
    (lambda d: (d / "a.csv").write_text("t,x1,x2,u\n" + _rows(20) + "0.5,nan,1,1\n")
     and d / "a.csv", "x1 is not finite in data row 21"),
    (lambda d: (d / "a.csv").write_text(
        "t,x1,x2,u\n" + _rows(20, np.r_[np.arange(10), np.arange(10)] * 1e-3))
     and d / "a.csv", "t must increase strictly: data row 11"),
    (lambda d: (d / "a.csv").write_text("t,x1,x2,u\n" + _rows(9)) and d / "a.csv",
     "9 samples; at least 10"),
    (lambda d: (d / "a.csv").write_text("t,x1,x2,u\n" + "".join(
        f"{k * 1e-3!r},0.0,0.0,0.0\n" for k in range(50))) and d / "a.csv",
     "parameter alpha1 is not excited"),
])
def test_bad_input_is_one_line_naming_the_rule_and_nothing_is_written(make, rule, tmp_path,
                                                                      capsys):
    out = tmp_path / "out"
    assert_refused(["identify-plant", str(make(tmp_path)), "--base", str(FIG3), "--out",
                    str(out), "--noise-x2", "1e-3"], rule, out, capsys)


def test_a_log_without_joint_states_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    assert_refused(["identify-plant", str(log_of_v_only(tmp_path / "bag")), "--base",
                    str(FIG3), "--out", str(out)], "no /joint_states topic", out, capsys)


def test_a_wall_clock_log_is_written_with_a_banner_and_exit_code_1(tmp_path, capsys):
    """A log of joint states whose effort is the u applied before each state: read with
    the shift (a bound of 1e-9 holds only if u is paired with the right interval), and a
    wall-clock run flagged: its u does not change at the samples."""
    import json

    from hyst_vsc_ros.io.measurements import write_plant_log

    plant = nominal("one_link")
    true = plant.perturbed(9, 0.25)
    t, x, u = record(true, 1.0, 9)
    bag = write_plant_log(tmp_path / "bag", t, x, u, {"params": {"plant": {"clock": "wall"}},
                                                      "true_plant": true.params()})
    out = tmp_path / "out"
    code = cli.main(["identify-plant", str(bag), "--base", str(FIG3), "--out", str(out),
                     "--noise-x2", "1e-9", "--no-plot"])
    err = capsys.readouterr().err
    assert code == 1, err
    assert "a wall-clock run" in err
    data = json.loads((out / "identify_plant.json").read_text())
    assert data["truth"]["inside_box"] is True and data["consistent"] is False
