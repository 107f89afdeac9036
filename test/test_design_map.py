"""Design map over (λ, ε): grid parsing, the Pareto front, the numbers and the command.

Independent expectations: numpy.linspace, the definition of dominance checked pair by
pair, a grid point re-simulated with the scalar simulator and the metric functions, and
the paper's claim that the boundary layer reduces chattering; and every cell of every
map of a 3 x 3 grid with 3 TRUE draws against the same runs made one by one with the
scalar simulator, the worst draw kept, with the Pareto front and its (λ, ε) labels
recomputed from those maps.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hyst_vsc_ros import experiment
from hyst_vsc_ros.commands import design_map as design_map_cmd
from hyst_vsc_ros.core.batch_sim import simulate_batch
from hyst_vsc_ros.core.metrics import final_error, settling_time, total_variation
from hyst_vsc_ros.core.simulate import simulate
from hyst_vsc_ros.offline import Run
from hyst_vsc_ros.studies.design_map import MAP_METRICS, design_map, grid, pareto_front

CONFIG = Path(__file__).resolve().parent.parent / "config"


def test_grid_is_linspace_or_one_number():
    np.testing.assert_array_equal(grid("2:12:11"), np.linspace(2, 12, 11))
    np.testing.assert_array_equal(grid("0.05"), [0.05])
    for bad in ("2:12", "a:b:3", "0:1:0", "1:inf:3"):
        with pytest.raises(ValueError, match=r"START:STOP:NUM|NUM >= 1"):
            grid(bad)


def test_pareto_front_is_the_set_of_non_dominated_points():
    rng = np.random.default_rng(0)
    a, b = rng.uniform(size=(6, 7)), rng.uniform(size=(6, 7))
    a[0, 0] = np.inf
    front = pareto_front(a, b)
    fa, fb = a.ravel(), b.ravel()
    for i, on in enumerate(front.ravel()):
        dominated = any(fa[k] <= fa[i] and fb[k] <= fb[i] and (fa[k] < fa[i] or fb[k] < fb[i])
                        for k in range(len(fa)) if np.isfinite(fa[k]))
        assert on == (np.isfinite(fa[i]) and not dominated)
    assert pareto_front(np.array([1.0, 2.0, 3.0]), np.array([3.0, 2.0, 1.0])).all()
    assert pareto_front(np.array([1.0, 2.0]), np.array([1.0, 2.0])).tolist() == [True, False]


@pytest.fixture(scope="module")
def small_map():
    run = Run.from_file(CONFIG / "fig3.yaml")
    return run, design_map(run, "theorem", [4.0, 8.0], [0.0, 0.1], simulate_batch,
                           duration=1.5)


def test_a_grid_point_equals_its_scalar_run(small_map):
    run, dm = small_map
    p = run.params
    law = experiment.make_law({**p["controller"], "lambda": 8.0, "epsilon": 0.1})
    res = simulate(experiment.true_plant(p["plant"]), experiment.make_actuator(p["actuator"]),
                   law, experiment.initial_state(p["plant"]), 1.5, run.control_period,
                   run.dt, surface=law.surface)
    assert dm.values["final_error"][1, 1] == final_error(res.x[:, 0])
    assert dm.values["chattering"][1, 1] == total_variation(res.u)
    assert dm.values["final_error"].shape == (2, 2) and not dm.diverged.any()


def test_the_boundary_layer_reduces_chattering(small_map):
    """Measured 2026-12-15 (1.5 s): TV of u about 1.5e4 with ε = 0 against 2e2-4e2 with
    ε = 0.1, at both λ; the front holds both kinds of point."""
    _, dm = small_map
    ch = dm.values["chattering"]
    assert (ch[0] > 5 * ch[1]).all()
    assert dm.values["final_error"][0].min() < dm.values["final_error"][1].min()
    assert dm.pareto[0].any() and dm.pareto[1].any()


def test_command_writes_json_and_png_and_rejects_bad_grids(tmp_path, capsys):
    args = [str(CONFIG / "fig3.yaml"), "--lambda", "5", "--epsilon", "0.05:0.1:2",
            "--duration", "1"]
    assert design_map_cmd.main([*args, "--out", str(tmp_path / "m")]) == 0
    data = json.loads((tmp_path / "m" / "design_map.json").read_text())
    assert data["epsilon"] == [0.05, 0.1] and len(data["metrics"]["chattering"]) == 2
    assert data["pareto_front"]
    assert (tmp_path / "m" / "design_map.png").stat().st_size > 10_000
    capsys.readouterr()
    assert design_map_cmd.main([*args, "--lambda", "0:1:2", "--out",
                                str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "lambda > 0" in err[0]
    assert not (tmp_path / "bad").exists()


def test_the_map_is_the_same_in_chunks_on_local_processes(small_map):
    """Chunks of 1 run on 2 worker processes give the very same map as one chunk here."""
    from hyst_vsc_ros.distributed import ChunkMapper

    run, here = small_map
    calls = []
    spread = design_map(run, "theorem", [4.0, 8.0], [0.0, 0.1], simulate_batch,
                        duration=1.5, chunk=1, mapper=ChunkMapper(None, 2),
                        progress=lambda done, total: calls.append((done, total)))
    for name in here.values:
        np.testing.assert_array_equal(spread.values[name], here.values[name])
    np.testing.assert_array_equal(spread.diverged, here.diverged)
    assert calls and calls[-1] == (4, 4)  # with a mapper, progress counts the 4 chunks


def test_command_runs_on_workers_and_checks_its_options(tmp_path, capsys):
    args = [str(CONFIG / "fig3.yaml"), "--lambda", "5", "--epsilon", "0.05:0.1:2",
            "--duration", "0.5"]
    assert design_map_cmd.main([*args, "--out", str(tmp_path / "one")]) == 0
    assert design_map_cmd.main([*args, "--chunk", "1", "--workers", "2",
                                "--out", str(tmp_path / "two")]) == 0
    assert "2 local process(es)" in capsys.readouterr().err
    one = json.loads((tmp_path / "one" / "design_map.json").read_text())["metrics"]
    two = json.loads((tmp_path / "two" / "design_map.json").read_text())["metrics"]
    assert one == two
    for bad in (["--workers", "0"], ["--chunk", "-1"]):
        with pytest.raises(SystemExit) as exc:
            design_map_cmd.main([*args, *bad])
        assert exc.value.code == 2


# ------------------------------------------------- every cell, every map, several draws
LAMBDAS, EPSILONS, SEED, DRAWS, SECONDS = [6.0, 8.0, 11.0], [0.0, 0.05, 0.1], 3, 3, 1.0


def _one_run(law: str, lam: float, eps: float, seed: int) -> dict[str, float]:
    """The four metrics of one run of the file with ``seed`` (its TRUE draw), λ and ε,
    by the scalar simulator, computed here from their definitions."""
    run = Run.from_file(CONFIG / "fig3.yaml", {"seed": seed, "law": law, "lambda": lam,
                                               "epsilon": eps})
    res = run.simulate(SECONDS)
    assert not res.diverged
    e = res.x[:, 0] - float(run.value("controller", "x_ref"))
    return {"final_error": abs(e[-1]),
            "settling_time": settling_time(res.t, e, 0.02, absolute=True),
            "chattering": float(np.sum(np.abs(np.diff(res.u)))),
            "control_effort": float(np.sum(np.abs(res.u[:-1]) * np.diff(res.t)))}


@pytest.fixture(scope="module")
def drawn_map():
    """A 3 x 3 (ε, λ) map over 3 TRUE draws (seeds 3, 4, 5: in every map some cell's
    worst draw is not the last one), and the worst over the draws of the same runs made
    one by one: {metric: (n_eps, n_lam)} and every draw's values."""
    run = Run.from_file(CONFIG / "fig3.yaml")
    dm = design_map(run, "theorem", LAMBDAS, EPSILONS, simulate_batch, duration=SECONDS,
                    n_draws=DRAWS, seed=SEED, chunk=7)
    each = np.array([[[[_one_run("theorem", lam, eps, s)[m] for m in MAP_METRICS]
                       for s in range(SEED, SEED + DRAWS)] for lam in LAMBDAS] for eps in EPSILONS])
    worst = {m: each[:, :, :, k].max(axis=2) for k, m in enumerate(MAP_METRICS)}
    return dm, worst, each


def test_every_cell_of_every_map_is_the_worst_of_its_draws(drawn_map):
    dm, worst, each = drawn_map
    assert dm.n_draws == DRAWS and not dm.diverged.any()
    for name in MAP_METRICS:
        assert dm.values[name].shape == (len(EPSILONS), len(LAMBDAS))
        np.testing.assert_allclose(dm.values[name], worst[name], rtol=1e-9, atol=1e-12,
                                   err_msg=name)
    # in every map the draws differ and the last draw is not always the worst
    assert np.isfinite(each).all()
    for k, name in enumerate(MAP_METRICS):
        assert (np.ptp(each[:, :, :, k], axis=2) > 0).all(), name
        assert (each[:, :, -1, k] < each[:, :, :, k].max(axis=2)).any(), name


def test_the_pareto_labels_are_those_of_the_grid(drawn_map):
    """The front: the cells not dominated in (final error, chattering) by any other cell
    of the one-by-one maps, labelled with their own λ and ε."""
    dm, worst, _ = drawn_map
    fe, ch = worst["final_error"], worst["chattering"]
    cells = [(i, j) for i in range(len(EPSILONS)) for j in range(len(LAMBDAS))]
    front = [(i, j) for i, j in cells
             if not any(fe[a, b] <= fe[i, j] and ch[a, b] <= ch[i, j]
                        and (fe[a, b] < fe[i, j] or ch[a, b] < ch[i, j]) for a, b in cells)]
    assert 1 < len(front) < len(cells)
    points = dm.front_points()
    expected = sorted(({"lambda": LAMBDAS[j], "epsilon": EPSILONS[i]} for i, j in front),
                      key=lambda p: ch[EPSILONS.index(p["epsilon"]), LAMBDAS.index(p["lambda"])])
    assert [{"lambda": p["lambda"], "epsilon": p["epsilon"]} for p in points] == expected
    for p in points:
        i, j = EPSILONS.index(p["epsilon"]), LAMBDAS.index(p["lambda"])
        assert p["final_error"] == pytest.approx(fe[i, j], rel=1e-9)
        assert p["chattering"] == pytest.approx(ch[i, j], rel=1e-9)
    as_json = dm.as_dict()
    assert as_json["lambda"] == LAMBDAS and as_json["epsilon"] == EPSILONS
    assert as_json["pareto_front"] == points


def test_a_long_pareto_front_is_printed_in_twenty_rows_and_written_whole(tmp_path, capsys):
    """On a fine grid every point can be on the front: 200 points were 200 lines (a
    10 000-point grid printed 10 000); now 20 evenly spaced rows, both ends kept, and a
    line saying where the rest is."""
    import json

    from hyst_vsc_ros.cli import main as cli

    argv = ["design-map", str(CONFIG / "fig3.yaml"), "--lambda", "2:12:200", "--epsilon", "0",
            "--duration", "0.01", "--out", str(tmp_path / "map")]
    assert cli(argv) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    front = json.loads((tmp_path / "map" / "design_map.json").read_text())["pareto_front"]
    assert len(front) > 20
    rows = lines[2:-1]
    assert len(rows) == 20
    assert lines[-1] == (f"(20 of the {len(front)} points of the front, evenly spaced; "
                         f"design_map.json has all)")
    first, last = (f"{p['lambda']:8.4g} {p['epsilon']:8.4g} {p['final_error']:12.4g} "
                   f"{p['chattering']:11.4g}" for p in (front[0], front[-1]))
    assert rows[0] == first and rows[-1] == last
