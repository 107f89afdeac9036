"""``sim_container`` with ``clock: wall``: the three nodes in one process on the wall clock.

What a process per node does in wall mode holds in one process too: the loop closes and
runs on the wall clock, Ctrl-C ends it with exit code 0, ``rt_priority`` puts the
executor's thread under SCHED_FIFO, a u that never comes leaves the plant on the held
one, a state that is too old is held by the controller's timer, and a bad value is
refused with one line and exit code 2.  Figures of its timing are in
docs/benchmarks.md, never asserted here; every wait is on a condition with a deadline.
"""

from __future__ import annotations

import itertools
import math
import os
import subprocess
import sys
import time

import pytest
from ros_helpers import FIG3, PY, DiagRows, NodeProcess, Probe, ros_env, unique_ns

pytestmark = pytest.mark.ros

_TRY_FIFO = ("import os\ntry:\n    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))\n"
             "    print('yes')\nexcept OSError:\n    print('no')\n")


def _container(tmp_path, ns: str, params: dict[str, object],
               extra: tuple[str, ...] = ()) -> NodeProcess:
    ros = ["--ros-args", "-r", f"__ns:={ns}", "--params-file", str(FIG3), "-p", "clock:=wall"]
    for name, value in params.items():
        ros += ["-p", f"{name}:={value}"]
    return NodeProcess("sim_container", tmp_path, ns=ns,
                       argv=[PY, "-m", "hyst_vsc_ros.nodes.sim_container", *ros, *extra])


@pytest.fixture
def probe():
    ns = unique_ns("wall1p")
    p = Probe(ns, fresh=True)
    yield p
    p.close()


def test_the_wall_loop_in_one_process_runs_and_stops_on_ctrl_c(tmp_path, probe):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    allowed = subprocess.run([sys.executable, "-c", _TRY_FIFO], capture_output=True,
                             text=True, check=True).stdout.strip() == "yes"
    states = probe.subscribe(JointState, "joint_states")
    us = probe.subscribe(Float64, "u")
    proc = _container(tmp_path, probe.ns, {"experiment.duration": 0.0, "rt_priority": 7})
    try:
        assert probe.spin_until(lambda: len(states) > 300 and len(us) > 100, 90.0), \
            proc.output()
        if allowed:
            assert "SCHED_FIFO priority 7 for the executor's thread" in proc.output()
            assert os.sched_getscheduler(proc.popen.pid) == os.SCHED_FIFO
        else:
            assert "running with the normal scheduler" in proc.output()
        # the states follow the wall clock: stamps rise with the ticks (node clock, ns)
        stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in states]
        assert all(b > a for a, b in itertools.pairwise(stamps))
        span_s = (stamps[-1] - stamps[0]) * 1e-9
        assert span_s > 0.2 and all(math.isfinite(m.position[0]) for _, m in states)
    finally:
        code = proc.stop(timeout=30)
    out = proc.output()
    assert code == 0, out
    assert '"missed_periods"' in out and "Traceback" not in out, out  # the timing line


def test_without_a_u_the_plant_holds_the_actuators_initial_one(tmp_path, probe):
    """The actuator's u never reaches the plant (remapped away: as if the actuator were
    gone once it announced its state): the plant applies the held u0 all along."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    states = probe.subscribe(JointState, "joint_states")
    rows = probe.subscribe(Float64MultiArray, "actuator/state")
    t_start = time.time()
    proc = _container(tmp_path, probe.ns, {"experiment.duration": 0.0},
                      ("-r", "actuator:u:=u_nowhere"))
    try:
        assert probe.spin_until(lambda: len(states) > 300 and len(rows) > 100, 90.0), \
            proc.output()
    finally:
        assert proc.stop(timeout=30) == 0, proc.output()
    t_end = time.time()
    u0 = rows[0][1].data[1]  # the announcement (t_state NaN) carries the initial u
    assert math.isnan(rows[0][1].data[4])
    # a row's t_state is the node clock, the system clock without use_sim_time (as the
    # states' stamps): within the test's wall-clock span, in order
    t_rows = [r.data[4] for _, r in rows[1:]]
    assert all(t_start < t < t_end for t in t_rows)
    assert all(b >= a for a, b in itertools.pairwise(t_rows))
    first_stamp = states[0][1].header.stamp
    assert t_rows[-1] > first_stamp.sec + first_stamp.nanosec * 1e-9
    assert {m.effort[0] for _, m in states} == {u0}  # held: the plant applied only u0
    assert len({r.data[1] for _, r in rows}) > 1  # while the actuator's u moved


def test_the_controllers_timer_holds_v_on_a_stale_state_in_one_process(tmp_path, probe):
    """A plant at 50 Hz and the controller's timer at 1 kHz with a 5 ms stale limit:
    between two states the rows go stale and v is held at the last command.  (At 10 Hz
    the law, tuned for 1 kHz, drove the loop to diverge within about a second when the
    timing jittered: the plant stopped with exit code 2, sometimes before the probe had
    matched the diagnostics.)"""
    from std_msgs.msg import Float64MultiArray

    from hyst_vsc_ros.core.control_step import STATUS_CODES

    diag = probe.subscribe(Float64MultiArray, "controller/diagnostics")
    rows = DiagRows(diag)
    proc = _container(tmp_path, probe.ns, {"experiment.duration": 0.0, "plant_rate_hz": 50.0,
                                           "control_trigger": "timer",
                                           "control_rate_hz": 1000.0, "stale_periods": 5})
    ok, stale = STATUS_CODES["ok"], STATUS_CODES["stale"]

    def seen() -> bool:
        r = rows()
        return (sum(1 for a in r if a["status"] == ok) > 20
                and any(a["status"] == ok and b["status"] == stale
                        for a, b in itertools.pairwise(r)))

    try:  # a container that stopped (exit code 2: a diverged state) fails at once
        probe.spin_until(lambda: seen() or proc.popen.poll() is not None, 90.0)
        assert seen(), proc.output()
    finally:
        assert proc.stop(timeout=30) == 0, proc.output()
    r = rows()
    held = 0
    for i in range(1, len(r)):
        if r[i]["status"] == stale and r[i - 1]["status"] in (ok, stale):
            assert r[i]["v"] == r[i - 1]["v"] and r[i]["stale"] == 1  # v held
            held += 1
    assert held > 0
    assert "state is stale" in proc.output()


@pytest.mark.parametrize("params, why", [
    ({"rt_priority": 100}, "rt_priority"),
    ({"plant_rate_hz": -5.0}, "plant_rate_hz"),
    ({"clock": "sundial"}, "clock"),
])
def test_a_bad_value_is_refused_with_one_line_and_exit_2(tmp_path, params, why):
    ros = ["--ros-args", "--params-file", str(FIG3), "-p", "clock:=wall"]
    for name, value in params.items():
        ros += ["-p", f"{name}:={value}"]
    done = subprocess.run([PY, "-m", "hyst_vsc_ros.nodes.sim_container", *ros],
                          env=ros_env(), cwd=tmp_path, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2, done.stderr
    errors = [line for line in done.stderr.splitlines() if "ERROR" in line or "error:" in line]
    assert len(errors) == 1 and why in errors[0], done.stderr
    assert "Traceback" not in done.stderr, done.stderr
