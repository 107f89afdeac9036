"""Tests of the player (hyst_vsc_ros.commands.play, node in nodes.player_node): schedule, delivery.

A bag with a known 0.65 s sequence is written with BagWriter (``/v`` every 2 ms with a
50 ms pause in the middle, ``/u`` 0.5 ms after each ``/v``, ``/joint_states``, and one
``/rosout`` and one ``/parameter_events`` message).

Schedule.  When each message goes out is checked exactly, in this process, with a
simulated clock: :class:`~hyst_vsc_ros.nodes.player_node.Player` plays the bag through
publishers that note the simulated time (``test_the_player_publishes_each_message_when_due``;
the schedule itself is tested in ``test_playback.py``).  How closely a real playback keeps
that schedule on a loaded machine measures the machine's scheduler, not the player, so it
is a benchmark (``bench/bench_player.py``, against a bare publisher loop measured in the
same run), not an assertion here.

Delivery.  The player runs as a subprocess (``python -m hyst_vsc_ros.commands.play BAG
--wait-for-subscribers 30 --start-paused ...``) and is resumed through its ``~/resume``
service only once both sides of each match are made: its publishers have a subscriber
(it pauses only then) and the readers of this process see its publishers
(``Subscription.get_publisher_count()``).  Discovery can lag by seconds, on each side
on its own, and a VOLATILE writer sends nothing to a reader it has not matched.
A player exit code of 0 means every reliable subscriber acknowledged every message, so
what is asserted about the messages is then waited for as a condition, never slept for.
Every test has its own namespace: the player's node and service are in it and its
topics are remapped into it (``-r /v:=<ns>/v``...), so that no other player, alive or
left over, can feed this test's reader or answer its resume call.
"""

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from rcl_interfaces.msg import Log, ParameterEvent  # noqa: E402
from rclpy.event_handler import SubscriptionEventCallbacks  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.task import Future  # noqa: E402
from ros_helpers import Notifier, ProcessOutput, end_process, ensure_rclpy, unique_ns  # noqa: E402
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


RECORDED_TOPICS = ("/v", "/u", "/joint_states", "/rosout", "/parameter_events")


class Sink(Node):
    """Stores (value, reception time, source time) per topic, times in ns, of the topics
    under ``prefix``; ``resume`` calls the player's ``<prefix>/player/resume``.
    ``notifier`` is notified by each message and each (un)matched publisher, so that a
    test waits for them as events (:meth:`wait_until`)."""

    def __init__(self, prefix: str) -> None:
        super().__init__("play_sink", namespace=prefix)
        # KEEP_ALL: DDS acknowledges a sample once it is in the reader's history, so a
        # KEEP_LAST history would overwrite what this process's callbacks had not taken
        # yet when they fall more than its depth behind (a loaded machine, a --loop
        # that plays on): the player could not see that loss, and no test could trust
        # a sequence
        qos = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_ALL,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        self.prefix = prefix
        self.lock = threading.Lock()
        self.got: dict[str, list] = {}
        self.notifier = Notifier()
        events = SubscriptionEventCallbacks(matched=self.notifier.notify,
                                            use_default_callbacks=False)
        self.subs = {}
        for topic, cls, key in (("/v", Float64, lambda m: m.data),
                                ("/u", Float64, lambda m: m.data),
                                ("/joint_states", JointState, lambda m: m.position[0]),
                                ("/rosout", Log, lambda m: (m.name, m.msg)),
                                ("/parameter_events", ParameterEvent, lambda m: m.node)):
            self.subs[topic] = self.create_subscription(cls, prefix + topic,
                                                        self._callback(topic, key), qos,
                                                        event_callbacks=events)
        self.resume = self.create_client(Trigger, f"{prefix}/player/resume")

    def _callback(self, topic, key):
        def on_message(msg, info):
            with self.lock:
                self.got.setdefault(topic, []).append(
                    (key(msg), info["received_timestamp"], info["source_timestamp"]))
            self.notifier.notify()  # outside self.lock: a waiting predicate takes it
        return on_message

    def wait_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Until ``predicate()`` (True) or ``timeout`` s (its last value), checked after
        each message, match, reply (:meth:`call_resume`) and line of a player run."""
        return self.notifier.wait_until(predicate, timeout)

    def call_resume(self) -> Future:
        """``~/resume`` called; the future notifies :attr:`notifier` when it is done."""
        future = self.resume.call_async(Trigger.Request())
        future.add_done_callback(self.notifier.notify)
        return future

    def reset(self) -> None:
        with self.lock:
            self.got = {}

    def values(self, topic: str) -> list:
        with self.lock:
            return [item[0] for item in self.got.get(topic, [])]

    def ros_args(self) -> list[str]:
        """The player's ``--ros-args``: its node in this namespace, the bag's topics
        remapped into it."""
        args = ["--ros-args", "-r", f"__ns:={self.prefix}"]
        for topic in RECORDED_TOPICS:
            args += ["-r", f"{topic}:={self.prefix}{topic}"]
        return args


@pytest.fixture
def sink():
    """A sink of its own for each test, in a namespace no other test uses."""
    ensure_rclpy()  # once per pytest process, shared with the other ROS tests
    node = Sink(unique_ns("play"))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    yield node
    executor.shutdown()
    node.destroy_node()
    thread.join(timeout=5)
    assert not thread.is_alive(), "the sink's executor did not stop"


def _env() -> dict[str, str]:
    env = os.environ.copy()
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


PLAYER = [sys.executable, "-m", "hyst_vsc_ros.commands.play"]


def run_player(bag: Path, *args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    """The player on its own (for the error cases: it exits before playing)."""
    return subprocess.run([*PLAYER, str(bag), *args], cwd=REPO, env=_env(),
                          capture_output=True, text=True, timeout=timeout)


class PlayerRun:
    """The player as a subprocess whose stderr is read as it comes (a thread,
    :class:`ros_helpers.ProcessOutput`), so that a test can wait for what the player says
    while it runs: each line and the exit notify ``notifier``."""

    def __init__(self, argv: list[str], notifier: Notifier | None = None) -> None:
        self.proc = subprocess.Popen(argv, cwd=REPO, env=_env(), stderr=subprocess.PIPE)
        self.args = argv
        self.out = ProcessOutput(self.proc, self.proc.stderr, notifier=notifier)

    def err(self) -> str:
        """stderr so far (a snapshot: it does not wait, so it may be used in a predicate)."""
        return self.out.text()

    @property
    def running(self) -> bool:
        """Not exited, or exited with stderr still to read (:attr:`ProcessOutput.ended`)."""
        return not self.out.ended.is_set()

    def send_signal(self, sig: int) -> None:
        self.proc.send_signal(sig)

    def wait(self, timeout: float) -> tuple[int, str]:
        """The exit code and all of stderr, once the player has exited (at most
        ``timeout`` s, else ``subprocess.TimeoutExpired``)."""
        code = self.proc.wait(timeout=timeout)
        assert self.out.ended.wait(timeout), "the player's stderr was not read to its end"
        return code, self.err()

    def end(self) -> None:
        """SIGTERM, then SIGKILL (:func:`ros_helpers.end_process`); stderr read to its end."""
        end_process(self.proc)
        self.wait(30)


#: What the player says once it has been resumed, and when the reply to the call was
#: dropped by the middleware (nodes.player_node, Resume).
RESUMED = "player: resumed by a call of "
REPLY_LOST = "could not be sent (the middleware had not matched the caller's reply reader"


@contextlib.contextmanager
def started_paused(sink: Sink, bag: Path, *args: str,
                   topics: tuple[str, ...] = ("/v", "/u", "/joint_states")
                   ) -> Iterator[PlayerRun]:
    """The player, started paused and resumed once its publishers of ``topics`` and this
    side's readers have matched each other (then no message is lost to discovery);
    killed on the way out if it is still running, whatever happened.

    A match has two sides: that this side's reader sees the player's writer does not
    mean the writer has matched the reader yet, and a VOLATILE writer sends nothing to
    a reader it has not matched (a run under load lost the first 138 messages so).  So
    the player is asked to wait for its subscribers (``--wait-for-subscribers``, the
    writer's side) before it pauses, and this side waits for its readers' side.

    That it resumed is what the player says on stderr, not the reply to the call: the
    middleware drops a reply whose caller the server's side has not matched yet, though
    the request was served (nodes.player_node, Resume).  So the call must be answered
    with success, or the player must say that it could not answer it."""
    # the player's node also has its own /rosout and /parameter_events publishers
    need = {t: sink.subs[t].get_publisher_count() + (2 if t in ("/rosout",
            "/parameter_events") else 1) for t in topics}
    run = PlayerRun([*PLAYER, str(bag), "--wait-for-subscribers", "30", "--start-paused",
                     *args, *sink.ros_args()], sink.notifier)
    try:
        deadline = time.monotonic() + 30
        matched = sink.wait_until(lambda: not run.running or all(
            sink.subs[t].get_publisher_count() >= n for t, n in need.items()), 30)
        assert run.running, run.err()
        assert matched, "the player's publishers never matched"
        assert sink.resume.wait_for_service(timeout_sec=30)
        future = sink.call_resume()
        done = sink.wait_until(
            lambda: RESUMED in run.err() and (future.done() or REPLY_LOST in run.err()),
            deadline - time.monotonic())
        assert done, f"the player did not say it resumed and answered:\n{run.err()}"
        assert "not every topic has a subscriber" not in run.err(), run.err()
        if future.done():
            assert future.result().success, future.result().message
        yield run
    finally:
        run.end()


def play(sink: Sink, bag: Path, *args: str, topics: tuple[str, ...] = ("/v", "/u",
         "/joint_states"), timeout: float = 60.0) -> subprocess.CompletedProcess:
    """Play ``bag`` into ``sink`` (paused start, see :func:`started_paused`) to the end."""
    with started_paused(sink, bag, *args, topics=topics) as run:
        code, err = run.wait(timeout)
    return subprocess.CompletedProcess(run.args, code, "", err)


def settle(sink: Sink, topic: str, count: int, timeout: float = 5.0) -> None:
    """Until ``topic`` has ``count`` messages; fails the test if it does not in time."""
    assert sink.wait_until(lambda: len(sink.values(topic)) >= count, timeout), (
        f"{topic}: {len(sink.values(topic))} of {count} messages after {timeout:g} s")


# ---------------------------------------------------------------------- schedule
class SimClock:
    """Simulated monotonic clock [ns]: only a sleep moves it, by exactly what it asks."""

    def __init__(self) -> None:
        self.t = 0

    def __call__(self) -> int:
        return self.t

    def sleep(self, seconds: float) -> None:
        self.t += round(seconds * 1e9)


class NotingPublisher:
    """Stands in for an rclpy publisher: notes (simulated time, CDR bytes) per publish."""

    def __init__(self, clock: SimClock) -> None:
        self.clock = clock
        self.sent: list[tuple[int, bytes]] = []

    def publish(self, data: bytes) -> None:
        self.sent.append((self.clock.t, data))


@pytest.mark.parametrize(("rate", "start_offset", "fast"),
                         [(1.0, 0.0, False), (2.0, 0.0, False), (0.5, 0.4, False),
                          (1.0, 0.0, True)])
def test_the_player_publishes_each_message_when_due(bag, rate, start_offset, fast):
    """Player.play_once against a simulated clock: message k (log time t_k) goes out at
    (t_k - origin) / rate after the start, origin = first log time + start offset; with
    ``fast``, at once but for a 1 ms pause after every FAST_BATCH messages."""
    from rclpy.serialization import deserialize_message

    from hyst_vsc_ros.io.bag import open_bag
    from hyst_vsc_ros.nodes.player_node import FAST_BATCH, FAST_PAUSE_S, Player, PlayerOptions

    ensure_rclpy()
    clock = SimClock()
    reader = open_bag(bag)
    player = Player(reader, PlayerOptions(log=bag, rate=rate, start_offset=start_offset,
                                          fast=fast))
    try:
        assert player.topics == ["/v", "/u", "/joint_states"]  # no ROS topics by default
        fakes = {t: NotingPublisher(clock) for t in player.topics}
        player.publishers_by_topic.update(fakes)
        origin = T0 + round(start_offset * 1e9)
        count = player.play_once(clock=clock, sleep=clock.sleep)
    finally:
        player.destroy_node()
    kept = [k for k in range(N) if v_time(k) >= origin]
    v_sent = fakes["/v"].sent
    u_sent = fakes["/u"].sent
    assert [deserialize_message(d, Float64).data for _, d in v_sent] == [
        v_value(k) for k in kept]
    assert [deserialize_message(d, Float64).data for _, d in u_sent] == [
        -v_value(k) for k in kept]
    assert count == 2 * len(kept) + len([k for k in kept if k % 10 == 0])
    if not fast:
        assert [t for t, _ in v_sent] == [round((v_time(k) - origin) / rate) for k in kept]
        assert [t for t, _ in u_sent] == [round((v_time(k) + 500_000 - origin) / rate)
                                          for k in kept]
    else:  # every message at once, with a pause after each batch of the file order
        order = sorted((t, name) for name, f in fakes.items() for t, _ in f.sent)
        pauses = [round(i // FAST_BATCH * FAST_PAUSE_S * 1e9) for i in range(count)]
        assert [t for t, _ in order] == pauses


# ---------------------------------------------------------------------- delivery
@pytest.mark.parametrize("rate", [1.0, 2.0])
def test_replay_delivers_every_message_in_order(bag, sink, rate):
    out = play(sink, bag, "--rate", str(rate))
    assert out.returncode == 0, out.stderr
    settle(sink, "/v", N)
    settle(sink, "/u", N)
    assert sink.values("/v") == [v_value(k) for k in range(N)]
    assert sink.values("/u") == [-v_value(k) for k in range(N)]
    settle(sink, "/joint_states", N // 10)
    assert sink.values("/joint_states") == [float(k) for k in range(0, N, 10)]
    assert f"rate {rate:g})" in out.stderr, out.stderr


def test_start_offset_skips_the_beginning(bag, sink):
    out = play(sink, bag, "--start-offset", "0.4")
    assert out.returncode == 0, out.stderr
    first = next(k for k in range(N) if v_time(k) >= T0 + 400_000_000)
    settle(sink, "/v", N - first)
    assert sink.values("/v") == [v_value(k) for k in range(first, N)]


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


def test_fast_is_complete(bag, sink):
    # exit 0: every reliable subscriber acknowledged every message (nodes.player_node,
    # "Delivery"), so all of it is in this process and only the executor may still lag.
    # That it does not wait for the recorded times: test_the_player_publishes_each_...
    out = play(sink, bag, "--fast", "--ack-timeout", "10")
    assert out.returncode == 0, out.stderr
    settle(sink, "/v", N)
    settle(sink, "/u", N)
    assert sink.values("/v") == [v_value(k) for k in range(N)]
    assert sink.values("/u") == [-v_value(k) for k in range(N)]
    assert "fast" in out.stderr


def test_ros_topics_are_skipped_unless_included(bag, sink):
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
    assert sink.wait_until(lambda: ("recorded_node", "recorded line") in sink.values("/rosout")
                and "/recorded_node" in sink.values("/parameter_events"), 10), (
        sink.values("/rosout"), sink.values("/parameter_events"))


def test_loop_repeats_until_interrupted(bag, sink):
    with started_paused(sink, bag, "--loop", "--rate", "4", "--topics", "/v",
                        topics=("/v",)) as run:
        settle(sink, "/v", int(2.5 * N), timeout=30)
        run.send_signal(signal.SIGINT)
        code, err = run.wait(20)
    assert code == 0, err
    got = sink.values("/v")
    assert len(got) >= 2.5 * N
    # every pass whole and in order, the last one cut by the signal: how many passes
    # that is depends on how soon this process got to send it (a pass takes 0.16 s)
    cycle = [v_value(k) for k in range(N)]
    passes = -(-len(got) // N)
    assert got == (cycle * passes)[:len(got)]
    assert f"({passes - 1} complete passes" in err or f"({passes} complete passes" in err, err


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
    proc = None
    try:
        # the player waits until ITS publisher has matched the reader, then pauses
        proc = subprocess.Popen([*PLAYER, str(bag), "--topics", "/v", "--fast",
                                 "--wait-for-subscribers", "60", "--start-paused",
                                 "--ack-timeout", "1", "--ros-args", "-r",
                                 f"__ns:={sink.prefix}", "-r", f"/v:={topic}"],
                                cwd=REPO, env=_env(), stderr=subprocess.PIPE, text=True)
        assert sink.resume.wait_for_service(timeout_sec=60)
        reader.send_signal(signal.SIGSTOP)
        sink.resume.call_async(Trigger.Request())
        _, err = proc.communicate(timeout=60)
    finally:
        reader.send_signal(signal.SIGCONT)
        end_process(reader)
        if proc is not None:
            end_process(proc)
            proc.communicate()
    assert proc.returncode == 3, err
    assert (f"not acknowledged within --ack-timeout 1 s, so possibly not delivered: "
            f"{topic} ({N} published, 1 subscriber(s))") in err, err


def test_ctrl_c_ends_the_wait_for_acknowledgements_at_once(bag, sink):
    """With a frozen reader the wait for its acknowledgements lasts ``--ack-timeout``
    (here far longer than this test waits): the player says it waits, and a Ctrl-C then
    ends it at once (the wait polls on the node's executor, nodes.acks), saying which
    topic may not have been delivered, and not that it was acknowledged."""
    topic = f"/v_frozen_{os.getpid()}"
    reader = subprocess.Popen([sys.executable, "-c", STOPPED_READER, topic], env=_env())
    run = None
    try:
        run = PlayerRun([*PLAYER, str(bag), "--topics", "/v", "--fast",
                         "--wait-for-subscribers", "60", "--start-paused",
                         "--ack-timeout", "3600", "--ros-args", "-r",
                         f"__ns:={sink.prefix}", "-r", f"/v:={topic}"])
        assert sink.resume.wait_for_service(timeout_sec=60)
        reader.send_signal(signal.SIGSTOP)
        sink.resume.call_async(Trigger.Request())
        waiting = "player: waiting up to 3600 s (--ack-timeout) for the subscribers"
        assert run.out.wait_for(lambda: waiting in run.err(), 60), run.err()
        run.send_signal(signal.SIGINT)
        code, err = run.wait(60)  # not the hour of the ack timeout
    finally:
        reader.send_signal(signal.SIGCONT)
        end_process(reader)
        if run is not None:
            run.end()
    assert code == 0, err
    assert f"player: stopped before every subscriber acknowledged {topic}" in err, err
    assert (f"player: published {N} messages in ") in err, err
    assert "(1 complete pass; stopped while waiting for the acknowledgements)" in err, err


def test_a_topic_without_subscriber_is_named(bag):
    topic = f"/nobody_{os.getpid()}"
    out = run_player(bag, "--topics", "/u", "--fast", "--delay", "0",
                     "--ros-args", "-r", f"/u:={topic}")
    assert out.returncode == 0, out.stderr
    assert f"player: warning: {topic} has no subscriber: its messages reached nobody" \
        in out.stderr, out.stderr


def test_a_dropped_resume_reply_is_said_and_the_player_plays(bag, sink, monkeypatch, capsys):
    """When the middleware drops the reply to ``~/resume`` (rclpy's "failed to send
    response" warning, here raised in its place), the player still resumes and says that
    the caller gets no answer; a reply that is sent is not reported as lost."""
    import warnings

    from rclpy.service import Service

    from hyst_vsc_ros.io.bag import open_bag
    from hyst_vsc_ros.nodes.player_node import Player, PlayerOptions

    def dropped(self, response, header):
        warnings.warn("failed to send response (timeout): client will not receive response",
                      RuntimeWarning, stacklevel=2)

    for drop in (True, False):
        if drop:
            monkeypatch.setattr(Service, "send_response", dropped)
        else:
            monkeypatch.undo()
        player = Player(open_bag(bag), PlayerOptions(log=bag, start_paused=True))
        client = sink.create_client(Trigger, f"{player.get_namespace().rstrip('/')}"
                                             f"/player/resume")
        result: list[bool] = []
        thread = threading.Thread(target=lambda p=player, r=result: r.append(
            p.wait_for_resume()))
        thread.start()
        try:
            assert client.wait_for_service(timeout_sec=30)
            future = client.call_async(Trigger.Request())
            future.add_done_callback(sink.notifier.notify)
            thread.join(timeout=30)
            assert not thread.is_alive(), "the call did not resume the player"
        finally:
            if thread.is_alive():  # let it end: a second call
                client.call_async(Trigger.Request())
                thread.join(timeout=30)
            player.destroy_node()
            # the client is not destroyed here, while the sink's executor spins in its
            # thread: it goes with the sink's node, after that executor has stopped
        err = capsys.readouterr().err
        assert result == [not drop]
        assert "player: resumed by a call of /player/resume" in err, err
        assert (REPLY_LOST in err) == drop, err
        if not drop:
            assert sink.wait_until(future.done, 30) and future.result().success
