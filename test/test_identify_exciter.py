"""The ``exciter`` node: the sequence of ``hyst-vsc excite`` on ``v``, sample for sample.

The node runs as its own process in a namespace of its own; an in-process probe named
``actuator`` (the reader the exciter waits for) records ``v`` and the latched spec.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from ros_helpers import FIG3, PY, NodeProcess, Probe, unique_ns

from hyst_vsc_ros import experiment
from hyst_vsc_ros.core.excitation import ExcitationSpec, excitation
from hyst_vsc_ros.io.yaml_config import load_params_file, node_params

pytestmark = pytest.mark.ros


def test_exciter_publishes_the_sequence_of_its_box_then_exits_0(tmp_path):
    from std_msgs.msg import Float64, String

    ns = unique_ns("exc")
    probe = Probe(ns, name="actuator", fresh=True)
    try:
        got = probe.subscribe(Float64, "v")
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        specs: list[str] = []
        probe.node.create_subscription(
            String, "exciter/excitation", lambda m: specs.append(m.data),
            QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL))
        proc = NodeProcess("exciter", tmp_path, ns=ns,
                           params={"excitation.duration": 0.3, "excitation.seed": 4})
        assert probe.spin_until(lambda: not proc.running and len(got) >= 300, 60), \
            proc.output()
        probe.spin_until(lambda: bool(specs), 10)
        assert proc.stop() == 0, proc.output()
    finally:
        probe.close()
    box = experiment.uncertainty_box(node_params(load_params_file(FIG3), "controller"))
    spec = ExcitationSpec.for_box(box, duration=0.3, seed=4)
    _, v = excitation(spec)
    assert np.array_equal(np.array([m.data for _, m in got]), v)
    assert json.loads(specs[0]) == spec.as_dict()
    assert "done: 300 samples published" in proc.output()


def test_exciter_with_an_invalid_range_exits_2_naming_the_rule(tmp_path):
    proc = NodeProcess("exciter", tmp_path, ns=unique_ns("exc"),
                       params={"excitation.range": "given", "excitation.v_min": 3.0})
    code = proc.popen.wait(timeout=60)
    proc.stop()
    assert code == 2
    assert "need v_min < v_max" in proc.output()


def test_a_recording_of_the_exciter_keeps_its_spec_and_identify_reads_it(tmp_path):
    """exciter -> actuator (wall clock) -> recorder, as docs/identification.md runs it:
    the log's configuration holds the exciter's spec (the latched ``exciter/excitation``),
    and ``identify`` finds the TRUE actuator of the log in it (noiseless: to 1e-6)."""
    from hyst_vsc_ros import cli
    from hyst_vsc_ros.io.bag import open_bag
    from hyst_vsc_ros.io.runlog import CONFIG_RECORD

    ns = unique_ns("excrec")
    bag, out = tmp_path / "bag", tmp_path / "ident"
    recorder = NodeProcess("recorder", tmp_path, ns=ns, argv=[
        PY, "-m", "hyst_vsc_ros.nodes.recorder_node", str(bag), "--config-timeout", "1",
        "--progress-period", "0.2", "--ros-args", "-r", f"__ns:={ns}"])
    actuator = NodeProcess("actuator", tmp_path, ns=ns, params={"clock": "wall"})
    try:
        assert recorder.wait_for_output("recorder: recording", 60), recorder.output()
        exciter = NodeProcess("exciter", tmp_path, ns=ns, params={
            "excitation.duration": 1.0, "excitation.seed": 4, "excitation.speed_min": 10.0,
            "wait_for_recorder": True})
        assert exciter.popen.wait(timeout=120) == 0, exciter.output()
        exciter.stop()
        # the recorder's progress lines count each topic: every answer of the actuator
        counts = re.compile(re.escape(f"{ns}/actuator/state ") + r"(\d+)")
        assert recorder.out.wait_for(  # at each line of its output
            lambda: max(map(int, counts.findall(recorder.output())), default=0) >= 1000,
            60), recorder.output()
    finally:
        actuator.stop()
        assert recorder.stop() == 0, recorder.output()
    config = json.loads(open_bag(bag).metadata()[CONFIG_RECORD]["config"])
    box = experiment.uncertainty_box(node_params(load_params_file(FIG3), "controller"))
    spec = ExcitationSpec.for_box(box, duration=1.0, seed=4, speed_min=10.0)
    assert config["excitation"] == spec.as_dict()
    assert cli.main(["identify", str(bag), "--base", str(FIG3), "--out", str(out),
                     "--no-plot"]) == 0
    data = json.loads((out / "identify.json").read_text())
    assert data["excitation"] == spec.as_dict()
    assert max(data["truth"]["relative_error"].values()) < 1e-6, data["truth"]


def test_exciter_refuses_a_misspelt_parameter_of_its_own_before_starting(tmp_path):
    proc = NodeProcess("exciter", tmp_path, ns=unique_ns("exc"),
                       params={"excitation.duraton": 2.0})
    code = proc.popen.wait(timeout=60)
    proc.stop()
    assert code == 2
    assert "unknown parameter 'excitation.duraton'" in proc.output()
    assert "did you mean 'excitation.duration'" in proc.output()
