"""End to end: ``hyst-vsc bringup config/fig3.yaml`` (three node processes) against offline.

An in-process probe records ``joint_states`` (KEEP_ALL) while bringup runs; the offline
reference is ``Run.from_file(fig3).simulate()``, built from the same file by the same
``experiment`` builders.

Time 0 is the plant's start instant, which it logs (``t0 = ... ns``, the stamp of x0).
The plant is told (``HYST_VSC_MIN_SUBSCRIBERS``) to start only once the probe, too, has
subscribed: without that, on this loaded machine the probe's participant matched the
plant's publisher 1-2.7 s after the start in about 1 run in 3 (a VOLATILE topic's first
samples go only to the readers matched by then).  Should it still miss the start, the
run is repeated (at most 3 attempts) and the comparison uses the times it received.
"""

from __future__ import annotations

import re
import signal
import subprocess
import time

import numpy as np
import pytest
from ros_helpers import DOMAIN_ID, FIG3, PY, ROOT, Probe, ros_env

from hyst_vsc_ros import experiment
from hyst_vsc_ros.core.simulate import simulate
from hyst_vsc_ros.offline import Run

pytestmark = pytest.mark.ros


def _bringup(args: list[str], extra_subscribers: int = 0, **kw) -> subprocess.Popen:
    env = ros_env()
    if extra_subscribers:  # controller + bringup's watcher + the test's probe(s)
        env["HYST_VSC_MIN_SUBSCRIBERS"] = str(2 + extra_subscribers)
    return subprocess.Popen([PY, "-m", "hyst_vsc_ros.cli", "bringup", *args,
                             "--domain-id", str(DOMAIN_ID)],
                            env=env, cwd=ROOT, stderr=subprocess.PIPE, text=True, **kw)


def _stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def _run_with_x_ref_change(tmp_path, t_change: float, x_ref: float, duration: float):
    """One bringup run: (t, x1, t_set, stderr); t from the plant's logged start t0."""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from sensor_msgs.msg import JointState

    proc = _bringup([str(FIG3), "--duration", str(duration), "--log-dir", str(tmp_path)],
                    extra_subscribers=1)  # the plant starts once this probe subscribes
    probe = Probe("/", name="e2e_probe", fresh=True)
    try:
        js = probe.subscribe(JointState, "joint_states")
        client = AsyncParameterClient(probe.node, "/controller")
        t0 = None
        t_set = None
        while proc.poll() is None:
            probe.spin_for(0.02)
            if t0 is None:
                m = re.search(r"simulation starts at t0 = (\d+) ns",
                              (tmp_path / "plant.log").read_text()
                              if (tmp_path / "plant.log").exists() else "")
                t0 = int(m.group(1)) * 1e-9 if m else None
            if (t_set is None and t0 is not None and js and client.services_are_ready()
                    and _stamp(js[-1][1]) - t0 >= t_change):
                res = probe.call(client.set_parameters([Parameter("x_ref", value=x_ref)]))
                assert res.results[0].successful, res.results[0].reason
                t_set = probe.node.get_clock().now().nanoseconds * 1e-9 - t0
        probe.spin_for(0.3)
        err = proc.stderr.read()
        assert proc.returncode == 0, err
        assert t0 is not None and js, err
        t = np.array([_stamp(m) for _, m in js]) - t0
        return t, np.array([m.position[0] for _, m in js]), t_set, err
    finally:
        probe.close()


def _offline_with_change(t_change: float, x_ref: float, duration: float):
    """The same run offline: x_ref changed at t_change via experiment.update_law."""
    run = Run.from_file(FIG3)
    objs = run.build()
    T, dt = run.control_period, run.dt
    a = simulate(objs["plant"], objs["actuator"], objs["law"], objs["x0"], t_change,
                 control_period=T, dt=dt)
    p2 = dict(run.params["controller"], x_ref=x_ref)
    law2 = experiment.update_law(objs["law"], p2)
    b = simulate(objs["plant"], objs["actuator"], law2, a.x[-1], duration - t_change,
                 control_period=T, dt=dt, reset_controller=False)
    return a, b


def test_three_processes_stabilise_like_the_offline_simulation(tmp_path):
    """fig3.yaml through bringup vs offline, then a live x_ref change.

    Measured on this 2-core machine (shared with other test runs, events executor).
    With the start gate (5 runs, load ~2.5): |x1_ros - x1_offline| at t = 1 s 8e-6 ..
    4e-5, at t = 2 s and 3 s <= 3e-6, largest difference in the transient (t ~ 0.1 s,
    the ~2-3 ms loop delay the offline loop does not have) 0.011 .. 0.034 rad; after the
    live change x_ref: 0 -> 0.2 at t ~ 3 s both settle at x1 = 0.20152, final difference
    <= 1.2e-8.  Worst seen in 20 earlier runs (heavier load, before the gate): 1.3e-3 at
    t = 1 s, 2.4e-3 at t = 2, 3 s (runs with stale holds settled at 6.9e-4 instead of
    the offline equilibrium 3.07e-3), 0.215 rad in the transient.
    Asserted (about twice the worst seen): 5e-3 at t = 1, 2, 3 s and at the end, 0.3 rad
    over the transient.
    """
    t_change, x_ref, duration = 3.0, 0.2, 6.0

    def score(run):  # complete: the probe saw it from x0 and could set x_ref in time
        return (run[2] is None, run[0][0])

    best = None
    for attempt in range(3):
        log_dir = tmp_path / f"attempt{attempt}"
        log_dir.mkdir()
        got = _run_with_x_ref_change(log_dir, t_change, x_ref, duration)
        if best is None or score(got) < score(best):
            best = got
        if best[2] is not None and best[0][0] < 0.5:
            break
    t, x1, t_set, err = best
    assert t[0] < 3.0, f"the probe missed the first {t[0]:.2f} s in every attempt"
    assert "loop closed" in err and "stopped cleanly" in err
    assert t_set is not None and t_change <= t_set < t_change + 1.0, t_set
    ref = Run.from_file(FIG3).simulate(duration=t_change)
    assert t[-1] > duration - 0.5
    if abs(t[0]) < 1e-6:
        assert x1[0] == 1.0  # x0, stamped t0
    for tq in (1.0, 2.0, 3.0):
        if tq < t[0]:
            continue
        k = int(np.searchsorted(t, tq))
        assert abs(x1[k] - ref.x[round(tq / ref.control_period), 0]) < 5e-3, tq
    before = t < t_change
    x1_off = np.interp(t[before], ref.t, ref.x[:, 0])
    assert np.max(np.abs(x1[before] - x1_off)) < 0.3
    assert abs(x1[before][-1]) < 0.01  # stabilised at x_ref = 0 (boundary layer)
    # the live change: the ROS run follows the new set point like the offline one
    _, b = _offline_with_change(t_set, x_ref, duration)
    assert abs(x1[-1] - x_ref) < 0.01
    assert abs(x1[-1] - b.x[-1, 0]) < 5e-3
    k_set = int(np.searchsorted(t, t_set))
    assert abs(x1[k_set] - x1[before][-1]) < 0.01  # no jump before the change acts
    k_half = int(np.searchsorted(t, t_set + 0.5))
    assert x1[k_half] > 0.15  # it moved within 0.5 s (1/λ = 0.14 s)


def test_bringup_reports_a_crashed_node_and_stops_the_others(tmp_path):
    proc = _bringup([str(FIG3), "--duration", "0", "--log-dir", str(tmp_path),
                     "--grace", "3"])
    lines: list[str] = []
    pids: dict[str, int] = {}
    end = time.monotonic() + 60
    while time.monotonic() < end:
        line = proc.stderr.readline()
        if not line:
            break
        lines.append(line)
        if m := re.search(r"started (\w+) \(pid (\d+)\)", line):
            pids[m.group(1)] = int(m.group(2))
        if "loop closed" in line:
            break
    assert "loop closed" in "".join(lines), "".join(lines)
    import os

    os.kill(pids["actuator"], signal.SIGKILL)
    rc = proc.wait(timeout=30)
    err = "".join(lines) + proc.stderr.read()
    assert rc == 1, err
    assert "actuator exited with code -9" in err, err
    assert "plant: stopped cleanly" in err and "controller: stopped cleanly" in err, err
    for name, pid in pids.items():
        assert not os.path.exists(f"/proc/{pid}") or _zombie(pid), name


def _zombie(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


def test_bringup_records_and_stops_on_sigint_in_order(tmp_path):
    out = tmp_path / "bag"
    proc = _bringup([str(FIG3), "--duration", "0", "--record", str(out),
                     "--log-dir", str(tmp_path / "logs")])
    lines: list[str] = []
    end = time.monotonic() + 60
    while time.monotonic() < end:
        line = proc.stderr.readline()
        if not line:
            break
        lines.append(line)
        if "t = 1 s" in line:
            break
    proc.send_signal(signal.SIGINT)
    rc = proc.wait(timeout=60)
    err = "".join(lines) + proc.stderr.read()
    assert rc == 0, err
    started = re.findall(r"started (\w+)", err)
    stopped = re.findall(r"(\w+): stopped cleanly", err)
    assert started == ["recorder", "plant", "actuator", "controller"], err
    assert stopped == ["controller", "actuator", "plant", "recorder"], err
    assert (out / "metadata.yaml").exists(), sorted(p.name for p in tmp_path.rglob("*"))


def test_bringup_rejects_an_invalid_file_before_starting_anything(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(FIG3.read_text().replace("m_l: 8.0", "m_l: 0.5"))
    proc = _bringup([str(bad)])
    rc = proc.wait(timeout=30)
    err = proc.stderr.read()
    assert rc == 2, err
    assert "error:" in err and "started" not in err, err
