"""End to end: ``hyst-vsc bringup`` (three node processes + recorder) against offline.

In sim mode (lockstep on the plant's ``/clock``) a recorded run is the offline run of
the same file, bit for bit: every joint state (by stamp), every v and u -- here while
another process keeps a core busy, and with a live ``x_ref`` change that the
controller logs with the step it took effect at, and that ``resim --controller``
reproduces.  Nothing waits with a fixed sleep: every wait is on a condition with a
deadline.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import threading
import time

import numpy as np
import pytest
from ros_helpers import (
    CONFIG,
    DOMAIN_ID,
    FIG3,
    PY,
    ROOT,
    Probe,
    end_process,
    lockstep_config,
    recorded_run,
    ros_env,
    stderr_at_exit,
)

from hyst_vsc_ros import experiment
from hyst_vsc_ros.core.control_step import DIAG_FIELDS, ControlStep
from hyst_vsc_ros.core.plants import make_zoh
from hyst_vsc_ros.io.bag import open_bag
from hyst_vsc_ros.offline import Run
from hyst_vsc_ros.studies.resim import resim_controller

pytestmark = pytest.mark.ros


@pytest.fixture
def busy_core():
    """Another process that keeps one core busy for the whole test."""
    hog = subprocess.Popen([PY, "-c", "while True: pass"])
    yield hog
    hog.kill()
    hog.wait()


_STARTED: list[subprocess.Popen] = []


@pytest.fixture(autouse=True)
def _stop_bringups():
    """A bringup a failed test leaves running is stopped as a user would (SIGINT: it
    stops its nodes in order), else killed."""
    yield
    while _STARTED:
        proc = _STARTED.pop()
        end_process(proc, 30.0, signal.SIGINT)


def _bringup(args: list[str], **kw) -> subprocess.Popen:
    proc = subprocess.Popen([PY, "-m", "hyst_vsc_ros.cli", "bringup", *args,
                             "--domain-id", str(DOMAIN_ID)],
                            env=ros_env(), cwd=ROOT, stderr=subprocess.PIPE, text=True, **kw)
    _STARTED.append(proc)
    return proc


def _read_until(proc: subprocess.Popen, pattern: str, timeout: float = 90.0
                ) -> tuple[list[str], re.Match | None]:
    """stderr lines of bringup up to the first matching ``pattern`` (or its end).

    A read waits for the next line: a bringup that says nothing more would hold it for
    ever.  So at the deadline bringup is interrupted (SIGINT, as a user would; SIGKILL 30 s
    later), which ends its output and the read."""
    def interrupt(sig: int) -> None:
        if proc.poll() is None:
            proc.send_signal(sig)

    watchdogs = [threading.Timer(timeout, interrupt, [signal.SIGINT]),
                 threading.Timer(timeout + 30.0, interrupt, [signal.SIGKILL])]
    for watchdog in watchdogs:
        watchdog.start()
    lines: list[str] = []
    try:
        for line in iter(proc.stderr.readline, ""):
            lines.append(line)
            if m := re.search(pattern, line):
                return lines, m
        return lines, None
    finally:
        for watchdog in watchdogs:
            watchdog.cancel()


def _offline_with_change(j: int, x_ref: float, steps: int):
    """The closed loop of the file offline, with x_ref changed before step j.

    Written out here from the core pieces (ZOH RK4 of the true plant, the true
    actuator, the control step); its first j steps are checked against
    ``Run.simulate`` too.
    """
    run = Run.from_file(FIG3)
    objs = run.build()
    actuator = objs["actuator"]
    step = ControlStep(objs["law"], float(actuator.state[0]))
    advance = make_zoh(objs["plant"], run.control_period, run.dt)
    x = tuple(float(a) for a in objs["x0"])
    xs, vs, us = [], [], []
    for k in range(steps):
        if k == j:
            step.retune(experiment.make_law({**run.params["controller"], "x_ref": x_ref}))
        v = step.update(np.array(x)).v
        u = actuator.step(v)
        xs.append(x)
        vs.append(v)
        us.append(u)
        x = advance(x, u)
    return np.array(xs), np.array(vs), np.array(us)


@pytest.mark.slow
@pytest.mark.parametrize("single_process", [False, True], ids=["processes", "one_process"])
def test_recorded_sim_run_equals_offline_bit_for_bit_with_a_live_change(tmp_path, busy_core,
                                                                        single_process):
    """Three node processes and a recorder, or all of them in one process
    (``--single-process``): the same run, the offline one.

    The run is open-ended and stopped by Ctrl-C one simulated second after the change:
    a fixed duration at ``real_time_factor 0`` could end before the probe's parameter
    client is ready (one process runs 2 s in under a second)."""
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock

    t_change, t_after, x_ref = 1.0, 1.0, 0.2
    bag = tmp_path / "bag"
    proc = _bringup([str(lockstep_config(tmp_path)), "--duration", "0",
                     "--real-time-factor", "0",
                     "--record", str(bag), "--log-dir", str(tmp_path / "logs")]
                    + (["--single-process"] if single_process else []))
    logs = tmp_path / "logs"
    plant_log = logs / ("sim_container.log" if single_process else "plant.log")
    controller_log = logs / ("sim_container.log" if single_process else "controller.log")
    probe = Probe("/", name="e2e_probe", fresh=True)
    try:
        clock = probe.subscribe(Clock, "/clock")
        log = controller_log
        # a client whose replies are known to reach the probe (Probe.param_client)
        client = probe.param_client("controller",
                                    lambda: log.read_text() if log.exists() else "")
        future, t_stop = None, None
        deadline = time.monotonic() + 120
        while proc.poll() is None and time.monotonic() < deadline:
            probe.spin_for(0.01)
            t = clock[-1][1].clock.sec + clock[-1][1].clock.nanosec * 1e-9 if clock else 0.0
            if future is None and t >= t_change:
                future = client.set_parameters([Parameter("x_ref", value=x_ref)])
            if t_stop is None and future is not None and future.done():
                t_stop = t + t_after
            if t_stop is not None and t >= t_stop:
                proc.send_signal(signal.SIGINT)
                break
        assert future is not None, "the set point was never changed"
        assert t_stop is not None, "the change was never answered"
        result = probe.call(future)
        assert result.results[0].successful, result.results[0].reason
    finally:
        probe.close()
    err = stderr_at_exit(proc, 60)
    assert proc.returncode == 0, err
    if single_process:
        assert re.findall(r"started (\w+)", err) == ["sim_container"], err
    assert '"late_steps": 0' in plant_log.read_text(), err
    m = re.search(r"retuned at step (\d+) \(the next control step\): x_ref=0\.2",
                  controller_log.read_text())
    assert m, controller_log.read_text()
    j = int(m.group(1))
    assert j >= 1000  # set after t = 1 s

    reader = open_bag(bag)
    states, v, u = recorded_run(bag)
    diag = np.array([i.message.data for i in reader.messages(["/controller/diagnostics"])])
    steps = min(len(states), len(v), len(u))  # the steps recorded whole before Ctrl-C
    assert steps > j + 500, (steps, j)  # Ctrl-C came a simulated second after the change
    x_off, v_off, u_off = _offline_with_change(j, x_ref, steps)
    before = Run.from_file(FIG3).simulate(duration=(j - 1) * 1e-3)
    assert np.array_equal(before.x, x_off[:j]) and np.array_equal(before.v, v_off[:j])
    ros_x = np.array([states[k * 1_000_000] for k in range(steps)])  # every stamp t_k
    assert np.array_equal(ros_x, x_off)  # bit for bit, x1 and x2
    assert np.array_equal(v[:steps], v_off) and np.array_equal(u[:steps], u_off)
    retunes = diag[:, DIAG_FIELDS.index("retunes")]
    assert int(np.argmax(retunes >= 1)) == j  # the row of step j is the first to count it
    assert x_off[-1, 0] > 0.1  # the change took the loop towards the new set point
    # re-simulating the log reproduces every command, the change included
    again = resim_controller(bag)
    assert again["comparisons"]["v"]["differing_steps"] == 0, again["comparisons"]


def test_bringup_reports_a_crashed_node_and_stops_the_others(tmp_path):
    # --grace: how long bringup waits for a node to exit after SIGINT before SIGTERM.  A
    # node spends ~0.25 s of CPU between SIGINT and its exit, most of it in the
    # interpreter's and numba's teardown: over 2 s of wall time at load 14 on two cores,
    # more than the 3 s this test gave at load 19.  A deadline, not a wait: each node is
    # reaped as soon as it exits.
    proc = _bringup([str(FIG3), "--duration", "0", "--log-dir", str(tmp_path),
                     "--grace", "30"])
    lines, m = _read_until(proc, r"loop closed")
    assert m, "".join(lines)
    pids = {a: int(b) for a, b in re.findall(r"started (\w+) \(pid (\d+)\)", "".join(lines))}
    os.kill(pids["actuator"], signal.SIGKILL)
    rc = proc.wait(timeout=60)
    err = "".join(lines) + proc.stderr.read()
    assert rc == 1, err
    assert "actuator stopped with exit code -9" in err, err
    assert "plant: stopped cleanly" in err and "controller: stopped cleanly" in err, err
    for name, pid in pids.items():
        assert not os.path.exists(f"/proc/{pid}") or _zombie(pid), name


def _zombie(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


def test_a_diverging_plant_stops_with_exit_code_2_and_bringup_says_why(tmp_path):
    """An unstable plant (k = -1e4, no feedback): the plant stops with one line, bringup
    names it; the offline run diverges at the same step."""
    bad = tmp_path / "diverge.yaml"
    text = (CONFIG / "mass_spring_damper.yaml").read_text()
    for old, new in (("      k: 4.0\n", "      k: -10000.0\n"), ("law: theorem", "law: pd"),
                     ("kp: 40.0", "kp: 0.0"), ("kd: 10.0", "kd: 0.0")):
        assert old in text
        text = text.replace(old, new)
    bad.write_text(text)
    offline = Run.from_file(bad).simulate(duration=1.0)
    assert offline.diverged
    proc = _bringup([str(bad), "--duration", "1", "--real-time-factor", "0",
                     "--log-dir", str(tmp_path / "logs")])
    rc = proc.wait(timeout=120)
    err = proc.stderr.read()
    assert rc == 2, err
    m = re.search(r"plant stopped with exit code 2: stopping: the state diverged at "
                  r"t = ([0-9.]+) s", err)
    assert m, err
    assert round(float(m.group(1)) * 1000) == len(offline.t)  # the step offline stopped at
    assert "Traceback" not in (tmp_path / "logs" / "plant.log").read_text()


def test_bringup_records_and_stops_on_sigint_in_order(tmp_path):
    out = tmp_path / "bag"
    proc = _bringup([str(FIG3), "--duration", "0", "--record", str(out),
                     "--log-dir", str(tmp_path / "logs")])
    lines, m = _read_until(proc, r"t = [1-9]\d* s")  # a second of sim time has passed
    assert m, "".join(lines)
    proc.send_signal(signal.SIGINT)
    rc = proc.wait(timeout=60)
    err = "".join(lines) + proc.stderr.read()
    assert rc == 0, err
    started = re.findall(r"started (\w+)", err)
    stopped = re.findall(r"(\w+): stopped cleanly", err)
    assert started == ["recorder", "plant", "actuator", "controller"], err
    assert stopped == ["controller", "actuator", "plant", "recorder"], err
    assert (out / "metadata.yaml").exists(), sorted(p.name for p in tmp_path.rglob("*"))
    first = next(open_bag(out).messages(["/joint_states"])).message
    assert (first.position[0], first.velocity[0]) == (1.0, 0.0)  # the log begins at x0


def test_bringup_rejects_an_invalid_file_before_starting_anything(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(FIG3.read_text().replace("m_l: 8.0", "m_l: 0.5"))
    proc = _bringup([str(bad)])
    rc = proc.wait(timeout=30)
    err = proc.stderr.read()
    assert rc == 2, err
    assert "error:" in err and "started" not in err, err


def test_sim_mode_needs_equal_rates(tmp_path):
    bad = tmp_path / "rates.yaml"
    bad.write_text(FIG3.read_text().replace("control_rate_hz: 1000.0", "control_rate_hz: 500.0"))
    proc = _bringup([str(bad)])
    assert proc.wait(timeout=30) == 2
    assert "control_rate_hz = 500 must be the same" in proc.stderr.read()


def test_single_process_records_and_stops_on_sigint(tmp_path):
    """``--single-process``: one process; on SIGINT the loop's nodes go, the recorder
    writes what is queued and closes a bag that begins at x0 and says how the run ended."""
    from hyst_vsc_ros.nodes.recorder_node import RUN_END_RECORD

    out = tmp_path / "bag"
    proc = _bringup([str(FIG3), "--duration", "0", "--record", str(out), "--single-process",
                     "--log-dir", str(tmp_path / "logs")])
    lines, m = _read_until(proc, r"t = [1-9]\d* s")
    assert m, "".join(lines)
    proc.send_signal(signal.SIGINT)
    rc = proc.wait(timeout=60)
    err = "".join(lines) + proc.stderr.read()
    assert rc == 0, err
    assert re.findall(r"started (\w+)", err) == ["sim_container"], err
    assert "sim_container: stopped cleanly" in err, err
    log = (tmp_path / "logs" / "sim_container.log").read_text()
    assert re.search(r"recorder: wrote \d+ messages", log), log
    reader = open_bag(out)
    first = next(reader.messages(["/joint_states"])).message
    assert (first.position[0], first.velocity[0]) == (1.0, 0.0)  # the log begins at x0
    assert reader.metadata()[RUN_END_RECORD]["reason"] == "interrupted"
    states = sum(1 for _ in reader.messages(["/joint_states"]))
    rows = sum(1 for _ in reader.messages(["/actuator/state"]))
    assert states >= 1000 and rows in (states, states + 1)  # + the initial announcement


def test_single_process_runs_wall_mode_for_its_duration(tmp_path):
    """``--single-process --clock wall``: one process, the wall-clock loop for the given
    seconds, then bringup stops it (exit code 0) and the plant's timing line is logged."""
    proc = _bringup([str(FIG3), "--single-process", "--clock", "wall", "--duration", "1",
                     "--log-dir", str(tmp_path / "logs")])
    rc = proc.wait(timeout=120)
    err = proc.stderr.read()
    assert rc == 0, err
    assert re.findall(r"started (\w+)", err) == ["sim_container"], err
    assert "t = 1.0 s: duration reached" in err and "sim_container: stopped cleanly" in err
    log = (tmp_path / "logs" / "sim_container.log").read_text()
    assert re.search(r'\[plant\]: timing: \{"steps": [1-9]', log), log


@pytest.mark.parametrize("before, after, why", [
    (["--overwrite"], [], "--overwrite needs --record OUT_DIR"),
    (["stray"], [], "unexpected argument 'stray'"),
    ([], ["-p", "lamda:=7.0"], "lamda"),
])
def test_sim_container_refuses_a_bad_command_line_with_one_line(before, after, why, tmp_path):
    done = subprocess.run([PY, "-m", "hyst_vsc_ros.nodes.sim_container", *before,
                           "--ros-args", "--params-file", str(FIG3), *after],
                          env=ros_env(), cwd=tmp_path, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2, done.stderr
    assert why in done.stderr and "Traceback" not in done.stderr, done.stderr


def test_sim_container_refuses_an_existing_bag_and_keeps_it(tmp_path):
    out = tmp_path / "bag"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    done = subprocess.run([PY, "-m", "hyst_vsc_ros.nodes.sim_container", "--record", str(out),
                           "--ros-args", "--params-file", str(FIG3)], env=ros_env(),
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "already exists" in done.stderr, done.stderr
    assert (out / "keep.txt").read_text() == "mine"
