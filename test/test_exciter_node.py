"""The exciter node's end: it waits for its readers' acknowledgements without blocking.

Its reader here is a process named ``actuator`` that stops itself (SIGSTOP) at the first
sample it receives, so the rest of the sequence is never acknowledged: the exciter waits
up to ``ACK_TIMEOUT_S`` for it, and a Ctrl-C meanwhile ends it at once, saying what may
be lost.
"""

from __future__ import annotations

import signal
import subprocess
import textwrap

import pytest
from ros_helpers import (
    PY,
    START_S,
    NodeProcess,
    ProcessOutput,
    end_process,
    ros_env,
    unique_ns,
)

pytestmark = pytest.mark.ros

_STOPPING_READER = textwrap.dedent('''
    import os, signal, sys
    import rclpy
    from std_msgs.msg import Float64
    from hyst_vsc_ros import topics
    from hyst_vsc_ros.nodes.qos import control_qos
    rclpy.init()
    node = rclpy.create_node("actuator", namespace=sys.argv[1])
    def first(msg):
        print("got the first v; stopping", flush=True)
        os.kill(os.getpid(), signal.SIGSTOP)
    node.create_subscription(Float64, topics.V, first, control_qos())
    print("reading v", flush=True)
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
''')


def test_ctrl_c_ends_the_wait_for_acknowledgements_at_once(tmp_path):
    ns = unique_ns("exc")
    reader = subprocess.Popen([PY, "-c", _STOPPING_READER, ns], env=ros_env(),
                              stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, start_new_session=True)
    reader_out = ProcessOutput(reader, reader.stdout, tmp_path / "reader.log")
    exciter = None
    try:
        assert reader_out.wait_for(lambda: "reading v" in reader_out.text(), START_S), \
            reader_out.text()
        # 3 s of samples: the reader stops at the first, long before the last is out
        exciter = NodeProcess("exciter", tmp_path, ns=ns,
                              params={"excitation.duration": 3.0})
        assert exciter.wait_for_output("done: 3000 samples published", START_S), \
            exciter.output()
        assert "got the first v" in reader_out.text()
        # its reader is stopped: the wait for its acknowledgements lasts ACK_TIMEOUT_S,
        # and the node is still serving its executor meanwhile
        assert exciter.stop(signal.SIGINT, timeout=START_S) == 0, exciter.output()
        log = exciter.output()
        assert "stopped before every reader acknowledged the sequence" in log, log
        assert "not every reader of" not in log, log  # ended by Ctrl-C, not the timeout
    finally:
        if exciter is not None:
            exciter.stop()
        reader.send_signal(signal.SIGCONT)
        end_process(reader, 30.0, signal.SIGINT)


def test_on_sim_time_the_exciter_says_when_clock_stands_still_and_follows_it(tmp_path):
    """With ``use_sim_time`` the samples go out on ``/clock``: a node started before
    anything publishes it says so (its start does not wait on that clock), then follows
    the clock as it moves."""
    from ros_helpers import Probe
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64

    ns = unique_ns("exsim")
    probe = Probe(ns, name="actuator")
    vs = probe.subscribe(Float64, "v")
    clock = probe.publisher(Clock, "/clock")
    exciter = NodeProcess("exciter", tmp_path, ns=ns, params={
        "excitation.duration": 0.05, "use_sim_time": "true"})
    try:
        assert exciter.wait_for_output("connected after", START_S), exciter.output()
        assert exciter.wait_for_output("has not moved; the sequence goes out as it does",
                                       START_S), exciter.output()
        assert not vs
        tick = Clock()

        def moved() -> bool:  # 1 ms of /clock per try, until the sequence is out
            ns_now = tick.clock.sec * 1_000_000_000 + tick.clock.nanosec + 1_000_000
            tick.clock.sec, tick.clock.nanosec = divmod(ns_now, 1_000_000_000)
            clock.publish(tick)
            probe.spin_for(0.002)
            return "done: 50 samples published" in exciter.output()

        assert probe.spin_until(moved, START_S), exciter.output()
        # the probe takes what it was sent (and so acknowledges it) until the node is gone
        assert probe.spin_until(lambda: exciter.popen.poll() is not None, START_S)
        assert exciter.popen.returncode == 0, exciter.output()
        assert len(vs) == 50
    finally:
        exciter.stop()
        probe.close()
