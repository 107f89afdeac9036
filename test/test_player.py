"""Tests of the player node (hyst_vsc_ros.nodes.player_node): replay timing and options.

A bag with a known 0.65 s sequence is written with BagWriter (``/v`` every 2 ms with a
50 ms pause in the middle, ``/u`` 0.5 ms after each ``/v``, ``/joint_states``, and one
``/rosout`` and one ``/parameter_events`` message).  The player runs as a subprocess
(``python -m hyst_vsc_ros.nodes.player_node BAG --start-paused --ack-timeout 0.5 ...``)
and is resumed through its ``/player/resume`` service only once the readers of this
process see its publishers (``Subscription.get_publisher_count()``): discovery on this
machine can lag by seconds, and a VOLATILE reader drops what arrives before it matched.
(The 0.5 s acknowledgement wait is enough for a paced playback, which arrives complete;
``--fast`` waits the default 5 s, the lost part of a burst comes with Fast DDS's 3 s
heartbeat.)  A subscriber in this process stores what arrives with the middleware's
reception time (``MessageInfo['received_timestamp']``, taken when the sample reaches the
reader, so the latency of this process's executor does not count) and the source time
(the player's publish time).

Timing error of message k: ``|(recv_k - log_k / rate) - median_j(recv_j - log_j / rate)|``
(the constant latency removed).  Measured on the 2-core test machine while other jobs
ran (load average 2.4-3.5), 18 runs of 300 ``/v`` messages at each of rate 1 and rate 2:
median 0.01-0.08 ms, 90th percentile 0.04-1.6 ms, 99th percentile 0.3-7.6 ms, maximum
0.9-10.6 ms, playback span within 0.1-6.2 ms of the recorded span / rate; in 1 of ~50
runs a scheduler stall of ~0.27 s (the machine is shared).
Tolerances: median :data:`MEDIAN_TOL_S` = 1 ms, 90th percentile :data:`P90_TOL_S` = 3 ms,
99th percentile :data:`P99_TOL_S` = 15 ms, span of the playback within 15 ms of the
recorded span / rate; a run that misses them is repeated once (a second stall in a row
would fail the test; a real timing fault fails both runs).
"""

import os

# Network rule: loopback only, and a domain of our own for this test run.
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 90 + 5))

import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from rcl_interfaces.msg import Log, ParameterEvent  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from ros_helpers import ensure_rclpy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from hyst_vsc_ros.io.bag import BagWriter  # noqa: E402

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[1]
T0 = 1_700_000_000_000_000_000
N = 300
PERIOD_NS = 2_000_000
PAUSE_NS = 50_000_000
MEDIAN_TOL_S = 0.001
P90_TOL_S = 0.003
P99_TOL_S = 0.015


def v_time(k: int) -> int:
    return T0 + k * PERIOD_NS + (PAUSE_NS if k >= N // 2 else 0)


def v_value(k: int) -> float:
    return 0.5 * k - 3.0


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("play") / "seq"
    with BagWriter(path) as w:
        w.add_topic("/v", "std_msgs/msg/Float64")
        w.add_topic("/u", "std_msgs/msg/Float64")
        w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        w.add_topic("/rosout", "rcl_interfaces/msg/Log",
                    {"durability": "transient_local", "depth": 1000})
        w.add_topic("/parameter_events", "rcl_interfaces/msg/ParameterEvent")
        w.write_msg("/rosout", {"name": "recorded_node", "msg": "recorded line", "level": 20},
                    T0 + 100_000_000)
        w.write_msg("/parameter_events", {"node": "/recorded_node"}, T0 + 100_000_001)
        for k in range(N):
            t = v_time(k)
            w.write_msg("/v", {"data": v_value(k)}, t)
            w.write_msg("/u", {"data": -v_value(k)}, t + 500_000)
            if k % 10 == 0:
                w.write_msg("/joint_states", {"name": ["link"], "position": [float(k)]}, t)
    return path


class Sink(Node):
    """Stores (value, reception time, source time) per topic, times in ns.

    The reception time is taken by the middleware when the sample arrives; the source
    time is the player's publish time, carried with the sample."""

    def __init__(self) -> None:
        super().__init__("play_sink")
        qos = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        self.lock = threading.Lock()
        self.got: dict[str, list] = {}
        self.subs = {}
        for topic, cls, key in (("/v", Float64, lambda m: m.data),
                                ("/u", Float64, lambda m: m.data),
                                ("/joint_states", JointState, lambda m: m.position[0]),
                                ("/rosout", Log, lambda m: (m.name, m.msg)),
                                ("/parameter_events", ParameterEvent, lambda m: m.node)):
            self.subs[topic] = self.create_subscription(cls, topic,
                                                        self._callback(topic, key), qos)
        self.resume = self.create_client(Trigger, "/player/resume")

    def _callback(self, topic, key):
        def on_message(msg, info):
            with self.lock:
                self.got.setdefault(topic, []).append(
                    (key(msg), info["received_timestamp"], info["source_timestamp"]))
        return on_message

    def reset(self) -> None:
        with self.lock:
            self.got = {}

    def values(self, topic: str) -> list:
        with self.lock:
            return [item[0] for item in self.got.get(topic, [])]

    def times(self, topic: str, which: int = 1) -> np.ndarray:
        """Reception times (``which=1``) or source times (``which=2``)."""
        with self.lock:
            return np.array([item[which] for item in self.got.get(topic, [])],
                            dtype=np.int64)


@pytest.fixture(scope="module")
def sink():
    ensure_rclpy()  # once per pytest process, shared with the other ROS tests
    node = Sink()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    yield node
    executor.shutdown()
    node.destroy_node()
    thread.join(timeout=5)


def _env() -> dict[str, str]:
    env = os.environ.copy()
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


PLAYER = [sys.executable, "-m", "hyst_vsc_ros.nodes.player_node"]


def run_player(bag: Path, *args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    """The player on its own (for the error cases: it exits before playing)."""
    return subprocess.run([*PLAYER, str(bag), *args], cwd=REPO, env=_env(),
                          capture_output=True, text=True, timeout=timeout)


def start_paused(sink: Sink, bag: Path, *args: str,
                 topics: tuple[str, ...] = ("/v", "/u", "/joint_states")) -> subprocess.Popen:
    """Start the player paused and resume it once this side's readers have matched its
    publishers of ``topics`` (then no message is lost to discovery)."""
    # the player's node also has its own /rosout and /parameter_events publishers
    need = {t: sink.subs[t].get_publisher_count() + (2 if t in ("/rosout",
            "/parameter_events") else 1) for t in topics}
    proc = subprocess.Popen([*PLAYER, str(bag), "--start-paused", "--ack-timeout", "0.5",
                             *args], cwd=REPO, env=_env(), stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    while any(sink.subs[t].get_publisher_count() < n for t, n in need.items()):
        assert proc.poll() is None, proc.communicate()[1]
        assert time.monotonic() < deadline, "the player's publishers never matched"
        time.sleep(0.02)
    assert sink.resume.wait_for_service(timeout_sec=30)
    future = sink.resume.call_async(Trigger.Request())
    while not future.done():
        assert time.monotonic() < deadline, "no answer from /player/resume"
        time.sleep(0.01)
    assert future.result().success
    return proc


def play(sink: Sink, bag: Path, *args: str, topics: tuple[str, ...] = ("/v", "/u",
         "/joint_states"), timeout: float = 60.0) -> subprocess.CompletedProcess:
    """Play ``bag`` into ``sink`` (paused start, see :func:`start_paused`) to the end."""
    proc = start_paused(sink, bag, *args, topics=topics)
    _, err = proc.communicate(timeout=timeout)
    return subprocess.CompletedProcess(proc.args, proc.returncode, "", err)


def settle(sink: Sink, topic: str, count: int, timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while len(sink.values(topic)) < count and time.monotonic() < deadline:
        time.sleep(0.02)


def timing_errors(sink: Sink, rate: float, first: int = 0) -> np.ndarray:
    """|error| of each /v message in s (module docstring)."""
    recv = sink.times("/v")
    sent = np.array([v_time(k) for k in range(first, first + len(recv))], dtype=np.int64)
    lag = (recv - sent / rate) * 1e-9
    return np.abs(lag - np.median(lag))


def timing_problems(sink: Sink, rate: float, first: int = 0) -> list[str]:
    """The tolerances of the module docstring that the last playback missed."""
    err = timing_errors(sink, rate, first)
    recv = sink.times("/v")
    span = (recv[-1] - recv[0]) * 1e-9
    recorded = (v_time(first + len(recv) - 1) - v_time(first)) * 1e-9 / rate
    stats = (f"median {np.median(err) * 1e3:.3f} ms, p90 {np.percentile(err, 90) * 1e3:.3f} "
             f"ms, p99 {np.percentile(err, 99) * 1e3:.3f} ms, max {err.max() * 1e3:.3f} ms, "
             f"span {span:.4f} s for {recorded:.4f} s")
    print(f"rate {rate}: timing error {stats}")
    problems = []
    for name, value, tol in (("median", np.median(err), MEDIAN_TOL_S),
                             ("p90", np.percentile(err, 90), P90_TOL_S),
                             ("p99", np.percentile(err, 99), P99_TOL_S),
                             ("span", abs(span - recorded), P99_TOL_S)):
        if value > tol:
            problems.append(f"{name} {value * 1e3:.3f} ms > {tol * 1e3:g} ms ({stats})")
    return problems


# ---------------------------------------------------------------------- timing
@pytest.mark.parametrize("rate", [1.0, 2.0])
def test_replay_keeps_the_recorded_timing(bag, sink, rate):
    problems: list[str] = []
    for _attempt in range(2):  # one repeat: the machine is shared (module docstring)
        sink.reset()
        out = play(sink, bag, "--rate", str(rate))
        assert out.returncode == 0, out.stderr
        settle(sink, "/v", N)
        assert sink.values("/v") == [v_value(k) for k in range(N)]
        assert sink.values("/u") == [-v_value(k) for k in range(N)]
        assert sink.values("/joint_states") == [float(k) for k in range(0, N, 10)]
        problems = timing_problems(sink, rate)
        if not problems:
            break
    assert not problems
    # the pause in the middle is reproduced, scaled
    gap = (sink.times("/v")[N // 2] - sink.times("/v")[N // 2 - 1]) * 1e-9
    assert gap == pytest.approx((PERIOD_NS + PAUSE_NS) * 1e-9 / rate, abs=P99_TOL_S)
    # and the /u messages keep their 0.5 ms lag behind /v
    lag = np.median(sink.times("/u") - sink.times("/v")) * 1e-9
    assert lag == pytest.approx(0.5e-3 / rate, abs=MEDIAN_TOL_S)


def test_start_offset_skips_the_beginning(bag, sink):
    sink.reset()
    out = play(sink, bag, "--start-offset", "0.4")
    assert out.returncode == 0, out.stderr
    first = next(k for k in range(N) if v_time(k) >= T0 + 400_000_000)
    settle(sink, "/v", N - first)
    assert sink.values("/v") == [v_value(k) for k in range(first, N)]
    assert np.median(timing_errors(sink, 1.0, first)) < MEDIAN_TOL_S


def test_start_offset_beyond_the_end_is_an_error(bag):
    out = run_player(bag, "--start-offset", "5")
    assert out.returncode == 2
    assert "beyond the end" in out.stderr and str(bag) in out.stderr


def test_topics_selects(bag, sink):
    sink.reset()
    out = play(sink, bag, "--topics", "/u", "--rate", "4", topics=("/u",))
    assert out.returncode == 0, out.stderr
    settle(sink, "/u", N)
    assert sink.values("/u") == [-v_value(k) for k in range(N)]
    time.sleep(0.2)
    assert sink.values("/v") == [] and sink.values("/joint_states") == []


def test_unknown_topic_and_missing_log_are_errors(bag, tmp_path):
    out = run_player(bag, "--topics", "/nope")
    assert out.returncode == 2
    assert "/nope" in out.stderr and "/v" in out.stderr  # names the topic, lists present
    out = run_player(tmp_path / "absent")
    assert out.returncode == 2 and str(tmp_path / "absent") in out.stderr


def test_fast_is_much_quicker_and_complete(bag, sink):
    sink.reset()
    # a burst can overflow the transport; Fast DDS resends on its 3 s heartbeat, so the
    # player must wait for the acknowledgements (its default) for a complete delivery
    out = play(sink, bag, "--fast", "--ack-timeout", "5")
    assert out.returncode == 0, out.stderr
    settle(sink, "/v", N, timeout=10.0)  # a lost sample is resent on the 3 s heartbeat
    assert sink.values("/v") == [v_value(k) for k in range(N)]
    # publish times (source timestamps): the player itself was quick, whatever the
    # transport did with the burst
    sent = sink.times("/v", which=2)
    span = (sent[-1] - sent[0]) * 1e-9
    recorded = (v_time(N - 1) - v_time(0)) * 1e-9
    assert span < recorded / 10, span


def test_ros_topics_are_skipped_unless_included(bag, sink):
    sink.reset()
    assert play(sink, bag, "--rate", "4").returncode == 0
    settle(sink, "/v", N)
    time.sleep(0.2)
    assert ("recorded_node", "recorded line") not in sink.values("/rosout")
    assert "/recorded_node" not in sink.values("/parameter_events")
    sink.reset()
    out = play(sink, bag, "--rate", "4", "--include-ros-topics",
               topics=("/v", "/rosout", "/parameter_events"))
    assert out.returncode == 0, out.stderr
    settle(sink, "/v", N)
    time.sleep(0.2)
    assert ("recorded_node", "recorded line") in sink.values("/rosout")
    assert "/recorded_node" in sink.values("/parameter_events")


def test_loop_repeats_until_interrupted(bag, sink):
    sink.reset()
    proc = start_paused(sink, bag, "--loop", "--rate", "4", "--topics", "/v", topics=("/v",))
    try:
        settle(sink, "/v", int(2.5 * N), timeout=30)
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    got = sink.values("/v")
    assert len(got) >= 2.5 * N
    cycle = [v_value(k) for k in range(N)]
    assert got[: 2 * N] == cycle + cycle
    assert got[2 * N:] == cycle[: len(got) - 2 * N]
    assert "complete passes" in err
