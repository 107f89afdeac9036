"""The ``exciter`` node: the sequence of ``hyst-vsc excite`` on ``v``, sample for sample.

The node runs as its own process in a namespace of its own; an in-process probe named
``actuator`` (the reader the exciter waits for) records ``v`` and the latched spec.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from ros_helpers import FIG3, NodeProcess, Probe, unique_ns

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
