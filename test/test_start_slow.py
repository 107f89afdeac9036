"""A node that is in the graph but still starting (a cold numba cache compiles the
controller's law for seconds, ~15 s under load) is not taken for one that never comes.

The controller here builds its law only when the test lets it (its ``experiment.check``
waits on a FIFO that the test opens): a start as slow as the test wants, past the plant's grace of
``start_gate.GRACE_S``.  Its reader of ``joint_states`` exists while it builds, so the
plant, past its grace, still sends x0 to it, and the run is the lockstep one: no late
step, one v per state (docs/clock-modes.md, "Start").
"""

from __future__ import annotations

import json
import os
import re
import textwrap
import threading
from pathlib import Path

import pytest
from ros_helpers import PY, START_S, NodeProcess, Probe, lockstep_config, unique_ns

from hyst_vsc_ros.nodes.start_gate import GRACE_S

pytestmark = pytest.mark.ros

#: A controller whose first start-up check (the law's build) waits until the test opens
#: the FIFO ``release`` for writing (opening a FIFO to read blocks until then).
_SLOW_CONTROLLER = textwrap.dedent('''
    import sys
    from hyst_vsc_ros import experiment
    release = sys.argv.pop(1)
    check = experiment.check
    released = []
    def slow_check(p, kind):
        if kind == "controller" and not released:
            print("the build waits for the release", flush=True)
            open(release).close()
            released.append(True)
        return check(p, kind)
    experiment.check = slow_check
    from hyst_vsc_ros.nodes import controller_node
    sys.exit(controller_node.main())
''')


def _fifo(tmp_path: Path) -> Path:
    path = tmp_path / "release"
    os.mkfifo(path)
    return path


def _release(fifo: Path) -> None:
    """Let the controller's build go on: open ``fifo`` for writing, which returns once the
    controller has it open for reading (at most START_S s, else the test fails)."""
    opened = threading.Event()

    def write() -> None:
        with open(fifo, "w"):
            opened.set()

    threading.Thread(target=write, daemon=True).start()
    if not opened.wait(START_S):
        os.close(os.open(fifo, os.O_RDONLY | os.O_NONBLOCK))  # ends the writer's wait
        raise AssertionError("the controller never opened its release")


def _reader_of(probe: Probe, topic: str, node: str) -> bool:
    infos = probe.node.get_subscriptions_info_by_topic(topic)
    return any(i.node_name == node and i.node_namespace == probe.ns for i in infos)


def test_a_controller_still_building_its_law_gets_x0_past_the_plants_grace(tmp_path):
    ns = unique_ns("slow")
    cfg = lockstep_config(tmp_path)  # a lost x0 would hold the plant 60 s, then a late step
    params = {"experiment.duration": 0.05, "real_time_factor": 0.0}
    probe = Probe(ns)
    release = _fifo(tmp_path)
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
        _release(release)
        assert plant.out.wait_for(lambda: "]: timing: {" in plant.output(), START_S), \
            plant.output()
        log = plant.output()
        timing = json.loads(re.search(r"\]: timing: (\{.*\})", log).group(1))
        steps = round(params["experiment.duration"] * 1000) + 1  # fig3: 1 kHz
        assert timing == {"steps": steps, "late_steps": 0, "ignored_answers": 0}, log
        assert "starting without" not in log, log
        assert plant.popen.wait(timeout=START_S) == 0, log
        # one v per state is the plant's count above (every state answered, no late step,
        # no extra answer), not a reader of v here: the v writer is made after the build
        # and nothing waits for such a reader's side of the match, so its first v's can be
        # gone before it matches (one CI run under load got fewer than 51)
    finally:
        for proc in procs:
            proc.stop()
        probe.close()


def test_ctrl_c_while_the_controller_builds_its_law_is_answered_at_once(tmp_path):
    """The build cannot be cut short (an exception raised into numba's compiler breaks
    it), so the node says at once that it stops once started, then exits 0."""
    import signal

    ns = unique_ns("slowc")
    release = _fifo(tmp_path)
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
        _release(release)
        assert controller.popen.wait(timeout=START_S) == 0, controller.output()
        assert "Traceback" not in controller.output()
    finally:
        controller.stop()
