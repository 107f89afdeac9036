"""The offline commands: simulate writes a run log, report reads any run log back."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import Writer

from hyst_vsc_ros.cli import main as cli
from hyst_vsc_ros.core.metrics import compute_metrics
from hyst_vsc_ros.io.bag import BagError, open_bag
from hyst_vsc_ros.io.runlog import CONFIG_RECORD, load_run, run_config
from hyst_vsc_ros.offline import Run

CONFIG = Path(__file__).resolve().parent.parent / "config"


@pytest.fixture(scope="module")
def offline_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "fig3"
    assert cli(["simulate", str(CONFIG / "fig3.yaml"), "--out", str(out),
                "--duration", "2"]) == 0
    return out


def test_simulate_log_is_a_ros2_bag_with_the_run_topics_and_config(offline_run):
    bag = open_bag(offline_run / "log")
    tops = bag.topics()
    for name in ("/joint_states", "/v", "/u", "/controller/diagnostics", "/actuator/state"):
        assert tops[name].count == 2001
    config = json.loads(bag.metadata()[CONFIG_RECORD]["config"])
    assert config["true_hysteresis"]["m_r"] > 0
    assert config["params"]["controller"]["lambda"] == 7.0
    assert (offline_run / "log" / "metadata.yaml").exists()


def test_log_read_back_equals_the_simulation_and_gives_the_same_metrics(offline_run):
    run = Run.from_file(CONFIG / "fig3.yaml")
    res = run.simulate(2.0)
    logged = load_run(offline_run / "log")
    assert logged.kind == "offline" and not logged.warnings
    np.testing.assert_allclose(logged.x, res.x, rtol=0, atol=0)
    np.testing.assert_array_equal(logged.v, res.v)
    np.testing.assert_array_equal(logged.u, res.u)
    assert list(logged.segment) == list(res.segment)
    direct = compute_metrics(res, run.true_hysteresis()).as_dict()
    summary = json.loads((offline_run / "report.json").read_text())["metrics"]
    for key in ("settling_time", "final_error", "total_variation", "interior_fraction",
                "control_effort"):
        assert summary[key] == pytest.approx(direct[key], rel=1e-9), key
    assert (offline_run / "report.png").stat().st_size > 10_000


def test_existing_outputs_are_not_overwritten_unless_forced(offline_run, capsys):
    assert cli(["report", str(offline_run / "log")]) == 2
    assert "exists; pass --force" in capsys.readouterr().err
    assert cli(["report", str(offline_run / "log"), "--force"]) == 0


def test_compare_of_a_log_with_itself_shows_no_difference(offline_run, tmp_path):
    assert cli(["report", str(offline_run / "log"), "--compare", str(offline_run / "log"),
                "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "compare.json").read_text())
    assert summary["max_abs_diff_x1"] == 0.0
    assert (tmp_path / "compare.png").exists()


def test_foreign_mcap_and_junk_get_a_clear_error_naming_the_file(tmp_path, capsys):
    foreign = tmp_path / "foreign.mcap"
    with open(foreign, "wb") as f:
        w = Writer(f)
        w.start(profile="", library="test")
        sid = w.register_schema("x", "jsonschema", b"{}")
        cid = w.register_channel("/x", "json", sid)
        w.add_message(cid, 1, b"{}", 1)
        w.finish()
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all" * 10)
    for path in (foreign, junk):
        assert cli(["report", str(path), "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err
        assert str(path) in err
    with pytest.raises(BagError, match=r"not a hyst_vsc_ros run log|profile|ros2"):
        load_run(foreign)


def test_bad_override_is_reported(capsys, tmp_path):
    assert cli(["simulate", str(CONFIG / "fig3.yaml"), "--out", str(tmp_path / "x"),
                "--set", "rho.m_s=2"]) == 2
    assert "m̂_s - rho_ms > 0" in capsys.readouterr().err


def test_offline_and_ros_runs_log_one_config_function(offline_run):
    run = Run.from_file(CONFIG / "fig3.yaml", {"lambda": 5.0})
    config = run.effective_config()
    assert config == run_config(run.params, source=str(CONFIG / "fig3.yaml"),
                                overrides={"lambda": 5.0})
    assert config["true_hysteresis"] == run.true_hysteresis().as_dict()
    assert config["x0"] == [1.0, 0.0] and config["errors"] == {}
    assert config["params"]["controller"]["lambda"] == 5.0
    # a ROS run that reached only the controller: nothing TRUE can be derived
    ros = run_config({"controller": run.params["controller"]}, source="ros:/")
    assert "true_hysteresis" not in ros and "x0" not in ros and ros["errors"] == {}
    bad = dict(run.params["actuator"], **{"hysteresis.m_s": -1.0})
    broken = run_config({"actuator": bad}, source="ros:/")
    assert "hysteresis.m_s" in broken["errors"]["true_hysteresis"]
    logged = json.loads(open_bag(offline_run / "log").metadata()[CONFIG_RECORD]["config"])
    assert set(logged) == set(Run.from_file(CONFIG / "fig3.yaml").effective_config())


def test_four_panel_draws_a_sim_result_and_core_imports_no_matplotlib(tmp_path):
    from hyst_vsc_ros.plotting.figures import four_panel

    run = Run.from_file(CONFIG / "fig3.yaml")
    png = four_panel(run.simulate(0.2), run.true_hysteresis(), tmp_path / "run.png", title="t")
    assert png == tmp_path / "run.png" and png.read_bytes()[:4] == b"\x89PNG"
    code = ("import sys, hyst_vsc_ros.core.simulate, hyst_vsc_ros.core.hysteresis_path; "
            "sys.exit('matplotlib' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code], timeout=60).returncode == 0


def test_bringup_reports_each_whole_second_once_even_when_a_poll_skips_one(capsys):
    """The progress of a run comes from polls of /clock that may skip a second on a
    loaded machine (0.9 s, then 2.3 s): each whole second reached is reported once."""
    from hyst_vsc_ros.commands import bringup

    stop = bringup._Stop()

    class Watcher:  # the simulated times the polls return, then Ctrl-C
        sim = True
        first_state = 0.0

        def __init__(self) -> None:
            self.times = [0.2, 0.9, 2.3, 2.4, 2.9, 3.0, 5.5, 5.6]

        def elapsed(self) -> float:
            if len(self.times) == 1:
                stop.event.set()
            return self.times.pop(0) if len(self.times) > 1 else self.times[0]

        def spin(self, seconds: float) -> None:
            pass

        def second_system(self) -> str:  # nobody else on the domain
            return ""

    assert bringup._run([], [], {}, None, 0.0, stop, Watcher(), 1e-3) == 0
    err = capsys.readouterr().err
    reports = [line.split("] ", 1)[1] for line in err.splitlines() if "] t = " in line]
    assert reports == ["t = 2 s", "t = 3 s", "t = 5 s", "t = 5.6 s: stopping on signal 0"]
