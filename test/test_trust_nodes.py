"""A state the controller can trust, one system per graph, rules checked by the nodes.

The controller runs as its own process; an in-process probe plays its neighbours and
feeds it faulty joint states at up to 1 kHz (issue "never silently wrong"): the node goes
on, no |v| exceeds ``v_max`` and every rejected state is counted in the diagnostics.
A second publisher or a second node of the same name is refused with one line naming
it.  Bad command lines get the package's one-line error and exit code 2.
"""

from __future__ import annotations

import math
import subprocess
import time

import pytest
from helpers import LogLines
from ros_helpers import (
    FIG3,
    PY,
    START_S,
    DiagRows,
    NodeProcess,
    Notifier,
    Probe,
    diag_rows,
    exit_event,
    joint_state,
    ros_env,
    unique_ns,
)

from hyst_vsc_ros import experiment
from hyst_vsc_ros.core.control_step import STATUS_CODES, ControlStep
from hyst_vsc_ros.core.laws import LawOutput
from hyst_vsc_ros.io.yaml_config import load_params_file, node_params
from hyst_vsc_ros.params_spec import step_limits

NAN, INF = float("nan"), float("inf")
V_MAX = 50.0


# ------------------------------------------------------------------ the step, no DDS
class _Echo:
    """A law whose v is x1 (so a test picks the command)."""

    def reset(self, v0: float = 0.0) -> None:
        self.last_v = v0

    def compute(self, x):
        return LawOutput(v=float(x[0]), s=0.0, segment="s", theta=0.0, feasible=True,
                         reason="", v_r_max=0.0, v_l_min=0.0)


def test_step_rejects_implausible_states_and_clips_commands_counting_both():
    step = ControlStep(_Echo(), 0.5, v_max=10.0, state_bound=100.0)
    outs = [step.update(x) for x in [(3.0, 0.0), (NAN, 0.0), (0.0, -INF), (100.5, 0.0),
                                     (-99.0, 0.0), (1e300, 1.0), (7.0, 100.0)]]
    assert [o.status for o in outs] == ["ok", "rejected", "rejected", "rejected", "clipped",
                                        "rejected", "ok"]
    assert [o.v for o in outs] == [3.0, 3.0, 3.0, 3.0, -10.0, -10.0, 7.0]  # held, clipped
    assert [o.rejected for o in outs] == [0, 1, 2, 3, 3, 4, 4]
    assert [o.clipped for o in outs] == [0, 0, 0, 0, 1, 1, 1]
    assert "beyond state_bound=100" in outs[3].message
    assert "beyond v_max=10" in outs[4].message
    assert step.count_rejected() == 5 and step.update((1.0, 1.0)).row()[-2:] == [5.0, 1.0]
    with pytest.raises(ValueError, match="v_max"):
        ControlStep(_Echo(), 20.0, v_max=10.0)


# ------------------------------------------------------------------ the node
_WALL = {"clock": "wall", "v_max": V_MAX, "state_bound": 1000.0}


def _kinds():
    """(name, message, counted as rejected, clipped): one of each kind of input."""
    from sensor_msgs.msg import JointState

    return [
        ("good", lambda s: joint_state(0.01, 0.0, s), False, False),
        ("nan", lambda s: joint_state(NAN, 0.0, s), True, False),
        ("inf", lambda s: joint_state(0.0, -INF, s), True, False),
        ("huge", lambda s: joint_state(1e300, 0.0, s), True, False),
        ("beyond_bound", lambda s: joint_state(0.0, 1000.5, s), True, False),
        ("nameless_3", lambda s: JointState(position=[5.0, 1.0, 2.0],
                                            velocity=[0.0, 0.0, 0.0]), True, False),
        ("nameless_1", lambda s: JointState(position=[0.01], velocity=[0.0]), True, False),
        ("other_joint", lambda s: joint_state(0.01, 0.0, s, name="elbow"), True, False),
        ("no_velocity", lambda s: JointState(name=["link"], position=[0.01]), True, False),
        ("plausible_but_big", lambda s: joint_state(0.0, 900.0, s), False, True),
    ]


_UNREADABLE = ("nameless_3", "nameless_1", "other_joint", "no_velocity")


@pytest.mark.ros
def test_wall_controller_under_1khz_of_bad_states_goes_on_bounded_and_counts(tmp_path):
    """Every kind of bad state, interleaved with good ones at up to 1 kHz for 2 s of wall
    time: the node keeps running (exit 0 on SIGINT), every |v| <= v_max, each state it
    took has one row whose status is right for its kind, and the rows count every
    rejected one.  (In wall mode the controller reads the newest state only, depth 1: a
    state it never took is not counted, so the count of the messages without a row is
    checked between bounds: at least 0, at most those sent between two rows.)"""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray

    ns = unique_ns("trust")
    probe = Probe(ns, name="actuator")  # the controller waits for its v reader
    vs = probe.subscribe(Float64, "v")
    diag = probe.subscribe(Float64MultiArray, "controller/diagnostics")
    js_pub = probe.node.create_publisher(JointState, "joint_states", QoSProfile(
        depth=1000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE))
    proc = NodeProcess("controller", tmp_path, ns=ns, params=_WALL)
    kinds = _kinds()
    try:
        assert proc.wait_for_output("controller (nominal"), proc.output()
        assert probe.wait_subscribers(js_pub, timeout=30.0), proc.output()
        # good states until one is answered: the controller's reader has matched
        assert probe.spin_until(lambda: (js_pub.publish(joint_state(0.01, 0.0, 0)),
                                         bool(diag))[1], 30.0), proc.output()
        sent: list[str] = []  # kind of the message with stamp 1 s + k ms
        start = time.monotonic()
        while time.monotonic() - start < 2.0 or len(sent) < 10 * len(kinds):
            name, make, _, _ = kinds[len(sent) % len(kinds)]
            js_pub.publish(make(1_000_000_000 + 1_000_000 * len(sent)))
            sent.append(name)
            probe.executor.spin_once(timeout_sec=0.0005)  # ~1 kHz, less when loaded
        # the last message is good: once its row is there, every earlier one was handled
        js_pub.publish(joint_state(0.01, 0.0, 1_000_000_000 + 1_000_000 * len(sent)))
        sent.append("good")
        last_t = 1.0 + 1e-3 * (len(sent) - 1)
        assert probe.spin_until(lambda: bool(diag) and abs(  # the newest row only
            diag_rows(diag[-1:])[0]["t_state"] - last_t) < 1e-7, 60.0), proc.output()[-2000:]
        assert proc.running, proc.output()[-2000:]
        rows = [r for r in diag_rows(diag) if r["t_state"] >= 0.5]
        base = [r for r in diag_rows(diag) if r["t_state"] < 0.5][-1]
        bad = {name for name, _, is_bad, _ in kinds if is_bad}
        big = {name for name, _, _, is_big in kinds if is_big}
        prev_k, prev = -1, base
        for r in rows:
            k = round((r["t_state"] - 1.0) * 1e3)
            kind = sent[k]
            assert kind not in _UNREADABLE, (k, kind)  # those never get a row
            assert (r["status"] == STATUS_CODES["rejected"]) == (kind in bad), (k, kind, r)
            dropped = r["rejected"] - prev["rejected"] - (kind in bad)
            between = sum(n in _UNREADABLE for n in sent[prev_k + 1:k])
            assert 0 <= dropped <= between, (k, dropped, between)
            assert r["clipped"] - prev["clipped"] == (r["status"] == STATUS_CODES["clipped"])
            prev_k, prev = k, r
        assert {sent[round((r["t_state"] - 1.0) * 1e3)] for r in rows} >= {
            "nan", "inf", "huge", "beyond_bound", "plausible_but_big", "good"}
        assert rows[-1]["rejected"] > base["rejected"]  # the unreadable ones were counted
        assert any(r["status"] == STATUS_CODES["clipped"] and sent[round(
            (r["t_state"] - 1.0) * 1e3)] in big for r in rows)
        # every row is the control step's on the states taken, bit for bit
        p = {**node_params(load_params_file(FIG3), "controller"), **_WALL}
        ref = ControlStep(experiment.make_law(p), p["initial.v"], **step_limits(p))
        for r in diag_rows(diag):
            out = ref.update((r["x1"], r["x2"]), r["t_state"])
            assert (out.v, STATUS_CODES[out.status]) == (r["v"], r["status"]), r
        assert all(math.isfinite(m.data) and abs(m.data) <= V_MAX for _, m in vs)
        assert all(math.isfinite(r["v"]) and abs(r["v"]) <= V_MAX for r in rows)
        assert max(abs(m.data) for _, m in vs) == V_MAX  # the big ones were clipped
        out = proc.output()
        assert "dropping joint state" in out and "rejected state: " in out
    finally:
        assert proc.stop() == 0, proc.output()[-2000:]
        probe.close()


@pytest.mark.ros
def test_a_second_publisher_of_joint_states_holds_the_controller_and_is_named(tmp_path):
    """Running: a stranger on joint_states beside the plant makes every state untrusted
    (dropped, counted, v held) and is named; when it leaves, control resumes.  Before the
    start it is refused (exit 2, one line naming it)."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray

    ns = unique_ns("trust")
    plant = Probe(ns, name="plant")
    reader = Probe(ns, name="actuator", fresh=True)
    diag = reader.subscribe(Float64MultiArray, "controller/diagnostics")
    reader.subscribe(Float64, "v")
    js_pub = plant.publisher(JointState, "joint_states")
    proc = NodeProcess("controller", tmp_path, ns=ns, params={"clock": "wall"})
    stranger = None
    try:
        assert proc.wait_for_output("controller (nominal"), proc.output()
        clock = plant.node.get_clock()

        def feed_until(cond, timeout=30.0) -> bool:
            end = time.monotonic() + timeout
            while time.monotonic() < end:
                js_pub.publish(joint_state(0.01, 0.0, clock.now().nanoseconds))
                plant.spin_for(0.002)
                reader.spin_for(0.002)
                if cond():
                    return True
            return False

        parsed = DiagRows(diag)  # each row parsed once: the check runs every 4 ms
        assert feed_until(lambda: any(r["status"] == 0 for r in parsed())), proc.output()
        stranger = Probe(ns, name="intruder", fresh=True)
        s_pub = stranger.publisher(JointState, "joint_states")
        assert feed_until(lambda: "publishers: " in proc.output()), proc.output()[-2000:]
        assert f"{ns}/intruder besides {ns}/plant" in proc.output()
        t_mark = clock.now().nanoseconds * 1e-9  # every state from here on is untrusted
        s_pub.publish(joint_state(0.3, 0.0, clock.now().nanoseconds))
        for _ in range(50):
            js_pub.publish(joint_state(0.01, 0.0, clock.now().nanoseconds))
            plant.spin_for(0.002)
            reader.spin_for(0.002)
        t_end = clock.now().nanoseconds * 1e-9
        assert "dropping joint state: untrusted" in proc.output()
        stranger.close()
        stranger = None
        assert feed_until(lambda: diag_rows(diag[-1:])[0]["t_state"] > t_end + 0.05, 30.0), \
            proc.output()[-2000:]
        assert "only the plant publishes joint_states again" in proc.output()
        rows = diag_rows(diag)
        assert not [r for r in rows if t_mark <= r["t_state"] <= t_end]  # no step on them
        before = [r for r in rows if r["t_state"] < t_mark][-1]["rejected"]
        assert rows[-1]["rejected"] >= before + 1  # they were counted
        assert proc.running
    finally:
        assert proc.stop() == 0, proc.output()[-2000:]
        if stranger is not None:
            stranger.close()
    # before the start: two publishers, none of them the plant -> refused
    ns2 = unique_ns("trust")
    a = Probe(ns2, name="actuator")
    b = Probe(ns2, name="intruder", fresh=True)
    try:
        a.publisher(JointState, "joint_states")
        b.publisher(JointState, "joint_states")
        proc = NodeProcess("controller", tmp_path, ns=ns2, params={"clock": "wall"})
        assert proc.popen.wait(timeout=START_S) == 2, proc.output()  # refused in its gate
        errors = [line for line in proc.output().splitlines() if "[ERROR]" in line]
        assert len(errors) == 1 and "refusing to start" in errors[0], proc.output()
        assert f"{ns2}/intruder" in errors[0] and "Traceback" not in proc.output()
    finally:
        a.close()
        b.close()


@pytest.mark.ros
def test_a_second_node_of_the_same_name_stops_with_one_line(tmp_path):
    ns = unique_ns("trust")
    for sub in ("1", "2"):
        (tmp_path / sub).mkdir()
    first = NodeProcess("actuator", tmp_path / "1", ns=ns)
    second = NodeProcess("actuator", tmp_path / "2", ns=ns)
    try:
        # one of them, or both, stops: until the first exit (the other, alone once the
        # first is gone, may well run on: not waited for)
        notifier = Notifier()
        exits = [exit_event(p.popen, notifier) for p in (first, second)]
        assert notifier.wait_until(lambda: any(e.is_set() for e in exits), START_S), \
            first.output() + second.output()
        ended = [p for p, e in zip((first, second), exits, strict=True) if e.is_set()]
        for p in ended:
            assert p.popen.wait(timeout=START_S) == 2, p.output()
            assert f"a second node named {ns}/actuator" in p.output(), p.output()
    finally:
        for p in (first, second):
            p.stop()


def _wait_exit(proc: NodeProcess, timeout: float) -> bool:
    try:
        proc.popen.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        return False
    return True


# ------------------------------------------------------------------ rules in the nodes
@pytest.mark.ros
def test_sim_controller_refuses_a_control_rate_other_than_the_plant_rate(tmp_path):
    proc = NodeProcess("controller", tmp_path, ns=unique_ns("trust"),
                       params={"control_rate_hz": 500.0})
    assert proc.popen.wait(timeout=60) == 2, proc.output()
    assert "control_rate_hz = 500 must be the same" in proc.output()
    assert "Traceback" not in proc.output()


@pytest.mark.ros
def test_use_sim_time_cannot_change_while_a_node_runs(tmp_path):
    from rclpy.parameter import Parameter

    ns = unique_ns("trust")
    probe = Probe(ns, name="probe")
    proc = NodeProcess("plant", tmp_path, ns=ns)
    try:
        assert proc.wait_for_output("initial state"), proc.output()
        client = probe.param_client("plant", proc.output)
        res = probe.call(client.set_parameters([Parameter("use_sim_time", value=False)]))
        assert not res.results[0].successful
        assert "use_sim_time is fixed at start-up by clock: sim" in res.results[0].reason
        got = probe.call(client.get_parameters(["use_sim_time"])).values[0]
        assert got.bool_value is True  # the old value is kept
    finally:
        assert proc.stop() == 0, proc.output()
        probe.close()


# ------------------------------------------------------------------ command lines
@pytest.mark.parametrize("node", ["plant", "actuator", "controller"])
@pytest.mark.parametrize("args, expected", [
    (["--ros-args", "--params-file", "missing.yaml"], "--params-file missing.yaml: No such"),
    (["--ros-args", "-r", "v:=not a name"], "not a valid ROS name"),
    (["--ros-args", "-r", "__ns:=relative"], "not a valid ROS name"),
    (["--ros-args", "-p", "lamda:=3.0"], "did you mean 'lambda'"),
    (["stray"], "unexpected argument 'stray'"),
])
def test_a_bad_node_command_line_is_one_line_and_exit_2(node, args, expected, tmp_path):
    res = subprocess.run([PY, "-m", f"hyst_vsc_ros.nodes.{node}_node", *args], cwd=tmp_path,
                         env=ros_env(), capture_output=True, text=True, timeout=60)
    assert res.returncode == 2, res.stderr
    lines = [line for line in (res.stdout + res.stderr).splitlines() if line.strip()]
    assert len(lines) == 1 and expected in lines[0], lines
    assert list(tmp_path.iterdir()) == []  # nothing written


@pytest.mark.parametrize("node", ["plant", "actuator", "controller"])
def test_node_help_prints_usage_without_starting(node):
    res = subprocess.run([PY, "-m", f"hyst_vsc_ros.nodes.{node}_node", "--help"],
                         env=ros_env(), capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith(f"usage: ros2 run hyst_vsc_ros {node} [--ros-args")
    assert "[INFO]" not in res.stdout + res.stderr  # no node was started


def test_config_files_say_the_plant_reads_experiment():
    text = FIG3.read_text()
    assert "read by: no node" not in text
    assert "# read by: plant" in text.split("\n    experiment:")[0].splitlines()[-1]


# ------------------------------------------------------------------ the end of a run
@pytest.mark.ros
def test_after_a_fixed_duration_run_every_node_and_the_recorder_exit(tmp_path):
    """As a launch user starts them (no bringup): a 0.3 s sim run; the plant answers its
    last state, every node says the run is over and exits 0, and the recorder writes
    ``run_end`` reason completed."""
    from hyst_vsc_ros.io.bag import open_bag

    ns = unique_ns("trust")
    bag = tmp_path / "bag"
    params = {"experiment.duration": 0.3, "real_time_factor": 0.0,
              "wait_for_recorder": "true"}
    recorder = NodeProcess("recorder", tmp_path, ns=ns, params_file=None, argv=[
        PY, "-m", "hyst_vsc_ros.nodes.recorder_node", str(bag), "--ros-args", "-r",
        f"__ns:={ns}"])
    nodes = [NodeProcess(k, tmp_path, ns=ns, params=params)
             for k in ("plant", "actuator", "controller")]
    try:
        for p in [*nodes, recorder]:
            assert _wait_exit(p, 120.0), p.output()[-2000:]
            assert p.popen.returncode == 0, p.output()[-2000:]
        for p in nodes:
            assert "the run is over" in p.output() and "exiting" in p.output(), p.output()
    finally:
        for p in [*nodes, recorder]:
            p.stop()
    states = list(open_bag(bag).messages([f"{ns}/joint_states"]))
    assert len(states) == 301  # t = 0 .. 0.3 s, every state
    from mcap.reader import make_reader

    with open(next(bag.glob("*.mcap")), "rb") as f:
        end = next(dict(r.metadata) for r in make_reader(f).iter_metadata()
                   if r.name == "hyst_vsc_ros.run_end")
    assert end["reason"] == "completed" and end["planned_duration_s"] == "0.3", end


# ------------------------------------------------------------------ the recorder
@pytest.mark.parametrize("args, expected", [
    (["--topics", "bad name"], "--topics 'bad name': not a valid ROS topic name"),
    (["--ros-args", "-r", "__ns:=relative"], "not a valid ROS name"),
    (["--ros-args", "--params-file", "missing.yaml"], "--params-file missing.yaml"),
])
def test_a_bad_recorder_command_line_is_one_line_exit_2_and_no_bag(args, expected, tmp_path):
    res = subprocess.run([PY, "-m", "hyst_vsc_ros.nodes.recorder_node", "out", *args],
                         cwd=tmp_path, env=ros_env(), capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 2, res.stderr
    lines = [line for line in (res.stdout + res.stderr).splitlines() if line.strip()]
    assert len(lines) == 1 and expected in lines[0], lines
    assert list(tmp_path.iterdir()) == []  # no stray bag


@pytest.mark.ros
def test_the_recorder_refuses_two_publishers_of_a_run_topic_and_keeps_no_bag(tmp_path):
    from sensor_msgs.msg import JointState

    ns = unique_ns("trust")
    plant = Probe(ns, name="plant")
    other = Probe(ns, name="intruder", fresh=True)
    bag = tmp_path / "bag"
    try:
        plant.publisher(JointState, "joint_states")
        other.publisher(JointState, "joint_states")
        rec = NodeProcess("recorder", tmp_path, ns=ns, params_file=None, argv=[
            PY, "-m", "hyst_vsc_ros.nodes.recorder_node", str(bag), "--ros-args", "-r",
            f"__ns:={ns}"])
        assert _wait_exit(rec, 60.0), rec.output()
        assert rec.popen.returncode == 2, rec.output()
        assert f"refusing to record: a second system: {ns}/joint_states has 2 publishers" \
            in rec.output()
        assert not bag.exists()
    finally:
        plant.close()
        other.close()


# ------------------------------------------------------------------ the plant's divergence
@pytest.mark.ros
def test_a_diverging_plant_names_the_input_that_drove_it(tmp_path):
    """Wall mode: an absurd u (1e300) on ``u`` drives the state out of range; the plant's
    one error line names that u and where it came from, not only the normal state it
    left."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray

    ns = unique_ns("trust")
    probe = Probe(ns, name="controller")  # the plant waits for its joint_states reader
    js = probe.subscribe(JointState, "joint_states")
    state_pub = probe.publisher(Float64MultiArray, "actuator/state")
    u_pub = probe.publisher(Float64, "u")
    proc = NodeProcess("plant", tmp_path, ns=ns, params={"clock": "wall"})
    try:
        assert proc.wait_for_output("initial state"), proc.output()
        assert probe.spin_until(lambda: (state_pub.publish(Float64MultiArray(
            data=[0.0, 0.0, -1.0, 0.0, NAN])), bool(js))[1], 30.0), proc.output()
        assert probe.wait_subscribers(u_pub, timeout=30.0)
        assert probe.spin_until(lambda: (u_pub.publish(Float64(data=1e300)),
                                         not proc.running)[1], 30.0), proc.output()
        assert proc.popen.wait(timeout=30) == 2
        errors = [line for line in proc.output().splitlines() if "[ERROR]" in line]
        assert len(errors) == 1, proc.output()
        assert "the state diverged at t = " in errors[0]
        assert f"driven by the input u = 1e+300 (the last message on {ns}/u)" in errors[0]
    finally:
        proc.stop()
        probe.close()


def test_a_degraded_run_is_named_from_the_plant_status():
    from hyst_vsc_ros.nodes.timing import degraded

    assert degraded({"clock": "wall", "ticks": 990, "missed_periods": 10}) == []  # 1.0 %
    assert degraded({"clock": "wall", "ticks": 977, "missed_periods": 23}) == [
        "wall mode: 2.3 % missed periods (23 of 1000; > 1 %)"]
    assert degraded({"clock": "sim", "real_time_factor": 1.0, "sim_s": 5.0,
                     "wall_s": 5.5}) == []  # 10 % slower: not more
    assert degraded({"clock": "sim", "real_time_factor": 2.0, "sim_s": 5.0,
                     "wall_s": 3.0}) == ["sim mode: 5 simulated s took 3.00 wall s at "
                                         "real_time_factor 2, 20 % slower than asked "
                                         "(> 10 %); lockstep: the results are those "
                                         "of any pace"]
    assert degraded({"clock": "sim", "real_time_factor": 0.0, "sim_s": 5.0,
                     "wall_s": 100.0}) == []  # as fast as possible: no pace to miss


def test_a_strangers_status_saying_the_run_is_over_ends_nothing(tmp_path, monkeypatch):
    """``{"done": true}`` on ``plant/status`` from another node (``ros2 topic pub``, a
    second system) made every node with ``exit_when_done`` exit mid-run, 'the plant
    says so', and the recorder finish its bag.  It is believed only when the plant of
    the namespace alone publishes that topic."""
    import json

    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from ros_helpers import InProcess, ensure_rclpy
    from std_msgs.msg import String

    from hyst_vsc_ros import topics
    from hyst_vsc_ros.nodes.recorder_node import RecorderNode, RecorderOptions
    from hyst_vsc_ros.nodes.start_gate import follow_run_end

    ensure_rclpy()
    ns = unique_ns("done")
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    log = LogLines()
    follower = Node("actuator", namespace=ns,
                    parameter_overrides=[Parameter("exit_when_done", value=True)],
                    automatically_declare_parameters_from_overrides=True)
    monkeypatch.setattr(follower, "get_logger", lambda: log)
    follow_run_end(follower)
    rec = RecorderNode(RecorderOptions(out=tmp_path / "bag"), namespace=ns)
    rec_log = LogLines()
    monkeypatch.setattr(rec, "get_logger", lambda: rec_log)
    plant, stranger = Node("plant", namespace=ns), Node("stranger", namespace=ns)
    plant_pub = plant.create_publisher(String, topics.PLANT_STATUS, latched)
    stranger_pub = stranger.create_publisher(String, topics.PLANT_STATUS, latched)
    here = InProcess(follower, rec, plant, stranger)
    spin_until = here.spin_until

    def publishers() -> set[str]:
        return {i.node_name for i in follower.get_publishers_info_by_topic(
            f"{ns}/{topics.PLANT_STATUS}")}

    done = String(data=json.dumps({"done": True, "exit_when_done": True,
                                   "stop_reason": "a stranger's"}))
    try:
        assert spin_until(lambda: publishers() == {"plant", "stranger"}
                          and stranger_pub.get_subscription_count() >= 2)
        stranger_pub.publish(done)
        assert spin_until(lambda: any("ignoring a status" in t for _, t in log.lines)
                          and any("ignoring a plant status" in t for _, t in rec_log.lines))
        assert not follower.finished and not rec.finished and rec.plant_status == {}
        assert (f"{ns}/{topics.PLANT_STATUS} is published by {ns}/plant, {ns}/stranger, "
                f"not by {ns}/plant alone") in log.lines[-1][1]
        here.remove(stranger)
        assert spin_until(lambda: publishers() == {"plant"}
                          and plant_pub.get_subscription_count() >= 2)
        plant_pub.publish(String(data=json.dumps({"done": True, "exit_when_done": True})))
        assert spin_until(lambda: follower.finished and rec.finished)
        assert ("info", "the run is over (the plant says so); exiting (exit_when_done)") \
            in log.lines
    finally:
        here.close(rec.bag)


def test_a_strangers_run_end_report_does_not_go_into_the_log(tmp_path, monkeypatch):
    """The recorder wrote whatever came on ``~/run_end`` into the log's
    ``hyst_vsc_ros.run_end`` record: a stranger's 'completed' could stand for an
    interrupted run.  A report is believed only while ``hyst-vsc bringup``'s node
    (``RUN_END_SENDER``) alone publishes that topic; its own is recorded as it sent it."""
    import json

    from mcap.reader import make_reader
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from ros_helpers import InProcess, ensure_rclpy
    from std_msgs.msg import String

    from hyst_vsc_ros.nodes.recorder_node import (
        RUN_END_SENDER,
        RecorderNode,
        RecorderOptions,
    )

    ensure_rclpy()
    ns = unique_ns("end")
    topic = f"{ns}/recorder/run_end"
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    rec = RecorderNode(RecorderOptions(out=tmp_path / "bag"), namespace=ns)
    rec_log = LogLines()
    monkeypatch.setattr(rec, "get_logger", lambda: rec_log)
    sender, stranger = Node(RUN_END_SENDER, namespace=ns), Node("stranger", namespace=ns)
    sender_pub = sender.create_publisher(String, topic, latched)
    stranger_pub = stranger.create_publisher(String, topic, latched)
    here = InProcess(rec, sender, stranger)
    spin_until = here.spin_until

    def publishers() -> set[str]:
        return {i.node_name for i in rec.get_publishers_info_by_topic(topic)}

    def ignored() -> list[str]:
        return [t for _, t in rec_log.lines if t.startswith("ignoring a run-end report")]

    theirs = {"reason": "completed", "detail": "a stranger's", "planned_duration_s": 9.0,
              "degraded": []}
    ours = {"reason": "interrupted", "detail": "SIGINT (Ctrl-C)", "planned_duration_s": 5.0,
            "degraded": []}
    try:
        assert spin_until(lambda: publishers() == {RUN_END_SENDER, "stranger"}
                          and stranger_pub.get_subscription_count() >= 1)
        stranger_pub.publish(String(data=json.dumps(theirs)))
        assert spin_until(lambda: bool(ignored()) or rec.run_end is not None)
        assert rec.run_end is None, rec_log.lines
        assert ignored() == [f"ignoring a run-end report: {topic} is published by "
                             f"{ns}/{RUN_END_SENDER}, {ns}/stranger, not by "
                             f"{ns}/{RUN_END_SENDER} alone"]
        here.remove(stranger)
        assert spin_until(lambda: publishers() == {RUN_END_SENDER}
                          and sender_pub.get_subscription_count() >= 1)
        sender_pub.publish(String(data=json.dumps(ours)))
        assert spin_until(lambda: rec.run_end is not None)
        assert rec.run_end == ours and len(ignored()) == 1
        rec.finish()
    finally:
        here.close(rec.bag)
    with open(next((tmp_path / "bag").glob("*.mcap")), "rb") as f:
        end = next(dict(r.metadata) for r in make_reader(f).iter_metadata()
                   if r.name == "hyst_vsc_ros.run_end")
    assert end == {"reason": "interrupted", "detail": "SIGINT (Ctrl-C)",
                   "planned_duration_s": "5.0", "degraded": "[]"}
