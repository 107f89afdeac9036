"""Tests of the recorder node (hyst_vsc_ros.nodes.recorder_node) against live rclpy publishers.

The recorder runs as a subprocess (``python -m hyst_vsc_ros.nodes.recorder_node OUT
--ros-args ...``), exactly as ``hyst-vsc bringup --record`` starts it.  This process
publishes known sequences on the run topics at ~500 Hz and hosts fake ``plant``,
``actuator`` and ``controller`` nodes that only declare their parameters (from
``config/fig3.yaml``), so the configuration record can be checked against values derived
independently here.  Each recording has a namespace of its own (``-r __ns:=...``), so
no other process of the machine can publish into it.  The bag is read back three ways:
with the ``mcap`` library (file layout), with ``rosbags.highlevel.AnyReader`` (what
rosbag2-compatible tools see) and with our own ``open_bag``.
"""

import itertools
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import SimpleNamespace

import pytest
import yaml

rclpy = pytest.importorskip("rclpy")

from helpers import LogLines, mcap_records, ros2_schemas  # noqa: E402
from rclpy.event_handler import PublisherEventCallbacks  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from ros_helpers import (  # noqa: E402
    START_S,
    InProcess,
    Notifier,
    ProcessOutput,
    ensure_rclpy,
    exit_event,
    unique_ns,
)
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension, String  # noqa: E402

from hyst_vsc_ros import experiment, topics  # noqa: E402
from hyst_vsc_ros.io.bag import open_bag  # noqa: E402
from hyst_vsc_ros.io.playback import paced  # noqa: E402
from hyst_vsc_ros.io.runlog import CONFIG_RECORD  # noqa: E402
from hyst_vsc_ros.nodes.messages import header_stamp_ns  # noqa: E402
from hyst_vsc_ros.offline import Run  # noqa: E402

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[1]
FIG3 = REPO / "config" / "fig3.yaml"
RATE_HZ = 500.0
RUN_TOPICS = ["/" + t for t in topics.TYPES]


# ---------------------------------------------------------------------- helpers
def _env() -> dict[str, str]:
    env = os.environ.copy()
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


@pytest.fixture(scope="module")
def ros():
    """rclpy in this process, with an executor spinning in a background thread."""
    ensure_rclpy()  # once per pytest process, shared with the other ROS tests
    executor = SingleThreadedExecutor()
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    yield executor
    executor.shutdown()
    thread.join(timeout=5)


class Recorder:
    """The recorder subprocess; its output is read as it comes (and copied to a file),
    so that a test waits for a line of it as an event."""

    def __init__(self, out: Path, *args: str, ros_args: tuple[str, ...] = ()) -> None:
        self.out = out
        self.log = out.parent / f"{out.name}.stderr"
        cmd = [sys.executable, "-m", "hyst_vsc_ros.nodes.recorder_node", str(out),
               "--progress-period", "0.5", *args, "--ros-args", "--log-level", "info",
               *ros_args]
        self.proc = subprocess.Popen(cmd, cwd=REPO, env=_env(), stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT)
        self.output = ProcessOutput(self.proc, self.proc.stdout, self.log)
        self.wait_for("recorder: recording")

    def text(self) -> str:
        return self.output.text()

    def wait_for(self, needle: str, timeout: float = 30.0) -> None:
        self.output.wait_for(lambda: needle in self.output.text(), timeout)
        assert needle in self.text() or self.proc.poll() is None, \
            f"recorder exited:\n{self.text()}"
        assert needle in self.text(), f"no {needle!r} in:\n{self.text()}"

    def counts(self) -> dict[str, int]:
        """Messages per topic in the recorder's latest progress line (every 0.5 s)."""
        lines = [ln for ln in self.text().splitlines()
                 if ln.startswith("recorder: ") and " messages in " in ln]
        if not lines:
            return {}
        inside = lines[-1].rsplit("(", 1)[-1].rstrip(")")
        return {name: int(n) for name, n in
                (item.rsplit(" ", 1) for item in inside.split(", ") if " " in item)}

    def wait_counts(self, at_least: dict[str, int], timeout: float = 30.0) -> dict[str, int]:
        """Wait until the recorder has written ``at_least`` messages of each topic."""
        def enough() -> bool:
            return all(self.counts().get(t, 0) >= n for t, n in at_least.items())

        self.output.wait_for(enough, timeout)
        assert enough() or self.proc.poll() is None, f"recorder exited:\n{self.text()}"
        assert enough(), f"{self.counts()} < {at_least}"
        return self.counts()

    def stop(self, sig: int = signal.SIGINT, timeout: float = 20.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            return self.proc.wait(timeout)
        finally:
            self.output.ended.wait(timeout)  # its output read to the end


def _qos(depth: int) -> QoSProfile:
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


class Publisher:
    """Publishes step k of a known sequence on all five run topics; its node spins in
    ``ros`` (the matched events: :meth:`wait_matched`)."""

    def __init__(self, ros: SingleThreadedExecutor, namespace: str = "/") -> None:
        self.node = Node("test_publisher", namespace=namespace)
        self.ros = ros
        self.notifier = Notifier()
        events = PublisherEventCallbacks(matched=self.notifier.notify,
                                         use_default_callbacks=False)

        def make(*args):
            return self.node.create_publisher(*args, event_callbacks=events)

        self.pubs = {
            "/joint_states": make(JointState, topics.JOINT_STATES, _qos(topics.DEPTH_CONTROL)),
            "/v": make(Float64, topics.V, _qos(topics.DEPTH_CONTROL)),
            "/u": make(Float64, topics.U, _qos(topics.DEPTH_CONTROL)),
            "/controller/diagnostics": make(Float64MultiArray, topics.CONTROLLER_DIAGNOSTICS,
                                            _qos(topics.DEPTH_DIAGNOSTICS)),
            "/actuator/state": make(Float64MultiArray, topics.ACTUATOR_STATE,
                                    _qos(topics.DEPTH_DIAGNOSTICS)),
            "/plant/diagnostics": make(Float64MultiArray, topics.PLANT_DIAGNOSTICS,
                                       _qos(topics.DEPTH_DIAGNOSTICS)),
        }
        self.sent = {t: 0 for t in self.pubs}
        self.sent_ns: dict[str, list[int]] = {}  # wall time just before each publish
        ros.add_node(self.node)

    def wait_matched(self, recorder: Recorder, timeout: float = 20.0) -> None:
        """Until both sides matched: this side sees the subscriptions, and the recorder
        says its readers see every publisher (data sent earlier would be dropped)."""
        assert self.notifier.wait_until(
            lambda: all(p.get_subscription_count() > 0 for p in self.pubs.values()),
            timeout), "the recorder never subscribed"
        recorder.wait_for("ready: every run topic has a matched publisher", timeout)

    def publish_step(self, k: int) -> None:
        for topic, pub in self.pubs.items():
            msg = message(topic, k)
            self.sent_ns.setdefault(topic, []).append(time.time_ns())  # wall clock
            pub.publish(msg)
            self.sent[topic] += 1

    def run(self, n: int, rate: float = RATE_HZ, start: int = 0) -> None:
        for k in paced(range(start, start + n), lambda k: round((k - start) * 1e9 / rate),
                       0, 1.0):  # step k at (k - start) / rate s, as the player paces
            self.publish_step(k)

    def destroy(self) -> None:
        self.ros.remove_node(self.node)
        self.node.destroy_node()


@contextmanager
def recording(ros: SingleThreadedExecutor, out: Path, ns: str,
              config_timeout: str) -> Iterator[tuple[Recorder, Publisher]]:
    """The recorder in ``ns`` and a publisher of the run topics, matched; killed and
    destroyed after the block."""
    rec = Recorder(out, "--config-timeout", config_timeout, ros_args=("-r", f"__ns:={ns}"))
    pub = Publisher(ros, namespace=ns)
    try:
        pub.wait_matched(rec)
        yield rec, pub
    finally:
        rec.stop(signal.SIGKILL)
        pub.destroy()


def stamp(k: int) -> tuple[int, int]:
    return 1000 + k // 7, (k * 123_457) % 1_000_000_000


def message(topic: str, k: int):
    """Step k of the known sequence on ``topic`` (rclpy message)."""
    if topic == "/joint_states":
        msg = JointState(name=[topics.JOINT_NAME], position=[0.01 * k], velocity=[-0.5 * k],
                         effort=[k + 0.25])
        msg.header.stamp.sec, msg.header.stamp.nanosec = stamp(k)
        msg.header.frame_id = f"f{k % 3}"
        return msg
    if topic == "/v":
        return Float64(data=0.25 * k - 10.0)
    if topic == "/u":
        return Float64(data=1.0 / (k + 1))
    if topic == "/controller/diagnostics":
        n = len(topics.CONTROLLER_DIAG_FIELDS)
        msg = Float64MultiArray(data=[k + j / 16 for j in range(n)])
        msg.layout.dim = [MultiArrayDimension(label=",".join(topics.CONTROLLER_DIAG_FIELDS),
                                              size=n, stride=n)]
        return msg
    return Float64MultiArray(data=[float(k), -float(k), 1.0, 0.0])


def values(topic: str, msg) -> tuple:
    """What identifies step k, for rclpy, rosbags and mcap_ros2 messages alike."""
    if topic == "/joint_states":
        return (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id,
                list(msg.name), list(msg.position), list(msg.velocity), list(msg.effort))
    if topic in ("/v", "/u"):
        return (msg.data,)
    labels = [d.label for d in msg.layout.dim]
    return (labels, [float(x) for x in msg.data])


def expected(topic: str, n: int) -> list[tuple]:
    return [values(topic, message(topic, k)) for k in range(n)]


class FakeNode(Node):
    """A run node that only declares its parameters (values of config/fig3.yaml)."""

    def __init__(self, kind: str, params: dict, namespace: str = "/") -> None:
        super().__init__(kind, namespace=namespace)
        for name in experiment.NODE_PARAMS[kind]:
            self.declare_parameter(name, params.get(name, experiment.SPECS[name].default))
        self.get_logger().info(f"fake {kind} up")


class StatusListener(Node):
    """Collects the recorder's ``~/status`` messages (JSON)."""

    def __init__(self, topic: str) -> None:
        super().__init__("status_listener")
        self.got: list[dict] = []
        qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(String, topic, lambda m: self.got.append(json.loads(m.data)),
                                 qos)


def mcap_path(bag: Path) -> Path:
    return bag / f"{bag.name}_0.mcap"


# ---------------------------------------------------------------------- unit
def test_header_stamp_is_read_from_the_cdr_bytes():
    from rclpy.serialization import serialize_message

    msg = message("/joint_states", 12345)
    data = serialize_message(msg)
    sec, nsec = stamp(12345)
    assert header_stamp_ns(data, -1) == sec * 1_000_000_000 + nsec
    zero = JointState()
    assert header_stamp_ns(serialize_message(zero), 42) == 42  # unset stamp: fallback
    assert header_stamp_ns(b"\x00\x01\x00\x00", 7) == 7  # too short


# ---------------------------------------------------------------------- SIGINT, full check
@pytest.fixture(scope="module")
def recorded(ros, tmp_path_factory):
    """One recording: fake nodes appear after the recorder started, 300 steps, a
    parameter change, then SIGINT."""
    tmp = tmp_path_factory.mktemp("rec")
    out = tmp / "run"
    run = Run.from_file(FIG3)
    ns = unique_ns("rec")
    rec = Recorder(out, "--config-timeout", "30", ros_args=("-r", f"__ns:={ns}"))
    nodes = {}
    pub = Publisher(ros, namespace=ns)
    status = StatusListener(f"{ns}/recorder/status")
    ros.add_node(status)
    try:
        for kind in ("plant", "actuator", "controller"):
            nodes[kind] = FakeNode(kind, run.params[kind], namespace=ns)
            ros.add_node(nodes[kind])
        pub.wait_matched(rec)
        pub.run(300)
        rec.wait_for(f"wrote {CONFIG_RECORD}")
        before = rec.wait_counts({ns + t: 300 for t in RUN_TOPICS})["/parameter_events"]
        result = nodes["controller"].set_parameters([Parameter("lambda", value=5.0)])
        assert result[0].successful
        rec.wait_counts({"/parameter_events": before + 1})  # the change is written
        code = rec.stop(signal.SIGINT)
        stopped_ns = time.time_ns()
    finally:
        rec.stop(signal.SIGKILL)
        pub.destroy()
        for node in [*nodes.values(), status]:
            ros.remove_node(node)
            node.destroy_node()
    return {"out": out, "code": code, "sent": dict(pub.sent), "log": rec.text(), "run": run,
            "status": list(status.got), "ns": ns, "sent_ns": dict(pub.sent_ns),
            "stopped_ns": stopped_ns}


def test_sigint_finalizes_a_complete_bag(recorded):
    assert recorded["code"] == 0, recorded["log"]
    out = recorded["out"]
    assert (out / "metadata.yaml").is_file()
    assert "recorder: wrote" in recorded["log"]
    assert "messages in" in recorded["log"]  # progress lines
    bag = open_bag(out)
    assert not bag.recovered
    ns = recorded["ns"]
    assert set(bag.topics()) == {*(ns + t for t in RUN_TOPICS), "/parameter_events", "/rosout"}
    for topic in RUN_TOPICS:
        assert bag.topics()[ns + topic].count == recorded["sent"][topic] == 300


def test_status_topic_says_ready_once_every_publisher_matched(recorded):
    states = recorded["status"]
    assert states, "no /recorder/status message"
    last = states[-1]  # TRANSIENT_LOCAL: a late subscriber gets the latest one first
    assert last["ready"] is True
    assert {recorded["ns"] + t for t in RUN_TOPICS} <= set(last["matched"])
    assert last["unmatched"] == [] and last["pending"] == []
    assert last["config_revision"] == 1
    assert "ready: every run topic has a matched publisher" in recorded["log"]


def test_mcap_layout_is_rosbag2s(recorded):
    out = recorded["out"]
    header, summary, records = mcap_records(mcap_path(out))
    assert header.profile == "ros2"
    ros2_schemas(summary)
    channels = {c.topic: c for c in summary.channels.values()}
    ns = recorded["ns"]
    for topic in RUN_TOPICS:
        channel = channels[ns + topic]
        assert channel.message_encoding == "cdr"
        assert summary.schemas[channel.schema_id].name == topics.TYPES[topic[1:]]
        qos = yaml.safe_load(channel.metadata["offered_qos_profiles"])
        # what our publisher offers, as discovery reports it (Jazzy: history unknown)
        assert len(qos) == 1
        assert qos[0]["reliability"] == "reliable"
        assert qos[0]["durability"] == "volatile"
        assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
    rosout_qos = yaml.safe_load(channels["/rosout"].metadata["offered_qos_profiles"])
    assert rosout_qos[0]["durability"] == "transient_local"
    assert rosout_qos[0]["lifespan"] == {"sec": 10, "nsec": 0}
    names = [r.name for r in records]
    assert names.count("rosbag2") == 2
    final = yaml.safe_load(records[-1].metadata["serialized_metadata"])
    assert final["message_count"] == summary.statistics.message_count
    assert CONFIG_RECORD in names
    stats = summary.statistics
    for topic in RUN_TOPICS:
        assert stats.channel_message_counts[channels[ns + topic].id] == 300
    assert stats.message_count == sum(stats.channel_message_counts.values())
    assert len(summary.chunk_indexes) >= 2


def test_rosbags_anyreader_sees_what_was_published(recorded):
    from rosbags.highlevel import AnyReader

    seen: dict[str, list] = {}
    base = {recorded["ns"] + t: t for t in RUN_TOPICS}
    with AnyReader([recorded["out"]]) as reader:
        for conn, _t, raw in reader.messages():
            if conn.topic in base:
                msg = reader.deserialize(raw, conn.msgtype)
                topic = base[conn.topic]
                seen.setdefault(topic, []).append(values(topic, msg))
    for topic in RUN_TOPICS:
        assert seen[topic] == expected(topic, 300), topic


def test_open_bag_values_and_timestamps(recorded):
    bag = open_bag(recorded["out"])
    ns = recorded["ns"]
    for topic in RUN_TOPICS:
        items = list(bag.messages([ns + topic]))
        assert [values(topic, m.message) for m in items] == expected(topic, 300)
        logs = [m.log_time_ns for m in items]
        assert all(b > a for a, b in itertools.pairwise(logs))
        if topic == "/joint_states":
            for k, m in enumerate(items):
                sec, nsec = stamp(k)
                assert m.publish_time_ns == sec * 1_000_000_000 + nsec
        else:
            assert all(m.publish_time_ns == m.log_time_ns for m in items)
    # receive times are the wall clock of reception: each message is logged after this
    # process published it and before the recorder had stopped (not its stamp, not the
    # publication's schedule: how closely they follow it is the machine's, not asserted)
    for topic in RUN_TOPICS:
        logs = [m.log_time_ns for m in bag.messages([ns + topic])]
        sent = recorded["sent_ns"][topic]
        assert len(logs) == len(sent)
        assert all(s <= t <= recorded["stopped_ns"] for s, t in zip(sent, logs, strict=True))


def test_config_record_has_the_true_parameters(recorded):
    bag = open_bag(recorded["out"])
    meta = bag.metadata()[CONFIG_RECORD]
    assert meta["kind"] == "ros"
    config = json.loads(meta["config"])
    run: Run = recorded["run"]
    assert set(run.effective_config()) <= set(config)
    for kind in ("plant", "actuator", "controller"):
        want = {n: run.value(kind, n) for n in experiment.NODE_PARAMS[kind]}
        assert config["params"][kind] == want, kind
    assert config["params"]["controller"]["lambda"] == 7.0  # the value at start
    assert config["true_hysteresis"] == run.true_hysteresis().as_dict()
    nominal = experiment.hysteresis_nominal(run.params["actuator"]).as_dict()
    assert config["true_hysteresis"] != nominal  # seed 1: drawn from the box
    truth = experiment.true_plant(run.params["plant"]).params()
    assert config["true_plant"] == pytest.approx(truth, rel=0, abs=0)
    assert config["x0"] == [1.0, 0.0]
    assert config["missing_nodes"] == []
    assert config["namespace"] == recorded["ns"]
    assert config["revision"] == 1
    assert "use_sim_time" in config["ros_params_extra"]["controller"]
    assert config["recorder_start_time_ns"] < bag.start_ns


def test_parameter_change_and_rosout_are_recorded(recorded):
    bag = open_bag(recorded["out"])
    changes = [
        (m.message.node, p.name, p.value.double_value)
        for m in bag.messages(["/parameter_events"])
        for p in m.message.changed_parameters
    ]
    ns = recorded["ns"]
    assert (f"{ns}/controller", "lambda", 5.0) in changes
    logs = [(m.message.name, m.message.msg, m) for m in bag.messages(["/rosout"])]
    logger = f"{ns[1:]}.controller"  # the logger of node <ns>/controller
    assert any(name == logger and text == "fake controller up" for name, text, _ in logs)
    for _, _, m in logs:  # Log.stamp is the publish time
        st = m.message.stamp
        assert m.publish_time_ns == st.sec * 1_000_000_000 + st.nanosec


# ---------------------------------------------------------------------- SIGTERM, namespace
def test_sigterm_finalizes_and_namespace_and_config_timeout(ros, tmp_path):
    out = tmp_path / "ns_run"
    ns = unique_ns("t_ns")
    with recording(ros, out, ns, "0.5") as (rec, pub):
        pub.run(100)
        rec.wait_for(f"wrote {CONFIG_RECORD}")
        rec.wait_counts({ns + t: 100 for t in RUN_TOPICS})
        code = rec.stop(signal.SIGTERM)
    assert code == 0, rec.text()
    assert f"no parameters from {ns}/plant, {ns}/actuator, {ns}/controller" in rec.text()
    assert (out / "metadata.yaml").is_file()
    bag = open_bag(out)
    assert not bag.recovered
    for topic in RUN_TOPICS:
        assert bag.topics()[ns + topic].count == 100
    config = json.loads(bag.metadata()[CONFIG_RECORD]["config"])
    assert config["namespace"] == ns
    assert config["missing_nodes"] == ["plant", "actuator", "controller"]
    assert config["params"] == {} and "true_hysteresis" not in config
    items = list(bag.messages([ns + "/v"]))
    assert [values("/v", m.message) for m in items] == expected("/v", 100)


def test_an_exciter_spec_after_the_config_record_rewrites_it(ros, tmp_path):
    """The exciter's latched spec (``exciter/excitation``) goes into the configuration
    even when it comes after the record was written (revision 2); one that is not a
    JSON object is ignored with a warning."""
    out = tmp_path / "exc"
    ns = unique_ns("t_exc")
    rec = Recorder(out, "--config-timeout", "0", ros_args=("-r", f"__ns:={ns}"))
    node = Node("exciter", namespace=ns)
    ros.add_node(node)  # its matched events
    matched = Notifier()
    spec = {"duration": 0.5, "seed": 3, "rate_hz": 1000.0}
    try:
        rec.wait_for(f"wrote {CONFIG_RECORD} (revision 1")
        pub = node.create_publisher(String, "exciter/excitation", QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL), event_callbacks=PublisherEventCallbacks(
                matched=matched.notify, use_default_callbacks=False))
        assert matched.wait_until(lambda: pub.get_subscription_count() > 0, 20), rec.text()
        pub.publish(String(data="[1, 2]"))
        rec.wait_for("ignoring an excitation spec that is not a JSON object")
        pub.publish(String(data=json.dumps(spec)))
        rec.wait_for(f"wrote {CONFIG_RECORD} (revision 2")
        code = rec.stop(signal.SIGINT)
    finally:
        rec.stop(signal.SIGKILL)
        ros.remove_node(node)
        node.destroy_node()
    assert code == 0, rec.text()
    config = json.loads(open_bag(out).metadata()[CONFIG_RECORD]["config"])
    assert config["revision"] == 2 and config["excitation"] == spec


# ---------------------------------------------------------------------- SIGKILL
def _on_disk(out: Path, names: list[str]) -> int:
    """The fewest messages of ``names`` an unfinished bag holds now (its closed chunks,
    as open_bag recovers them)."""
    try:
        counts = open_bag(out).topics()
    except Exception:  # nothing readable yet
        return 0
    return min(counts[n].count if n in counts else 0 for n in names)


def test_sigkill_leaves_a_prefix_that_reads_back(ros, tmp_path):
    """What the recorder has put on disk (chunks close every --flush-period s) survives a
    SIGKILL; what came after is a valid prefix of the rest or lost.  The kill comes once
    the first 600 steps are on disk (a condition: how far a loaded recorder lags behind
    the publisher is the machine's), in the middle of 100 more."""
    out = tmp_path / "killed"
    ns = unique_ns("kill")
    names = [ns + t for t in RUN_TOPICS]
    with recording(ros, out, ns, "0") as (rec, pub):
        pub.run(600)  # 1.2 s
        # looked at at each of its progress lines (every 0.5 s), as the chunks close
        assert rec.output.wait_for(lambda: _on_disk(out, names) >= 600, 30.0), rec.text()
        pub.run(100, start=600)
        rec.stop(signal.SIGKILL)
        pub.run(100, start=700)  # still publishing while it is dead
    assert rec.proc.returncode == -signal.SIGKILL
    assert not (out / "metadata.yaml").exists()
    bag = open_bag(out)
    assert bag.recovered
    assert bag.notes and str(mcap_path(out)) in bag.notes[0]
    total = 0
    for topic in RUN_TOPICS:
        got = [values(topic, m.message) for m in bag.messages([ns + topic])]
        n = len(got)
        total += n
        # all valid and in order: exactly the first n messages published
        assert got == expected(topic, n), topic
        assert 600 <= n < pub.sent[topic]  # what was on disk is kept; not what came later
    assert total >= len(RUN_TOPICS) * 600, total
    assert CONFIG_RECORD in bag.metadata()


# ---------------------------------------------------------------------- the real actuator
def test_ros_log_of_the_real_actuator_resimulates_exactly(ros, tmp_path):
    """Recorder + the real actuator node (config/fig3.yaml): ``resim --actuator`` on that
    ROS log reproduces every recorded u exactly, including a rejected NaN input."""
    from hyst_vsc_ros.studies.resim import resim_actuator

    out = tmp_path / "act"
    run = Run.from_file(FIG3)
    ns = unique_ns("act")
    rec = Recorder(out, "--config-timeout", "30", ros_args=("-r", f"__ns:={ns}"))
    # wall clock (no plant publishes /clock here); wait_for_recorder: the actuator opens
    # its input only once u and actuator/state have matched the recorder and the plant
    actuator = subprocess.Popen(
        [sys.executable, "-m", "hyst_vsc_ros.nodes.actuator_node", "--ros-args",
         "-r", f"__ns:={ns}", "--params-file", str(FIG3), "-p", "clock:=wall",
         "-p", "wait_for_recorder:=true"],
        cwd=REPO, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    nodes = {k: FakeNode(k, run.params[k], namespace=ns) for k in ("plant", "controller")}
    # the plant's readers of the actuator's outputs: what the actuator's start gate
    # waits for, and a count of what the actuator published
    got: dict[str, int] = {topics.U: 0, topics.ACTUATOR_STATE: 0}
    notifier = Notifier()  # each count, match and the actuator's exit
    actuator_ended = exit_event(actuator, notifier)

    def count(topic: str):
        def on_message(msg) -> None:
            got[topic] += 1
            notifier.notify()
        return on_message

    nodes["plant"].create_subscription(Float64, topics.U, count(topics.U),
                                       _qos(topics.DEPTH_CONTROL))
    nodes["plant"].create_subscription(Float64MultiArray, topics.ACTUATOR_STATE,
                                       count(topics.ACTUATOR_STATE),
                                       _qos(topics.DEPTH_DIAGNOSTICS))
    for node in nodes.values():
        ros.add_node(node)
    pub = Node("test_v_publisher", namespace=ns)
    v_pub = pub.create_publisher(Float64, topics.V, _qos(topics.DEPTH_CONTROL),
                                 event_callbacks=PublisherEventCallbacks(
                                     matched=notifier.notify, use_default_callbacks=False))
    ros.add_node(pub)
    inputs = [2.5 * math.sin(k / 25.0) * (1 + k / 200.0) for k in range(400)]
    inputs[150] = float("nan")
    try:
        for topic in ("/v", "/u", "/actuator/state"):  # once the actuator has started
            rec.wait_for(f"{ns}{topic}: publisher matched", START_S)
        # the actuator subscribes v only once its outputs reach the recorder and the plant
        def input_open() -> bool:
            return v_pub.get_subscription_count() >= 2 and got[topics.ACTUATOR_STATE] >= 1

        notifier.wait_until(lambda: input_open() or actuator_ended.is_set(), START_S)
        assert input_open() or actuator.poll() is None, "the actuator exited"
        assert input_open(), "the actuator never opened its input"
        period_ns = round(1e9 / RATE_HZ)
        for k in paced(range(len(inputs)), lambda k: k * period_ns, 0, 1.0):
            v_pub.publish(Float64(data=inputs[k]))
        # every output published (399 u: none for the NaN; 400 rows after the initial one)
        assert notifier.wait_until(
            lambda: got[topics.U] >= 399 and got[topics.ACTUATOR_STATE] >= 401, 30), got
        rec.wait_for(f"wrote {CONFIG_RECORD}")
        # what reached this process's readers has not necessarily reached the recorder's
        # (another process, slower on a loaded machine): its own counts, then the stop
        rec.wait_counts({f"{ns}/v": 400, f"{ns}/u": 399, f"{ns}/actuator/state": 401})
        assert rec.stop(signal.SIGINT) == 0, rec.text()
        actuator.send_signal(signal.SIGINT)
        assert actuator.wait(20) == 0
    finally:
        if actuator.poll() is None:
            actuator.kill()
        rec.stop(signal.SIGKILL)
        ros.remove_node(pub)
        pub.destroy_node()
        for node in nodes.values():
            ros.remove_node(node)
            node.destroy_node()
    bag = open_bag(out)
    assert bag.topics()[ns + "/v"].count == 400
    assert bag.topics()[ns + "/u"].count == 399  # no u for the NaN
    assert bag.topics()[ns + "/actuator/state"].count == 401  # the initial state, then one a v
    config = json.loads(bag.metadata()[CONFIG_RECORD]["config"])
    assert config["true_hysteresis"] == run.true_hysteresis().as_dict()
    for source, steps in (("state", 401), ("topics", 399)):  # state: with the initial row
        result = resim_actuator(out, source=source)
        stats = result["comparisons"]["u"]
        assert result["kind"] == "ros" and result["initial_state"] == "config"
        assert stats["steps"] == steps, source
        assert stats["max_abs_diff"] == 0.0 and stats["differing_steps"] == 0, source
    # and the recorded outputs are those of the TRUE actuator, computed here
    actuator_model = experiment.make_actuator(run.params["actuator"])
    expected_u = [actuator_model.step(v) for v in inputs if v == v]
    assert [m.message.data for m in bag.messages([ns + "/u"])] == expected_u


# ---------------------------------------------------------------------- a node that starts slowly
def test_config_record_waits_for_a_node_that_is_there_but_not_answering_yet(tmp_path):
    """A node that is in the graph but does not answer yet -- on a cold numba cache a
    node compiles its kernels for ~15 s before it spins -- is waited for past
    ``--config-timeout`` (with one line saying so), so the first record is whole; a
    node that never came is still written without once the timeout has passed.  The
    recorder runs in this process and its clock for the timeout is given to it (the
    timeout itself is not what is tested, and a loaded machine would stretch it)."""
    from rclpy.executors import SingleThreadedExecutor

    from hyst_vsc_ros.nodes.recorder_node import RecorderNode, RecorderOptions

    ensure_rclpy()
    run = Run.from_file(FIG3)
    executor = SingleThreadedExecutor()
    made: list[Node] = []

    def spin_until(predicate, timeout: float = 30.0) -> bool:
        end = time.monotonic() + timeout
        while not predicate() and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        return predicate()

    def recorder(name: str, ns: str) -> RecorderNode:
        node = RecorderNode(RecorderOptions(out=tmp_path / name, config_timeout=1e6),
                            namespace=ns)
        made.append(node)
        executor.add_node(node)
        return node

    def fake(kind: str, ns: str, spun: bool = True) -> FakeNode:
        node = FakeNode(kind, run.params[kind], namespace=ns)
        made.append(node)
        if spun:
            executor.add_node(node)
        return node

    try:
        ns = unique_ns("slow")
        rec = recorder("slow", ns)
        for kind in ("plant", "actuator"):
            fake(kind, ns)
        controller = fake("controller", ns, spun=False)  # there, but not spinning yet
        fqn = f"{ns}/controller"
        assert spin_until(lambda: set(rec._remote.values()) == {"plant", "actuator"}
                          and fqn in rec._remote.starting())
        past_timeout = rec._started + 2e6
        rec._maybe_write_config(past_timeout)
        assert rec.status()["config_revision"] == 0  # not written without the controller
        assert rec._noted_starting == {fqn}
        executor.add_node(controller)  # it spins: it answers
        assert spin_until(lambda: rec.status()["config_revision"] == 1)
        executor.remove_node(rec)  # as the process does: the spin is over, then finish
        rec.finish()
        configs = [json.loads(r.metadata["config"]) for r in mcap_records(
            mcap_path(tmp_path / "slow"))[2] if r.name == CONFIG_RECORD]
        assert len(configs) == 1  # one record, whole: no revision needed
        assert configs[0]["missing_nodes"] == []
        want = {n: run.value("controller", n) for n in experiment.NODE_PARAMS["controller"]}
        assert configs[0]["params"]["controller"] == want

        # a node that never came does not hold the record up past the timeout
        ns2 = unique_ns("slow")
        rec2 = recorder("absent", ns2)
        for kind in ("plant", "actuator"):
            fake(kind, ns2)
        assert spin_until(lambda: set(rec2._remote.values()) == {"plant", "actuator"})
        rec2._maybe_write_config(rec2._started + 2e6)
        assert rec2.status()["config_revision"] == 1 and not rec2._noted_starting
        executor.remove_node(rec2)
        rec2.finish()
        config = json.loads(open_bag(tmp_path / "absent").metadata()[CONFIG_RECORD]["config"])
        assert config["missing_nodes"] == ["controller"]
        assert set(config["params"]) == {"plant", "actuator"}
    finally:
        for node in made:
            if isinstance(node, RecorderNode) and not node.bag.closed:
                node.bag.close()
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()


def test_a_node_that_does_not_answer_yet_is_named_once_and_asked_again_quietly(tmp_path):
    """A controller in the graph that does not spin yet (a cold numba cache: it builds
    its law for ~15 s) does not answer the parameter services: the recorder says so in
    one INFO line and asks again every 5 s without a warning each time (a user reads
    those as a fault), then records its parameters once it answers.  The times given to
    ``poll`` stand for the wall time of a long start (the timeout is not what is tested)."""
    from hyst_vsc_ros.nodes.recorder_node import RecorderNode, RecorderOptions

    ensure_rclpy()
    run = Run.from_file(FIG3)
    ns = unique_ns("quiet")
    rec = RecorderNode(RecorderOptions(out=tmp_path / "quiet", config_timeout=1e6),
                       namespace=ns)
    controller = FakeNode("controller", run.params["controller"], namespace=ns)
    here = InProcess(rec)  # the controller is there, not spinning
    remote = rec._remote._remote["controller"]
    log = LogLines()
    rec._remote.node = SimpleNamespace(get_logger=lambda: log,
                                       get_node_names_and_namespaces=(
                                           rec.get_node_names_and_namespaces))
    try:
        here.spin_until(lambda: remote.state == "listing")
        assert remote.state == "listing", remote.state  # asked once
        for _ in range(4):  # four timeouts, each asking again
            rec._remote.poll(remote.since + 5.5)
        assert remote.state == "listing"
        said = [(sev, text) for sev, text in log.lines if sev != "debug"]
        assert said == [("info", said[0][1])], log.lines
        assert f"waiting for the parameters of {ns}/controller" in said[0][1]
        assert rec._remote.noted() == {f"{ns}/controller"}
        here.add(controller)  # it spins: it answers

        def answered() -> bool:
            rec._remote.poll(time.monotonic())
            return "controller" in rec._remote.values()

        here.spin_until(answered)
        want = {n: run.value("controller", n) for n in experiment.NODE_PARAMS["controller"]}
        assert rec._remote.values()["controller"] == want
        assert not any(sev == "warn" for sev, _ in log.lines), log.lines
    finally:
        here.close(rec.bag)
        if controller not in here.nodes:  # failed before it spun
            controller.destroy_node()


def test_a_recorder_on_sim_time_says_ready_before_the_clock_moves(tmp_path):
    """With ``use_sim_time`` its node clock is ``/clock``, which stands at 0 until the loop
    starts; the loop (``wait_for_recorder``) waits for the recorder's ``ready``: its
    periodic work runs on wall time, so it says ready all the same."""
    from hyst_vsc_ros.nodes.messages import message_class
    from hyst_vsc_ros.nodes.recorder_node import RecorderNode, RecorderOptions

    ensure_rclpy()
    ns = unique_ns("simrec")
    rec = RecorderNode(RecorderOptions(out=tmp_path / "simrec"), namespace=ns,
                       parameter_overrides=[Parameter("use_sim_time", value=True)])
    pub = Node("test_publisher", namespace=ns)
    pubs = [pub.create_publisher(message_class(kind), t, _qos(topics.DEPTH_CONTROL))
            for t, kind in topics.TYPES.items()]
    listener = StatusListener(f"{ns}/recorder/status")
    here = InProcess(rec, pub, listener)
    try:
        assert rec.get_clock().now().nanoseconds == 0  # no /clock: time stands still
        assert here.spin_until(lambda: any(s.get("ready") for s in listener.got)), \
            rec.status()
        assert len(pubs) == len(topics.TYPES)
    finally:
        here.close(rec.bag)
