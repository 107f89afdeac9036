"""Tests of ``hyst-vsc resim`` (hyst_vsc_ros.commands.resim), ROS-free.

The log is an offline run of ``config/fig3.yaml`` (1 s, ``hyst-vsc simulate``).  The
expectations are independent of the command: edited copies of the log (one u changed,
the TRUE parameters changed, topics removed, the file cut short) must give exactly the
differences that were put in, and the re-simulated v of an edited controller must equal
what the law built here directly from the recorded states computes.  Hand-built logs
(no simulator involved) whose TRUE actuator is a backlash or a dead zone must be
re-simulated as their closed forms (the play operator, the dead-zone map).  The ROS side (a
recording of the real actuator node re-simulated exactly) is in ``test_recorder.py``.
"""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from hyst_vsc_ros import experiment
from hyst_vsc_ros.commands import resim
from hyst_vsc_ros.commands import simulate as simulate_cmd
from hyst_vsc_ros.io.bag import BagWriter, open_bag
from hyst_vsc_ros.io.runlog import CONFIG_RECORD, load_run
from hyst_vsc_ros.offline import Run
from hyst_vsc_ros.studies.resim import resim_actuator, resim_controller

REPO = Path(__file__).resolve().parents[1]
FIG3 = REPO / "config" / "fig3.yaml"
STEPS = 1001  # 1 s at 1 kHz, both ends included


@pytest.fixture(scope="module")
def offline_log(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("resim") / "sim"
    code = simulate_cmd.main([str(FIG3), "--out", str(out), "--duration", "1",
                              "--no-report"])
    assert code == 0
    return out / "log"



def test_a_log_names_this_package_as_its_writer(offline_log):
    from mcap.reader import make_reader

    from hyst_vsc_ros import __version__

    with (offline_log / "log_0.mcap").open("rb") as f:
        library = make_reader(f).get_header().library
    assert library.startswith(f"hyst_vsc_ros {__version__}; mcap-python ")


def rewrite(src: Path, dst: Path, *, drop=(), change=None, config=None,
            chunk_size: int = 768 * 1024) -> Path:
    """Copy a log message by message; ``change(topic, k, raw) -> raw`` edits messages,
    ``config(dict) -> dict`` edits the configuration record."""
    reader = open_bag(src)
    counters: dict[str, int] = {}
    with BagWriter(dst, chunk_size=chunk_size) as bag:
        for topic, info in reader.topics().items():
            if topic not in drop:
                bag.add_topic(topic, info.msgtype)
        for name, data in reader.metadata().items():
            if name == CONFIG_RECORD and config is not None:
                cfg = config(json.loads(data["config"]))
                data = {**data, "config": json.dumps(cfg)}
            if name != "rosbag2":
                bag.add_metadata(name, data)
        for item in reader.messages(raw=True):
            if item.topic in drop:
                continue
            k = counters.get(item.topic, 0)
            counters[item.topic] = k + 1
            raw = bytes(item.message)
            if change is not None:
                raw = change(item.topic, k, raw)
            bag.write(item.topic, raw, item.log_time_ns, item.publish_time_ns)
    return dst


def float64_cdr(value: float) -> bytes:
    return b"\x00\x01\x00\x00" + np.float64(value).tobytes()


def cli(args: list[str], capsys) -> tuple[int, str, str]:
    code = resim.main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


def refused(args: list[str], capsys, *parts: str) -> None:
    """``hyst-vsc resim ARGS`` exits 2 with every one of ``parts`` in its stderr."""
    code, _, err = cli(args, capsys)
    assert code == 2, err
    for part in parts:
        assert part in err, err


# ---------------------------------------------------------------------- (a) actuator
def test_actuator_resim_of_an_offline_log_is_exact(offline_log, tmp_path, capsys):
    code, out, _ = cli([str(offline_log), "--actuator", "--out", str(tmp_path), "--check"],
                       capsys)
    assert code == 0
    doc = json.loads((tmp_path / "resim.json").read_text())
    stats = doc["actuator"]["comparisons"]["u"]
    assert stats["steps"] == STEPS
    assert stats["max_abs_diff"] == 0.0 and stats["rms_diff"] == 0.0
    assert stats["differing_steps"] == 0
    assert doc["actuator"]["source"] == "state"  # /actuator/state rows by default
    assert doc["actuator"]["initial_state"] == "config"
    assert doc["actuator"]["true_hysteresis"] == Run.from_file(FIG3).true_hysteresis().as_dict()
    assert "u" in out and "max|diff|" in out


def test_actuator_resim_from_v_and_u_is_exact(offline_log):
    result = resim_actuator(offline_log, source="topics")
    assert result["source"] == "topics"
    assert result["comparisons"]["u"]["steps"] == STEPS
    assert result["comparisons"]["u"]["max_abs_diff"] == 0.0
    np.testing.assert_array_equal(result["series"]["u"].resim, load_run(offline_log).u)


@pytest.mark.parametrize("source", ["topics", "state"])
def test_one_changed_output_is_found(offline_log, tmp_path, source):
    u500 = load_run(offline_log).u[500]

    def change(topic, k, raw):
        if k != 500:
            return raw
        if topic == "/u":
            return float64_cdr(u500 + 1e-3)
        if topic == "/actuator/state":  # Float64MultiArray: data[1] is u
            offset = raw.index(np.float64(u500).tobytes())
            return raw[:offset] + np.float64(u500 + 1e-3).tobytes() + raw[offset + 8:]
        return raw

    edited = rewrite(offline_log, tmp_path / "edited", change=change)
    stats = resim_actuator(edited, source=source)["comparisons"]["u"]
    assert stats["differing_steps"] == 1
    assert stats["first_differing_step"] == 500
    assert stats["first_differing_time"] == pytest.approx(0.5)
    assert stats["max_abs_diff"] == pytest.approx(1e-3, rel=1e-9)


def test_actuator_is_built_from_the_logged_truth(offline_log, tmp_path):
    def other_truth(cfg):
        cfg["true_hysteresis"]["m_b"] *= 1.05
        return cfg

    edited = rewrite(offline_log, tmp_path / "truth", config=other_truth)
    result = resim_actuator(edited)
    assert result["comparisons"]["u"]["max_abs_diff"] > 1e-3
    assert any("differ from those derived" in w for w in result["warnings"])


def test_without_u_the_state_rows_suffice(offline_log, tmp_path, capsys):
    no_u = rewrite(offline_log, tmp_path / "no_u", drop=("/u",))
    result = resim_actuator(no_u)
    assert result["source"] == "state" and result["comparisons"]["u"]["max_abs_diff"] == 0
    refused([str(no_u), "--actuator", "--source", "topics", "--out", str(tmp_path)], capsys,
            "/u", str(no_u))


def test_no_actuator_topics_is_an_error_naming_the_topic(offline_log, tmp_path, capsys):
    bare = rewrite(offline_log, tmp_path / "bare", drop=("/u", "/actuator/state"))
    refused([str(bare), "--actuator", "--out", str(tmp_path)], capsys,
            "no /u topic", str(bare))
    refused([str(bare), "--actuator", "--source", "state", "--out", str(tmp_path)], capsys,
            "no /actuator/state topic", str(bare))


# ---------------------------------------------------------------------- (b) controller
def test_controller_resim_without_edits_is_exact(offline_log, tmp_path, capsys):
    code, _, _ = cli([str(offline_log), "--controller", "--out", str(tmp_path), "--check"],
                     capsys)
    assert code == 0
    doc = json.loads((tmp_path / "resim.json").read_text())
    for name in ("v", "segment"):
        stats = doc["controller"]["comparisons"][name]
        assert stats["steps"] == STEPS
        assert stats["max_abs_diff"] == 0.0 and stats["differing_steps"] == 0, name


def test_controller_resim_with_lambda_changed(offline_log, tmp_path, capsys):
    code, out, err = cli([str(offline_log), "--controller", "--set", "lambda=5", "--out",
                          str(tmp_path), "--plot", "--check"], capsys)
    assert code == 1 and "check failed" in err  # it differs, so --check fails
    assert "lambda=5.0" in out
    assert (tmp_path / "resim_controller.png").stat().st_size > 10_000
    stats = json.loads((tmp_path / "resim.json").read_text())["controller"]
    assert stats["edits"] == {"lambda": 5.0}
    v = stats["comparisons"]["v"]
    assert v["max_abs_diff"] > 1.0 and v["differing_steps"] > STEPS // 2
    assert v["first_differing_step"] is not None and v["first_differing_step"] < 10

    # independent expectation: the edited law fed with the recorded states directly
    run = load_run(offline_log)
    params = dict(run.config["params"]["controller"], **{"lambda": 5.0})
    law = experiment.make_law(params)
    law.reset(float(params["initial.v"]))
    expected, last = [], float(params["initial.v"])
    for x in run.x:
        out_v = law.compute(x).v
        last = out_v if math.isfinite(out_v) else last
        expected.append(last)
    series = resim_controller(offline_log, {"lambda": 5.0})["series"]["v"]
    np.testing.assert_array_equal(series.resim, np.array(expected))
    np.testing.assert_array_equal(series.recorded, run.v)


def test_controller_needs_its_diagnostics(offline_log, tmp_path, capsys):
    no_diag = rewrite(offline_log, tmp_path / "no_diag", drop=("/controller/diagnostics",))
    refused([str(no_diag), "--controller", "--out", str(tmp_path)], capsys,
            "/controller/diagnostics", str(no_diag))


@pytest.mark.parametrize(("mode", "edit", "parts"), [
    ("--actuator", "lambda=5", ("truth",)),  # the actuator's parameters cannot be edited
    ("--controller", "seed=3", ("seed", "not a parameter of the controller")),
    ("--controller", "nope=1", ("nope",)),
    ("--controller", "lambda=-1", ("lambda",)),
])
def test_bad_edits_are_reported(offline_log, tmp_path, capsys, mode, edit, parts):
    refused([str(offline_log), mode, "--set", edit, "--out", str(tmp_path)], capsys, *parts)


def test_resim_json_keeps_both_modes(offline_log, tmp_path, capsys):
    assert cli([str(offline_log), "--actuator", "--out", str(tmp_path)], capsys)[0] == 0
    assert cli([str(offline_log), "--controller", "--out", str(tmp_path)], capsys)[0] == 0
    doc = json.loads((tmp_path / "resim.json").read_text())
    assert doc["log"] == str(offline_log) and {"actuator", "controller"} <= set(doc)
    other = rewrite(offline_log, tmp_path / "other")
    # another log's resim.json is not replaced
    refused([str(other), "--actuator", "--out", str(tmp_path)], capsys, "--force")
    assert cli([str(other), "--actuator", "--out", str(tmp_path), "--force"], capsys)[0] == 0


# ---------------------------------------------------------------------- damaged or foreign
def test_truncated_log_is_resimulated_up_to_its_last_chunk(offline_log, tmp_path):
    cut = rewrite(offline_log, tmp_path / "cut", chunk_size=16 * 1024)  # ~10 chunks
    (cut / "metadata.yaml").unlink()
    mcap = cut / "cut_0.mcap"
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    result = resim_actuator(cut)
    stats = result["comparisons"]["u"]
    assert 0 < stats["steps"] < STEPS and stats["max_abs_diff"] == 0.0
    assert any("recovered" in w for w in result["warnings"])
    ctrl = resim_controller(cut)["comparisons"]["v"]
    assert 0 < ctrl["steps"] < STEPS and ctrl["max_abs_diff"] == 0.0


def test_log_cut_inside_its_header_is_an_error_naming_the_file(offline_log, tmp_path, capsys):
    bad = tmp_path / "tiny.mcap"
    bad.write_bytes((offline_log / f"{offline_log.name}_0.mcap").read_bytes()[:20])
    refused([str(bad), "--actuator", "--out", str(tmp_path)], capsys, str(bad))


def test_junk_and_foreign_logs_are_errors_naming_the_file(tmp_path, capsys):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not a bag at all")
    refused([str(junk), "--controller", "--out", str(tmp_path)], capsys, str(junk))
    foreign = tmp_path / "foreign"
    with BagWriter(foreign) as bag:
        bag.add_topic("/chatter", "std_msgs/msg/String")
        bag.write_msg("/chatter", {"data": "hello"}, 1)
    refused([str(foreign), "--actuator", "--out", str(tmp_path)], capsys,
            str(foreign), CONFIG_RECORD)
    missing = tmp_path / "absent"
    refused([str(missing), "--actuator", "--out", str(tmp_path)], capsys, str(missing))


# ------------------------------------------------ hand-built logs with closed-form outputs
def _play(v: np.ndarray, half_width: float, u0: float) -> np.ndarray:
    """The play operator (backlash) of half width r: u_k = clip(u_{k-1}, v_k - r, v_k + r)."""
    out, u = np.empty(len(v)), u0
    for k, value in enumerate(v):
        u = min(max(u, value - half_width), value + half_width)
        out[k] = u
    return out


def _dead_zone(v: np.ndarray, d: float, m: float) -> np.ndarray:
    """u = m (v - d) above d, m (v + d) below -d, 0 in between."""
    return m * np.sign(v) * np.maximum(np.abs(v) - d, 0.0)


#: TRUE actuators whose outputs are known in closed form, for |v| <= 1.4: a backlash
#: (slopes 1 on r and l, flat top and bottom at +-2 never reached: the play operator of
#: half width 0.5) and a dead zone (the loop collapsed onto |v| <= 0.3, slope 2 beyond).
CLOSED_FORMS = {
    "backlash": ({"m_r": 1.0, "m_l": 1.0, "m_t": 0.0, "m_b": 0.0, "m_s": 1.0, "m_i": 1.0,
                  "c_r": 0.5, "c_t": 2.0, "c_l": -0.5, "c_b": -2.0},
                 lambda v: _play(v, 0.5, 0.0)),
    "dead zone": ({"m_r": 2.0, "m_l": 2.0, "m_t": 0.0, "m_b": 0.0, "m_s": 2.0, "m_i": 2.0,
                   "c_r": 0.3, "c_t": 0.0, "c_l": -0.3, "c_b": 0.0},
                  lambda v: _dead_zone(v, 0.3, 2.0)),
}


def hand_built(offline_log: Path, dst: Path, truth: dict, v: np.ndarray, u: np.ndarray
               ) -> Path:
    """A log with only ``/v`` and ``/u`` (1 kHz) and the configuration record of
    ``offline_log`` with ``truth`` as its TRUE hysteresis (initial state v = 0, u mid)."""
    meta = open_bag(offline_log).metadata()[CONFIG_RECORD]
    cfg = json.loads(meta["config"])
    cfg["true_hysteresis"] = dict(truth)
    assert cfg["params"]["actuator"]["initial.v"] == 0.0
    assert cfg["params"]["actuator"]["initial.u_mode"] == "mid"
    with BagWriter(dst) as bag:
        bag.add_topic("/v", "std_msgs/msg/Float64")
        bag.add_topic("/u", "std_msgs/msg/Float64")
        bag.add_metadata(CONFIG_RECORD, {**meta, "config": json.dumps(cfg)})
        for k, (a, b) in enumerate(zip(v, u, strict=True)):
            t = 1_000_000_000 + k * 1_000_000
            bag.write("/v", float64_cdr(a), t, t)
            bag.write("/u", float64_cdr(b), t + 1000, t + 1000)
    return dst


@pytest.mark.parametrize("name", sorted(CLOSED_FORMS))
def test_actuator_resim_of_a_hand_built_log_is_its_closed_form(offline_log, tmp_path, name):
    """Input: reversals of every size inside |v| <= 1.4 (a sine under a slower envelope);
    recorded u: the closed form.  The re-simulated u must be that closed form, and a
    recorded u off by 1e-3 at one step must be found there and only there."""
    truth, closed_form = CLOSED_FORMS[name]
    k = np.arange(1500)
    v = 1.4 * np.sin(0.031 * k) * (0.55 + 0.45 * np.cos(0.0041 * k))
    u = closed_form(v)
    assert np.ptp(u) > 1.0 and abs(v).max() <= 1.4
    log = hand_built(offline_log, tmp_path / "exact", truth, v, u)
    result = resim_actuator(log, source="topics")
    series = result["series"]["u"]
    assert result["true_hysteresis"] == truth
    np.testing.assert_array_equal(series.resim, u)  # bit for bit (measured 2026-12-20)
    assert result["comparisons"]["u"]["steps"] == len(k)
    assert result["comparisons"]["u"]["differing_steps"] == 0
    off = u.copy()
    off[700] += 1e-3
    stats = resim_actuator(hand_built(offline_log, tmp_path / "off", truth, v, off),
                                 source="topics")["comparisons"]["u"]
    assert stats["max_abs_diff"] == pytest.approx(1e-3, rel=1e-9)
    assert (stats["differing_steps"], stats["first_differing_step"]) == (1, 700)
