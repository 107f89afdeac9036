"""Benchmark: how fast can the recorder node record a run without losing messages?

Usage::

    python bench/bench_recorder.py [--rates 1000 2000 5000 10000] [--duration 3]

For every rate R, a publisher process publishes the five run topics (``joint_states``,
``v``, ``u``, ``controller/diagnostics``, ``actuator/state``, with the shapes and QoS of
a real run: RELIABLE, KEEP_LAST 10 / 100) at R Hz each, i.e. 5 R messages per second,
for ``--duration`` seconds; twice:

1. into the recorder (``python -m hyst_vsc_ros.nodes.recorder_node``), stopped with
   SIGINT afterwards; the bag is read back and its messages counted;
2. into a plain rclpy subscriber process that only counts what it receives (raw, the
   same executor as the recorder, chosen by ``HYST_VSC_EXECUTOR``, no writing): the
   baseline of what rclpy itself sustains here.

Printed per rate: messages sent (and the rate the publisher achieved), recorded, lost,
counted by the baseline, lost, and recorded/counted; then the highest rate recorded
without loss.  No assertions: the numbers go into ``docs/benchmarks.md`` (Recorder).

Each run uses ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and its own ``ROS_DOMAIN_ID``.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a script from a source checkout
    sys.path.insert(0, str(REPO))

PUBLISHER = textwrap.dedent("""
    import json, sys, time
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy, DurabilityPolicy
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray
    from hyst_vsc_ros import topics

    rate, duration = float(sys.argv[1]), float(sys.argv[2])
    rclpy.init()
    node = Node("bench_publisher")
    def qos(depth):
        return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
    js = JointState(name=[topics.JOINT_NAME], position=[0.1], velocity=[0.2], effort=[0.3])
    js.header.stamp.sec = 1
    diag = Float64MultiArray(data=[0.5] * len(topics.CONTROLLER_DIAG_FIELDS))
    diag.layout.dim = [__import__("std_msgs.msg", fromlist=["x"]).MultiArrayDimension(
        label=",".join(topics.CONTROLLER_DIAG_FIELDS), size=len(topics.CONTROLLER_DIAG_FIELDS),
        stride=len(topics.CONTROLLER_DIAG_FIELDS))]
    state = Float64MultiArray(data=[0.5] * len(topics.ACTUATOR_STATE_FIELDS))
    spec = [
        (topics.JOINT_STATES, JointState, serialize_message(js), topics.DEPTH_CONTROL),
        (topics.V, Float64, serialize_message(Float64(data=1.0)), topics.DEPTH_CONTROL),
        (topics.U, Float64, serialize_message(Float64(data=2.0)), topics.DEPTH_CONTROL),
        (topics.CONTROLLER_DIAGNOSTICS, Float64MultiArray, serialize_message(diag),
         topics.DEPTH_DIAGNOSTICS),
        (topics.ACTUATOR_STATE, Float64MultiArray, serialize_message(state),
         topics.DEPTH_DIAGNOSTICS),
    ]
    pubs = [(node.create_publisher(cls, name, qos(depth)), data) for name, cls, data, depth
            in spec]
    deadline = time.monotonic() + 20
    while any(p.get_subscription_count() == 0 for p, _ in pubs):
        if time.monotonic() > deadline:
            print(json.dumps({"error": "no subscriber"}), flush=True)
            sys.exit(1)
        time.sleep(0.02)
    time.sleep(1.0)  # let the subscriber side match too
    n_total = int(round(rate * duration))
    sent = 0
    start = time.perf_counter()
    while sent < n_total:
        due = min(n_total, int((time.perf_counter() - start) * rate) + 1)
        while sent < due:
            for p, data in pubs:
                p.publish(data)
            sent += 1
        if sent < n_total:
            wait = start + sent / rate - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
    elapsed = time.perf_counter() - start
    for p, _ in pubs:
        p.wait_for_all_acked(rclpy.duration.Duration(seconds=2.0))
    time.sleep(0.5)
    print(json.dumps({"per_topic": sent, "topics": len(pubs), "elapsed": elapsed}),
          flush=True)
""")

COUNTER = textwrap.dedent("""
    import json, signal, sys, threading
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray
    from hyst_vsc_ros import topics
    from hyst_vsc_ros.nodes.spin import make_executor

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *a: stop.set())
    node = Node("bench_counter")
    qos = QoSProfile(depth=topics.DEPTH_RECORDER, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE)
    types = {"sensor_msgs/msg/JointState": JointState, "std_msgs/msg/Float64": Float64,
             "std_msgs/msg/Float64MultiArray": Float64MultiArray}
    counts = {}
    subs = []
    for name, msgtype in topics.TYPES.items():
        counts[name] = 0
        def cb(data, name=name):
            counts[name] += 1
        subs.append(node.create_subscription(types[msgtype], name, cb, qos, raw=True))
    executor = make_executor()  # the recorder's executor (HYST_VSC_EXECUTOR)
    executor.add_node(node)
    print("ready", flush=True)
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.1)
    for _ in range(50):
        executor.spin_once(timeout_sec=0.02)
    print(json.dumps(counts), flush=True)
""")


def _env(domain: int) -> dict[str, str]:
    env = os.environ.copy()
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(domain)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _publish(rate: float, duration: float, env: dict[str, str]) -> dict:
    out = subprocess.run([sys.executable, "-c", PUBLISHER, str(rate), str(duration)],
                         env=env, cwd=REPO, capture_output=True, text=True, timeout=120)
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("{")]
    if out.returncode != 0 or not lines:
        raise RuntimeError(f"publisher failed ({out.returncode}): {out.stderr[-2000:]}")
    return json.loads(lines[-1])


def run_recorder(rate: float, duration: float, domain: int, tmp: Path) -> tuple[dict, int]:
    """Publisher → recorder; returns (publisher report, messages recorded on run topics)."""
    from hyst_vsc_ros import topics
    from hyst_vsc_ros.io.bag import open_bag

    env = _env(domain)
    out = tmp / f"bag_{int(rate)}"
    rec = subprocess.Popen(
        [sys.executable, "-m", "hyst_vsc_ros.nodes.recorder_node", str(out),
         "--progress-period", "0", "--config-timeout", "0"],
        env=env, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(1.0)
        report = _publish(rate, duration, env)
    finally:
        rec.send_signal(signal.SIGINT)
        rec.wait(60)
    bag_topics = open_bag(out).topics()
    recorded = sum(bag_topics[f"/{t}"].count for t in topics.TYPES if f"/{t}" in bag_topics)
    return report, recorded


def run_counter(rate: float, duration: float, domain: int) -> tuple[dict, int]:
    """Publisher → counting subscriber; returns (publisher report, messages counted)."""
    env = _env(domain)
    sub = subprocess.Popen([sys.executable, "-c", COUNTER], env=env, cwd=REPO,
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert sub.stdout is not None
        sub.stdout.readline()  # "ready"
        report = _publish(rate, duration, env)
    finally:
        sub.send_signal(signal.SIGINT)
        text, _ = sub.communicate(timeout=60)
    counts = json.loads([ln for ln in text.splitlines() if ln.startswith("{")][-1])
    return report, sum(counts.values())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rates", type=float, nargs="+", default=[1000, 2000, 5000, 10000],
                    help="publication rate per topic [Hz]")
    ap.add_argument("--duration", type=float, default=3.0, help="seconds per rate")
    args = ap.parse_args(argv)
    domain = int(os.environ.get("ROS_DOMAIN_ID", os.getpid() % 90 + 5))
    print(f"5 topics per rate, {args.duration:g} s each; ROS_DOMAIN_ID={domain}, "
          f"{os.cpu_count()} CPUs")
    header = (f"{'Hz/topic':>9} {'msg/s':>7} {'sent':>7} {'achieved':>9} {'recorded':>9} "
              f"{'lost':>6} {'counted':>8} {'lost':>6} {'rec/cnt':>8}")
    print(header)
    best = None
    with tempfile.TemporaryDirectory(prefix="bench_recorder_") as tmp:
        for rate in args.rates:
            rep, recorded = run_recorder(rate, args.duration, domain, Path(tmp))
            sent = rep["per_topic"] * rep["topics"]
            rep2, counted = run_counter(rate, args.duration, domain)
            sent2 = rep2["per_topic"] * rep2["topics"]
            achieved = sent / rep["elapsed"]
            lost, lost2 = sent - recorded, sent2 - counted
            ratio = (recorded / sent) / (counted / sent2) if counted else float("nan")
            print(f"{rate:>9g} {rate * rep['topics']:>7g} {sent:>7d} {achieved:>9.0f} "
                  f"{recorded:>9d} {lost:>6d} {counted:>8d} {lost2:>6d} {ratio:>8.3f}",
                  flush=True)
            if lost == 0 and achieved >= 0.95 * rate * rep["topics"]:
                best = rate
    if best is None:
        print("no rate was recorded without loss")
    else:
        print(f"maximum sustained rate without loss: {best:g} Hz per topic "
              f"({best * 5:g} messages/s in total)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
