"""One system per graph, seen from ``hyst-vsc bringup``: two bring-ups on one domain,
a free domain of its own, bad ``--record`` / ``--duration`` before anything starts, and
the run-end record of the log."""

from __future__ import annotations

import contextlib
import json
import re
import signal
import subprocess
import time

import numpy as np
import pytest
from ros_helpers import FIG3, PY, lockstep_config, recorded_run, ros_env

from hyst_vsc_ros.offline import Run


@contextlib.contextmanager
def watched(monkeypatch, sim: bool, node_name: str):
    """A bring-up's watcher on a domain of its own (nothing else publishes there) and a
    node of the test, ``node_name``, in its context with an executor: (watcher, node,
    executor); all of it closed after."""
    from rclpy.executors import SingleThreadedExecutor

    from hyst_vsc_ros.commands.bringup import _Watcher
    from hyst_vsc_ros.commands.domain import claim_free_domain

    claimed = claim_free_domain()
    assert claimed is not None
    domain, sock = claimed
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    watcher = _Watcher(sim=sim)
    node = watcher.node.__class__(node_name, context=watcher.context)
    executor = SingleThreadedExecutor(context=watcher.context)
    executor.add_node(node)
    try:
        yield watcher, node, executor
    finally:
        executor.shutdown()
        node.destroy_node()
        watcher.close()
        sock.close()

pytestmark = pytest.mark.ros

DURATION = 0.5


def _bringup(args: list[str], env: dict[str, str] | None = None) -> subprocess.Popen:
    return subprocess.Popen([PY, "-m", "hyst_vsc_ros.cli", "bringup", *args],
                            env=env or ros_env(), stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _finish(proc: subprocess.Popen, timeout: float = 180.0) -> tuple[int, str]:
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
        raise AssertionError(f"bringup did not end: {err}") from None
    return proc.returncode, err


def _equals_offline(bag, config, duration: float | None) -> None:
    """The log's states, v and u are the offline run's, bit for bit (``duration`` None:
    as long as the log, an open-ended run stopped by a signal)."""
    states, v, u = recorded_run(bag)
    open_ended = duration is None
    if duration is None:
        duration = (len(states) - 1) * 1e-3
        assert len(states) > 10
    off = Run.from_file(config).simulate(duration=duration)
    steps = len(off.t)
    assert sorted(states) == [k * 1_000_000 for k in range(steps)]  # one state per step
    assert np.array_equal(np.array([states[k * 1_000_000] for k in range(steps)]), off.x)
    # a run stopped by a signal may end before the answer to its last state
    n = steps if duration is not None and not open_ended else min(len(v), len(u), steps)
    assert n >= steps - 1
    assert np.array_equal(v[:n], off.v[:n]) and np.array_equal(u[:n], off.u[:n])


def _run_end(bag) -> dict[str, str]:
    from mcap.reader import make_reader

    mcap = next(bag.glob("*.mcap"))
    with open(mcap, "rb") as f:
        for record in make_reader(f).iter_metadata():
            if record.name == "hyst_vsc_ros.run_end":
                return dict(record.metadata)
    raise AssertionError(f"no hyst_vsc_ros.run_end record in {mcap}")


def test_two_bringups_on_one_domain_each_equal_offline_or_refuse_naming_the_other(tmp_path):
    """Started together on one ROS_DOMAIN_ID: each run either is the offline run bit for
    bit or stops (exit != 0) with a line naming the other system; a refusal leaves no
    run behind it that claims to be whole (its log says node_failed, or there is none)."""
    config = lockstep_config(tmp_path)
    bags = [tmp_path / "a", tmp_path / "b"]
    procs = [_bringup([str(config), "--duration", str(DURATION), "--real-time-factor", "0",
                       "--record", str(bag)]) for bag in bags]
    results = [_finish(p) for p in procs]
    for (rc, err), bag in zip(results, bags, strict=True):
        if rc == 0:
            _equals_offline(bag, config, DURATION)
            assert _run_end(bag)["reason"] == "completed"
        else:
            named = re.search(r"another system is on ROS_DOMAIN_ID=\d+: .+|a second (node "
                              r"named|system).+", err)
            assert named, err
            assert "Traceback" not in err
            if (bag / "metadata.yaml").exists() or list(bag.glob("*.mcap")):
                assert _run_end(bag)["reason"] != "completed", err


def test_the_watcher_remembers_a_publisher_of_a_run_topic_that_is_gone(monkeypatch):
    """A second system whose publisher of ``u`` ended before the other one appeared is
    still a second system: the watcher never saw both at once, and remembers the first
    (what let a bring-up that started next to a short run wait 60 s for a loop its
    nodes had half closed with the other run's nodes, then fail without naming it)."""
    from std_msgs.msg import Float64

    with watched(monkeypatch, True, "stranger_probe") as (watcher, node, executor):

        def wait_until(predicate) -> bool:
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline:
                if predicate():
                    return True
                watcher.spin(0.05)
                executor.spin_once(timeout_sec=0)
            return predicate()

        def publishers() -> int:
            return len(watcher.node.get_publishers_info_by_topic("/u"))

        first = node.create_publisher(Float64, "/u", 10)
        assert wait_until(lambda: publishers() == 1)
        assert watcher.second_system() == ""  # one publisher: the run's own
        # before a start, the same publisher is another system, named by its node
        assert watcher.other_system() == "node /stranger_probe (a publisher of /u)"
        node.destroy_publisher(first)
        assert wait_until(lambda: publishers() == 0)
        assert watcher.second_system() == ""  # gone, and still only one seen
        node.create_publisher(Float64, "/u", 10)
        assert wait_until(lambda: publishers() == 1)
        found = watcher.second_system()
        assert found == "2 publishers of /u since this run started: /stranger_probe (2 of them)"


def test_a_second_bringup_on_a_busy_domain_refuses_before_starting_anything(tmp_path):
    config = lockstep_config(tmp_path)
    first_bag, second_bag = tmp_path / "first", tmp_path / "second"
    first = _bringup([str(config), "--duration", "0", "--record", str(first_bag)])
    try:
        lines = []
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            line = first.stderr.readline()
            if not line:
                break
            lines.append(line)
            if "loop closed" in line:
                break
        assert any("loop closed" in line for line in lines), "".join(lines)
        # the window bounds how long discovery may take here (a loaded machine); the
        # refusal comes as soon as the other system is seen
        rc, err = _finish(_bringup([str(config), "--duration", "1.0", "--discovery-timeout",
                                    "30", "--record", str(second_bag)]), 90.0)
        assert rc == 2, err
        assert re.search(r"error: another system is on ROS_DOMAIN_ID=\d+: node /(plant|"
                         r"actuator|controller|recorder)", err), err
        assert "started" not in err and not second_bag.exists()  # nothing ran or was written
    finally:
        first.send_signal(signal.SIGINT)  # the open-ended run, stopped as a user would
        rc, rest = _finish(first)
    assert rc == 0, "".join(lines) + rest
    _equals_offline(first_bag, config, None)
    end = _run_end(first_bag)
    assert end["reason"] == "interrupted" and end["planned_duration_s"] == "0.0", end
    assert json.loads(end["degraded"]) == []  # an interrupted run is not judged


def test_without_ros_domain_id_bringup_claims_a_free_domain_and_says_which(tmp_path):
    env = ros_env()
    del env["ROS_DOMAIN_ID"]
    rc, err = _finish(_bringup([str(FIG3), "--duration", "0.2", "--real-time-factor", "0"],
                               env))
    assert rc == 0, err
    m = re.search(r"ROS_DOMAIN_ID=(\d+) \(free on this machine, picked because "
                  r"ROS_DOMAIN_ID is not set\)", err)
    assert m and 1 <= int(m.group(1)) <= 100, err


@pytest.mark.parametrize("make, args, expected", [
    (lambda p: p.write_text("x"), ["--record", "{out}"], "exists; pass --overwrite"),
    (lambda p: p.mkdir(), ["--record", "{out}"], "exists; pass --overwrite"),
    (lambda p: p.write_text("x"), ["--record", "{out}", "--overwrite"],
     "is not a bag directory"),
    (lambda p: (p.mkdir(), (p / "notes.txt").write_text("keep")), ["--record", "{out}",
                                                                    "--overwrite"],
     "holds more than a bag"),
    (None, ["--duration", "1e9"], "--duration must be in [0, 1e+06]"),
    (None, ["--duration", "-1"], "--duration must be in [0, 1e+06]"),
    (None, ["--real-time-factor", "5000"], "real_time_factor"),
])
def test_bad_bringup_input_is_refused_before_any_process_starts(make, args, expected,
                                                                 tmp_path):
    out = tmp_path / "out"
    if make is not None:
        make(out)
    before = sorted(p.name for p in tmp_path.rglob("*"))
    rc, err = _finish(_bringup([str(FIG3), *[a.format(out=out) for a in args]]), 60.0)
    assert rc == 2, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and expected in lines[0], err
    assert "started" not in err
    assert sorted(p.name for p in tmp_path.rglob("*")) == before  # nothing written


def test_a_degraded_run_ends_with_a_warning_and_a_flag_that_report_shows(tmp_path, capsys):
    """Sim mode asked for 1000 simulated seconds per wall second (a million steps a
    second, far beyond any loop of messages between nodes): the run is degraded by
    construction.  Bring-up ends with a WARNING line, the log's run-end record carries
    the sentence, and ``report`` names it; the run itself is still the offline run."""
    from hyst_vsc_ros.commands import report

    bag = tmp_path / "bag"
    config = lockstep_config(tmp_path)
    rc, err = _finish(_bringup([str(config), "--single-process", "--duration", str(DURATION),
                                "--real-time-factor", "1000", "--record", str(bag)]))
    assert rc == 0, err
    warning = re.search(r"WARNING: degraded run: (sim mode: .* slower than asked .*)", err)
    assert warning, err
    end = _run_end(bag)
    assert end["reason"] == "completed", end
    assert json.loads(end["degraded"]) == [warning.group(1)]
    _equals_offline(bag, config, DURATION)
    code = report.main([str(bag), "--out", str(tmp_path / "report")])
    shown = capsys.readouterr().err
    assert code == 0, shown
    assert f"DEGRADED run: {warning.group(1)}" in shown, shown
    doc = json.loads((tmp_path / "report" / "report.json").read_text())
    assert doc["completeness"]["degraded"] == [warning.group(1)]


_LATE = """
import sys
from hyst_vsc_ros.nodes.spin import ignore_late_signals
ignore_late_signals()
print("nodes gone", flush=True)
sys.stdin.read()  # stands for an interpreter exit that a loaded machine makes slow
sys.exit(int(sys.argv[1]))
"""


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 0), (signal.SIGINT, 0),
                                       (signal.SIGTERM, 3)])
def test_a_signal_after_the_nodes_are_gone_leaves_the_run_s_own_exit_code(sig, code):
    """bringup's SIGTERM after --grace must not turn a node that stopped cleanly, and is
    only slow to leave the interpreter, into 'exit code -15'."""
    proc = subprocess.Popen([PY, "-c", _LATE, str(code)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True, env=ros_env())
    try:
        assert proc.stdout.readline().strip() == "nodes gone"
        proc.send_signal(sig)
        proc.stdin.close()  # the slow exit ends
        assert proc.wait(timeout=60) == code
    finally:
        proc.kill()
        proc.wait()


def test_the_degraded_check_waits_for_the_plant_status_after_the_end(monkeypatch):
    """A wall run's verdict was read from the plant's last 1 Hz status before the end:
    for a 3 s run, the first 2.4 s of it (here 27 missed of 2 399 periods, 1.1 %:
    degraded, where the whole run has 25 of 3 069, 0.8 %).  At the end the watcher waits
    for the next status."""
    import json
    import threading

    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from hyst_vsc_ros import topics
    from hyst_vsc_ros.nodes.timing import degraded

    with watched(monkeypatch, False, "plant") as (watcher, plant, executor):
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        pub = plant.create_publisher(String, topics.PLANT_STATUS, latched)
        stop = threading.Event()

        def status(ticks: int, missed: int) -> String:
            return String(data=json.dumps({"clock": "wall", "ticks": ticks,
                                           "missed_periods": missed, "done": False}))

        pub.publish(status(2372, 27))
        deadline = time.monotonic() + 30
        while watcher.plant_statuses == 0 and time.monotonic() < deadline:
            watcher.spin(0.05)
            executor.spin_once(timeout_sec=0)
        assert degraded(watcher.plant_status)  # the stale one says degraded
        # nothing newer comes: the wait ends after its timeout and says so
        t0 = time.monotonic()
        assert not watcher.final_plant_status(0.3, stop)
        assert time.monotonic() - t0 >= 0.3
        # the next one comes while it waits: it is the one the verdict reads
        timer = threading.Timer(0.2, lambda: pub.publish(status(3044, 25)))
        timer.start()
        assert watcher.final_plant_status(30.0, stop)
        timer.join()
        assert watcher.plant_status["ticks"] == 3044 and degraded(watcher.plant_status) == []
        # a stop (Ctrl-C at the end) ends the wait at once
        stop.set()
        t0 = time.monotonic()
        assert not watcher.final_plant_status(30.0, stop)
        assert time.monotonic() - t0 < 5.0
