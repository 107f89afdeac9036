"""Benchmark: how closely does the player keep the recorded timing on this machine?

Usage::

    python bench/bench_player.py [--rates 1 2] [--messages 1000] [--repeat 3]

A log of ``--messages`` ``/v`` messages every 2 ms, with a 50 ms pause in the middle, is
written with BagWriter.  For each rate R, twice per repeat, interleaved:

1. ``hyst-vsc play LOG --rate R`` (``python -m hyst_vsc_ros.commands.play``) publishes it;
2. the baseline, a bare rclpy process that sleeps until each message is due and
   publishes it (no log reading, no player): what a publisher loop achieves here.

Both start paused and are resumed (``~/resume``, std_srvs/Trigger) once this process's
reader sees their publisher.  The reader stores the publish time of each message (the
source timestamp the middleware carries), so transport latency does not count.  The
timing error of message k is ``|lag_k - median(lag)|`` with ``lag_k = sent_k - log_k / R``;
a missing or reordered message is an error of the run.

Printed per rate: the median, 90th and 99th percentile and maximum error of the player
and of the baseline (medians over the repeats), and player / baseline for each.  The tail
is the shared machine's scheduler (both sides have it); the median is the player's own
precision.  No assertions: the numbers go into ``docs/benchmarks.md``.

Runs with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and its own ``ROS_DOMAIN_ID``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a script from a source checkout
    sys.path.insert(0, str(REPO))

T0 = 1_700_000_000_000_000_000
PERIOD_NS = 2_000_000
PAUSE_NS = 50_000_000

BASELINE = textwrap.dedent("""
    import sys, time
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64
    from std_srvs.srv import Trigger

    n, rate = int(sys.argv[1]), float(sys.argv[2])
    period, pause = int(sys.argv[3]), int(sys.argv[4])
    rclpy.init(args=sys.argv)
    node = rclpy.create_node("player")
    pub = node.create_publisher(Float64, "/v", QoSProfile(depth=max(1000, n),
                                reliability=ReliabilityPolicy.RELIABLE))
    go = []
    node.create_service(Trigger, "~/resume", lambda rq, rs: (go.append(1), rs)[1])
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    while not go:
        ex.spin_once(timeout_sec=0.1)
    data = [serialize_message(Float64(data=0.5 * k - 3.0)) for k in range(n)]
    log = [k * period + (pause if k >= n // 2 else 0) for k in range(n)]
    clock, sleep = time.perf_counter_ns, time.sleep
    wall0 = clock()
    for k in range(n):
        delay = wall0 + log[k] / rate - clock()
        if delay > 0:
            sleep(delay * 1e-9)
        pub.publish(data[k])
    pub.wait_for_all_acked(rclpy.duration.Duration(seconds=5))
""")


def log_time(k: int, n: int) -> int:
    return T0 + k * PERIOD_NS + (PAUSE_NS if k >= n // 2 else 0)


def value(k: int) -> float:
    return 0.5 * k - 3.0


def write_log(path: Path, n: int) -> None:
    from hyst_vsc_ros.io.bag import BagWriter

    with BagWriter(path) as w:
        w.add_topic("/v", "std_msgs/msg/Float64")
        for k in range(n):
            w.write_msg("/v", {"data": value(k)}, log_time(k, n))


class Reader:
    """This process's reader of ``<ns>/v``: (value, source timestamp) per message."""

    def __init__(self, ns: str) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64
        from std_srvs.srv import Trigger

        self.node = rclpy.create_node("bench_player_reader", namespace=ns)
        self.got: list[tuple[float, int]] = []
        self.lock = threading.Lock()

        def on_v(msg, info) -> None:
            with self.lock:
                self.got.append((msg.data, info["source_timestamp"]))

        self.sub = self.node.create_subscription(
            Float64, f"{ns}/v", on_v, QoSProfile(depth=100_000,
                                                  reliability=ReliabilityPolicy.RELIABLE))
        self.resume = self.node.create_client(Trigger, f"{ns}/player/resume")
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.thread.join(timeout=5)


def one_run(cmd: list[str], ns: str, n: int, rate: float, env: dict[str, str]) -> dict:
    """Start ``cmd`` paused, resume it, collect what arrives; the error statistics [ms]."""
    from std_srvs.srv import Trigger

    reader = Reader(ns)
    proc = subprocess.Popen([*cmd, "--ros-args", "-r", f"__ns:={ns}", "-r", f"/v:={ns}/v"],
                            cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while reader.sub.get_publisher_count() < 1:
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"no publisher: {proc.communicate()[1]}")
            time.sleep(0.02)
        if not reader.resume.wait_for_service(timeout_sec=30):
            raise RuntimeError("no resume service")
        future = reader.resume.call_async(Trigger.Request())
        while not future.done():
            if time.monotonic() > deadline:
                raise RuntimeError("resume not answered")
            time.sleep(0.01)
        proc.wait(timeout=60 + 2 * n * PERIOD_NS * 1e-9 / rate)
        deadline = time.monotonic() + 10
        while len(reader.got) < n and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        if proc.poll() is None:
            proc.kill()
        err = proc.communicate()[1]
        reader.close()
    got = list(reader.got)
    if [v for v, _ in got] != [value(k) for k in range(n)]:
        raise RuntimeError(f"{len(got)} of {n} messages, or out of order: {err}")
    lag = [(sent - (log_time(k, n) - T0) / rate) * 1e-6 for k, (_, sent) in enumerate(got)]
    mid = statistics.median(lag)
    e = sorted(abs(x - mid) for x in lag)
    return {"p50": e[len(e) // 2], "p90": e[int(0.9 * len(e))],
            "p99": e[int(0.99 * len(e))], "max": e[-1]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rates", type=float, nargs="+", default=[1.0, 2.0])
    ap.add_argument("--messages", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    if args.messages < 10 or args.repeat < 1 or any(not r > 0 for r in args.rates):
        print("bench_player: error: --messages >= 10, --repeat >= 1 and rates > 0",
              file=sys.stderr)
        return 2
    env = os.environ.copy()
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 90 + 5))
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID")})
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), *filter(None, [env.get("PYTHONPATH")])])
    import rclpy

    rclpy.init()
    n = args.messages
    print(f"{n} /v messages every {PERIOD_NS / 1e6:g} ms with a {PAUSE_NS / 1e6:g} ms pause; "
          f"{args.repeat} repeat(s); ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "seq"
        write_log(log, n)
        runs = 0
        for rate in args.rates:
            stats: dict[str, list[dict]] = {"player": [], "baseline": []}
            for _ in range(args.repeat):
                for who, cmd in (
                    ("player", [sys.executable, "-m", "hyst_vsc_ros.commands.play", str(log),
                                "--start-paused", "--rate", str(rate)]),
                    ("baseline", [sys.executable, "-c", BASELINE, str(n), str(rate),
                                  str(PERIOD_NS), str(PAUSE_NS)]),
                ):
                    runs += 1
                    stats[who].append(one_run(cmd, f"/bp{runs}_{os.getpid()}", n, rate, env))
                    print(f"  rate {rate:g} run {runs}: {who} done", file=sys.stderr,
                          flush=True)
            print(f"rate {rate:g}: timing error [ms], median of {args.repeat} run(s)")
            print(f"  {'':10s}{'p50':>9s}{'p90':>9s}{'p99':>9s}{'max':>9s}")
            med = {who: {q: statistics.median(s[q] for s in runs_)
                         for q in ("p50", "p90", "p99", "max")}
                   for who, runs_ in stats.items()}
            for who in ("player", "baseline"):
                print(f"  {who:10s}" + "".join(f"{med[who][q]:9.3f}"
                                               for q in ("p50", "p90", "p99", "max")))
            print("  player/base" + "".join(
                f"{med['player'][q] / med['baseline'][q]:9.2f}" if med["baseline"][q] > 0
                else f"{'-':>9s}" for q in ("p50", "p90", "p99", "max")))
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
