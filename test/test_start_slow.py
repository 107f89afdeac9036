"""A node that is in the graph but still starting (a cold numba cache compiles the
controller's law for seconds, ~15 s under load) is not taken for one that never comes.

The controller here builds its law only when the test lets it (its ``experiment.check``
waits for a file): a start as slow as the test wants, past the plant's grace of
``start_gate.GRACE_S``.  Its reader of ``joint_states`` exists while it builds, so the
plant, past its grace, still sends x0 to it, and the run is the lockstep one: no late
step, one v per state (docs/clock-modes.md, "Start").
"""

from __future__ import annotations

import json
import re
import textwrap

import pytest
from ros_helpers import PY, START_S, NodeProcess, Probe, lockstep_config, unique_ns

from hyst_vsc_ros.nodes.start_gate import GRACE_S

pytestmark = pytest.mark.ros

#: A controller whose start-up check (the law's build) waits for a file to exist.
_SLOW_CONTROLLER = textwrap.dedent('''
    import pathlib, sys, time
    from hyst_vsc_ros import experiment
    release = pathlib.Path(sys.argv.pop(1))
    check = experiment.check
    def slow_check(p, kind):
        if kind == "controller" and not release.exists():
            print("the build waits for the release", flush=True)
            while not release.exists():
                time.sleep(0.05)
        return check(p, kind)
    experiment.check = slow_check
    from hyst_vsc_ros.nodes import controller_node
    sys.exit(controller_node.main())
''')


def _reader_of(probe: Probe, topic: str, node: str) -> bool:
    infos = probe.node.get_subscriptions_info_by_topic(topic)
    return any(i.node_name == node and i.node_namespace == probe.ns for i in infos)


def test_a_controller_still_building_its_law_gets_x0_past_the_plants_grace(tmp_path):
    ns = unique_ns("slow")
    cfg = lockstep_config(tmp_path)  # a lost x0 would hold the plant 60 s, then a late step
    params = {"experiment.duration": 0.05, "real_time_factor": 0.0}
    probe = Probe(ns)
    from std_msgs.msg import Float64

    vs = probe.subscribe(Float64, "v")
    release = tmp_path / "release"
    script = tmp_path / "slow_controller.py"
    script.write_text(_SLOW_CONTROLLER)
    ros = ["--ros-args", "-r", f"__ns:={ns}", "--params-file", str(cfg),
           *[a for k, v in params.items() for a in ("-p", f"{k}:={v}")]]
    procs = [NodeProcess(kind, tmp_path, ns=ns, params_file=cfg, params=params)
             for kind in ("plant", "actuator")]
    procs.append(NodeProcess("controller", tmp_path, ns=ns,
                             argv=[PY, str(script), str(release), *ros]))
    plant, _actuator, controller = procs
    try:
        assert controller.wait_for_output("the build waits for the release", START_S), \
            controller.output()
        # in the graph and building: its reader is there already
        assert probe.spin_until(lambda: _reader_of(probe, f"{ns}/joint_states",
                                                   "controller"), START_S), \
            "the controller does not read joint_states while it builds its law"

        def past_grace() -> bool:
            waited = re.findall(r"waiting ([\d.]+) s for the actuator's initial state",
                                plant.output())
            return bool(waited) and float(waited[-1]) >= GRACE_S

        assert plant.out.wait_for(past_grace, START_S), plant.output()
        release.touch()
        assert plant.out.wait_for(lambda: "]: timing: {" in plant.output(), START_S), \
            plant.output()
        log = plant.output()
        timing = json.loads(re.search(r"\]: timing: (\{.*\})", log).group(1))
        steps = round(params["experiment.duration"] * 1000) + 1  # fig3: 1 kHz
        assert timing == {"steps": steps, "late_steps": 0, "ignored_answers": 0}, log
        assert "starting without" not in log, log
        assert plant.popen.wait(timeout=START_S) == 0, log
        # one v per state (the controller's gate waited for this probe's reader of v too)
        assert probe.spin_until(lambda: len(vs) >= steps, START_S)
        assert len(vs) == steps
    finally:
        for proc in procs:
            proc.stop()
        probe.close()


def test_ctrl_c_while_the_controller_builds_its_law_is_answered_at_once(tmp_path):
    """The build cannot be cut short (an exception raised into numba's compiler breaks
    it), so the node says at once that it stops once started, then exits 0."""
    import signal

    ns = unique_ns("slowc")
    release = tmp_path / "release"
    script = tmp_path / "slow_controller.py"
    script.write_text(_SLOW_CONTROLLER)
    controller = NodeProcess("controller", tmp_path, ns=ns, argv=[
        PY, str(script), str(release), "--ros-args", "-r", f"__ns:={ns}", "--params-file",
        str(lockstep_config(tmp_path))])
    try:
        assert controller.wait_for_output("the build waits for the release", START_S), \
            controller.output()
        controller.popen.send_signal(signal.SIGINT)
        assert controller.wait_for_output("controller: stopping as soon as it has started",
                                          START_S), controller.output()
        assert controller.running  # still building
        release.touch()
        assert controller.popen.wait(timeout=START_S) == 0, controller.output()
        assert "Traceback" not in controller.output()
    finally:
        controller.stop()
