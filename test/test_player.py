"""Tests of the player (hyst_vsc_ros.commands.play, node in nodes.player_node): timing, delivery.

A bag with a known 0.65 s sequence is written with BagWriter (``/v`` every 2 ms with a
50 ms pause in the middle, ``/u`` 0.5 ms after each ``/v``, ``/joint_states``, and one
``/rosout`` and one ``/parameter_events`` message).  The player runs as a subprocess
(``python -m hyst_vsc_ros.commands.play BAG --start-paused --ack-timeout 5 ...``)
and is resumed through its ``/player/resume`` service only once the readers of this
process see its publishers (``Subscription.get_publisher_count()``): discovery on this
machine can lag by seconds, and a VOLATILE reader drops what arrives before it matched.
A player exit code of 0 means every reliable subscriber acknowledged every message, so
what is asserted about the messages is then waited for as a condition, never slept for.
A subscriber in this process stores what arrives with the middleware's reception time
(``MessageInfo['received_timestamp']``) and the source time (the player's publish time,
carried with the sample).

Timing error of message k, from the publish times (what the player controls; the
latency of the transport and of this process do not count):
``|(sent_k - log_k / rate) - median_j(sent_j - log_j / rate)|``.  Measured on the 2-core
test machine while other jobs ran (load average 2.4-3.5), 18 runs of 300 ``/v`` messages
at each of rate 1 and rate 2 (reception times, an upper bound): median 0.01-0.08 ms,
90th percentile 0.04-1.6 ms, maximum 0.9-10.6 ms; in 1 of ~50 runs a scheduler stall of
~0.27 s, and at a load average of 5 a 90th percentile of 5.7 ms (the machine is shared:
the tail of the distribution measures the scheduler, so it is printed, not asserted).
The assertions are robust statistics that stalls of less than half the playback cannot
move: the median error (<= :data:`MEDIAN_TOL_S`, 1 ms), the playback rate as the median
of the slopes between message k and k + N/2 (within 0.5 %), the recorded 50 ms pause as
the difference of the median lags after and before it, and the 0.5 ms /u lag as a
median: a wrong schedule (rate, offset, pause, order) moves them, a stall does not.
"""

import os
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
RATE_TOL = 0.005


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


PLAYER = [sys.executable, "-m", "hyst_vsc_ros.commands.play"]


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
    proc = subprocess.Popen([*PLAYER, str(bag), "--start-paused", *args], cwd=REPO,
                            env=_env(), stderr=subprocess.PIPE, text=True)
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


def lags(sink: Sink, rate: float, topic: str = "/v", first: int = 0) -> np.ndarray:
    """Publish time minus scheduled time of each message of ``topic``, in s (+ constant)."""
    sent = sink.times(topic, which=2)
    log = np.array([v_time(k) for k in range(first, first + len(sent))], dtype=np.int64)
    if topic == "/u":
        log += 500_000
    return (sent - (log - T0) / rate) * 1e-9


def timing_errors(sink: Sink, rate: float, first: int = 0) -> np.ndarray:
    """|error| of each /v message in s (module docstring)."""
    lag = lags(sink, rate, first=first)
    return np.abs(lag - np.median(lag))


def played_rate(sink: Sink, first: int = 0) -> float:
    """Median over k of (log_{k+h} - log_k) / (sent_{k+h} - sent_k), h = half the messages."""
    sent = sink.times("/v", which=2).astype(np.float64)
    log = np.array([v_time(k) for k in range(first, first + len(sent))], dtype=np.float64)
    h = len(sent) // 2
    return float(np.median((log[h:2 * h] - log[:h]) / (sent[h:2 * h] - sent[:h])))


# ---------------------------------------------------------------------- timing
@pytest.mark.parametrize("rate", [1.0, 2.0])
def test_replay_keeps_the_recorded_timing(bag, sink, rate):
    sink.reset()
    out = play(sink, bag, "--rate", str(rate))
    assert out.returncode == 0, out.stderr
    settle(sink, "/v", N)
    settle(sink, "/u", N)
    assert sink.values("/v") == [v_value(k) for k in range(N)]
    assert sink.values("/u") == [-v_value(k) for k in range(N)]
    settle(sink, "/joint_states", N // 10)
    assert sink.values("/joint_states") == [float(k) for k in range(0, N, 10)]
    err = timing_errors(sink, rate)
    print(f"rate {rate}: timing error median {np.median(err) * 1e3:.3f} ms, p90 "
          f"{np.percentile(err, 90) * 1e3:.3f} ms, max {err.max() * 1e3:.3f} ms")
    assert np.median(err) <= MEDIAN_TOL_S
    assert played_rate(sink) == pytest.approx(rate, rel=RATE_TOL)
    # the pause in the middle is reproduced, scaled: the schedule after it is kept
    lag = lags(sink, rate)
    assert np.median(lag[N // 2:]) - np.median(lag[:N // 2]) == pytest.approx(
        0.0, abs=MEDIAN_TOL_S)
    # and the /u messages keep their 0.5 ms lag behind /v
    u_lag = np.median(sink.times("/u", which=2) - sink.times("/v", which=2)) * 1e-9
    assert u_lag == pytest.approx(0.5e-3 / rate, abs=MEDIAN_TOL_S)


def test_start_offset_skips_the_beginning(bag, sink):
    sink.reset()
    out = play(sink, bag, "--start-offset", "0.4")
    assert out.returncode == 0, out.stderr
    first = next(k for k in range(N) if v_time(k) >= T0 + 400_000_000)
    settle(sink, "/v", N - first)
    assert sink.values("/v") == [v_value(k) for k in range(first, N)]
    assert np.median(timing_errors(sink, 1.0, first)) < MEDIAN_TOL_S
    assert played_rate(sink, first) == pytest.approx(1.0, rel=RATE_TOL)


def test_start_offset_beyond_the_end_is_an_error(bag):
    out = run_player(bag, "--start-offset", "5")
    assert out.returncode == 2
    assert "beyond the end" in out.stderr and str(bag) in out.stderr


def test_topics_selects(bag, sink):
    sink.reset()
    out = play(sink, bag, "--topics", "/u", "--rate", "4", topics=("/u",))
    assert out.returncode == 0, out.stderr
    # the player had a publisher for /u only: nothing else can arrive, now or later
    assert f"player: playing /u from {bag}" in out.stderr, out.stderr
    settle(sink, "/u", N)
    assert sink.values("/u") == [-v_value(k) for k in range(N)]
    assert sink.values("/v") == [] and sink.values("/joint_states") == []


def test_unknown_topic_and_missing_log_are_errors(bag, tmp_path):
    out = run_player(bag, "--topics", "/nope")
    assert out.returncode == 2
    assert "/nope" in out.stderr and "/v" in out.stderr  # names the topic, lists present
    out = run_player(tmp_path / "absent")
    assert out.returncode == 2 and str(tmp_path / "absent") in out.stderr


def test_fast_is_much_quicker_and_complete(bag, sink):
    sink.reset()
    # exit 0: every reliable subscriber acknowledged every message (nodes.player_node,
    # "Delivery"), so all of it is in this process and only the executor may still lag
    out = play(sink, bag, "--fast", "--ack-timeout", "10")
    assert out.returncode == 0, out.stderr
    settle(sink, "/v", N)
    settle(sink, "/u", N)
    assert sink.values("/v") == [v_value(k) for k in range(N)]
    assert sink.values("/u") == [-v_value(k) for k in range(N)]
    # publish times (source timestamps): the recorded 2 ms spacing is not kept.  The
    # median gap is robust to the pauses between batches (one per FAST_BATCH messages) and
    # to scheduler stalls of the shared machine (measured 2026-12-15 at load averages of
    # 4.8-5: median 12-36 us, 90th percentile 75-100 us, printed)
    gaps = np.diff(sink.times("/v", which=2))
    print(f"fast: gaps between /v publishes median {np.median(gaps) / 1e3:.1f} us, p90 "
          f"{np.percentile(gaps, 90) / 1e3:.1f} us")
    assert np.median(gaps) < PERIOD_NS / 4, np.median(gaps)


def test_ros_topics_are_skipped_unless_included(bag, sink):
    sink.reset()
    out = play(sink, bag, "--rate", "4")
    assert out.returncode == 0, out.stderr
    # the player created no publisher that could carry the recorded /rosout or
    # /parameter_events messages (its node's own ones carry only its own log and events)
    assert f"player: playing /v, /u, /joint_states from {bag}" in out.stderr, out.stderr
    settle(sink, "/v", N)
    assert ("recorded_node", "recorded line") not in sink.values("/rosout")
    assert "/recorded_node" not in sink.values("/parameter_events")
    sink.reset()
    out = play(sink, bag, "--rate", "4", "--include-ros-topics",
               topics=("/v", "/rosout", "/parameter_events"))
    assert out.returncode == 0, out.stderr
    deadline = time.monotonic() + 10
    while not (("recorded_node", "recorded line") in sink.values("/rosout")
               and "/recorded_node" in sink.values("/parameter_events")):
        assert time.monotonic() < deadline, (sink.values("/rosout"),
                                             sink.values("/parameter_events"))
        time.sleep(0.02)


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


STOPPED_READER = """
import sys, rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64
rclpy.init()
node = Node("stopped_reader")
node.create_subscription(Float64, sys.argv[1], lambda m: None,
                         QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
rclpy.spin(node)
"""


def test_a_subscriber_that_does_not_acknowledge_is_named_with_exit_3(bag, sink):
    """A reliable reader that is frozen (SIGSTOP) never acknowledges: the player says so."""
    topic = f"/v_frozen_{os.getpid()}"
    reader = subprocess.Popen([sys.executable, "-c", STOPPED_READER, topic], env=_env())
    try:
        # the player waits until ITS publisher has matched the reader, then pauses
        proc = subprocess.Popen([*PLAYER, str(bag), "--topics", "/v", "--fast",
                                 "--wait-for-subscribers", "60", "--start-paused",
                                 "--ack-timeout", "1", "--ros-args", "-r", f"/v:={topic}"],
                                cwd=REPO, env=_env(), stderr=subprocess.PIPE, text=True)
        assert sink.resume.wait_for_service(timeout_sec=60), proc.stderr
        reader.send_signal(signal.SIGSTOP)
        sink.resume.call_async(Trigger.Request())
        _, err = proc.communicate(timeout=60)
    finally:
        reader.send_signal(signal.SIGCONT)
        reader.kill()
        reader.wait()
    assert proc.returncode == 3, err
    assert (f"not acknowledged within --ack-timeout 1 s, so possibly not delivered: "
            f"{topic} ({N} published, 1 subscriber(s))") in err, err


def test_a_topic_without_subscriber_is_named(bag):
    topic = f"/nobody_{os.getpid()}"
    out = run_player(bag, "--topics", "/u", "--fast", "--delay", "0",
                     "--ros-args", "-r", f"/u:={topic}")
    assert out.returncode == 0, out.stderr
    assert f"player: warning: {topic} has no subscriber: its messages reached nobody" \
        in out.stderr, out.stderr
