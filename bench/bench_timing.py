"""Timing of the three node processes at 1 kHz, and a bare rclpy ping-pong as the floor.

    python bench/bench_timing.py [--duration 10] [--executor both|events|single]
                                 [--params config/fig3.yaml]

For each executor (``HYST_VSC_EXECUTOR``) it starts plant, actuator and controller as
separate processes (in a namespace of their own) and a probe in this process (its own
DDS participant, raw subscriptions: nothing is deserialized in the callbacks), waits for
the loop to close, then measures for ``--duration`` seconds:

* control rate achieved and period jitter (p50, p99, max) of ``controller/diagnostics``
  as received by the probe, and missed periods (gaps of more than 1.5 periods, counted
  as round(gap / period) - 1);
* the plant's publication period from the ``joint_states`` stamps;
* latency from a joint state's publication (its stamp) to the actuator output that
  answers it: ``controller/diagnostics`` says which joint state (``t_state``) gave which
  v; ``actuator/state`` (published right after ``u``) says when the u for that v was
  out; latency = its receive time - t_state (one host, one system clock);
* CPU of each node process (utime + stime from /proc/<pid>/stat) over the window;

then, with the same executor, a bare ping-pong between two processes (``std_msgs/Float64``
at 1 kHz, the same QoS): round-trip time p50 / p99, CPU of both; and the ratio of the
loop latency to the ping-pong round trip (both are two inter-process hops).  The network
rule applies: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and ROS_DOMAIN_ID (the environment's
or one derived from the pid) for every process.  Figures only; nothing is asserted.
"""

from __future__ import annotations

import argparse
import bisect
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

DOMAIN = os.environ.get("ROS_DOMAIN_ID", "").strip()
DOMAIN = DOMAIN if DOMAIN.isdigit() else str(os.getpid() % 90 + 5)
os.environ["ROS_DOMAIN_ID"] = DOMAIN
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


def _env(executor: str) -> dict[str, str]:
    env = dict(os.environ, HYST_VSC_EXECUTOR=executor, PYTHONUNBUFFERED="1")
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    return env


def cpu_seconds(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def pct(values, q) -> float:
    return float(np.percentile(values, q)) if len(values) else float("nan")


# ------------------------------------------------------------------ the probe
class RawProbe:
    """A node in its own context recording (receive wall time, raw bytes) per topic."""

    def __init__(self, ns: str, topics: dict[str, type]) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions

        self.context = rclpy.Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("bench_probe", namespace=ns, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.types = topics
        self.data: dict[str, list[tuple[float, bytes]]] = {t: [] for t in topics}
        qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_ALL,
                         reliability=ReliabilityPolicy.RELIABLE)
        for topic, msg_type in topics.items():
            box = self.data[topic]
            self.node.create_subscription(msg_type, topic,
                                          lambda m, box=box: box.append((time.time(), m)),
                                          qos, raw=True)

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def messages(self, topic: str, start: float = 0.0, stop: float = float("inf")):
        from rclpy.serialization import deserialize_message

        return [(t, deserialize_message(b, self.types[topic]))
                for t, b in self.data[topic] if start <= t <= stop]

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


# ------------------------------------------------------------------ the loop
def _match(a: list[tuple[float, float]], d: list[tuple[float, float]]) -> list[int | None]:
    """For each actuator sample (receive time, v), the diagnostics sample (receive time, v)
    of the control step that sent that v: in order (the actuator answers the v's in the
    order they were sent), the first step after the previous match with the same v and
    received before it (its row is published before the actuator even gets v); None if
    there is none (the probe joined one stream later, or the actuator lost that v)."""
    pos: dict[float, list[int]] = {}
    for j, (_, v) in enumerate(d):
        pos.setdefault(v, []).append(j)
    out: list[int | None] = []
    last = -1
    for t, v in a:
        cands = pos.get(v, [])
        k = bisect.bisect_right(cands, last)
        if k < len(cands) and d[cands[k]][0] <= t:
            last = cands[k]
            out.append(last)
        else:
            out.append(None)
    return out


def _timing(log: Path) -> dict:
    for line in reversed(log.read_text(errors="replace").splitlines()):
        if "timing: " in line:
            return json.loads(line.split("timing: ", 1)[1])
    return {}


def bench_loop(executor: str, duration: float, params: Path, log_dir: Path) -> dict:
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from hyst_vsc_ros import topics

    ns = f"/bench_{executor}_{os.getpid()}"
    probe = RawProbe(ns, {topics.JOINT_STATES: JointState,
                          topics.CONTROLLER_DIAGNOSTICS: Float64MultiArray,
                          topics.ACTUATOR_STATE: Float64MultiArray})
    procs, logs = {}, {}
    for node in ("plant", "actuator", "controller"):
        logs[node] = log_dir / f"{executor}_{node}.log"
        with open(logs[node], "w") as out:
            procs[node] = subprocess.Popen(
                [sys.executable, "-m", f"hyst_vsc_ros.nodes.{node}_node", "--ros-args",
                 "-r", f"__ns:={ns}", "--params-file", str(params)],
                env=_env(executor), stdout=out, stderr=subprocess.STDOUT)
    try:
        end = time.monotonic() + 60
        while not probe.data[topics.ACTUATOR_STATE] and time.monotonic() < end:
            probe.spin(0.05)
        probe.spin(1.0)  # let start-up transients pass
        cpu0 = {n: cpu_seconds(p.pid) for n, p in procs.items()}
        t_start = time.time()
        probe.spin(duration)
        t_stop = time.time()
        cpu1 = {n: cpu_seconds(p.pid) for n, p in procs.items()}
    finally:
        for p in procs.values():
            p.send_signal(signal.SIGINT)
        for p in procs.values():
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
    probe.spin(0.5)
    window = t_stop - t_start
    fields = topics.CONTROLLER_DIAG_FIELDS
    i_t, i_v, i_stale = fields.index("t_state"), fields.index("v"), fields.index("stale")
    diag = probe.messages(topics.CONTROLLER_DIAGNOSTICS)
    act = probe.messages(topics.ACTUATOR_STATE)
    js = probe.messages(topics.JOINT_STATES, t_start, t_stop)
    probe.close()
    # latency: the k-th actuator state answers the k-th v (one v, one u, in order); the
    # diagnostics of that step say which joint state (t_state) it was computed from
    idx = _match([(t, m.data[0]) for t, m in act], [(t, m.data[i_v]) for t, m in diag])
    dv = [m.data[i_v] for _, m in diag]

    def unique(j: int, w: int = 50) -> bool:  # v occurs once nearby: the match is certain
        return dv[max(0, j - w):j + w + 1].count(dv[j]) == 1

    lat = [t - diag[j][1].data[i_t] for (t, _), j in zip(act, idx, strict=True)
           if j is not None and t_start <= t <= t_stop and diag[j][1].data[i_stale] == 0
           and unique(j)]
    unmatched = sum(1 for (t, _), j in zip(act, idx, strict=True)
                    if j is None and t_start <= t <= t_stop)
    one_hop = [t - (m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec) for t, m in js]
    return {
        "executor": executor,
        "window_s": window,
        "controller_timing": _timing(logs["controller"]),
        "plant_timing": _timing(logs["plant"]),
        "stale_steps": int(sum(m.data[i_stale] for t, m in diag if t_start <= t <= t_stop)),
        "latency_ms": {"p50": 1e3 * pct(lat, 50), "p99": 1e3 * pct(lat, 99),
                       "max": 1e3 * max(lat) if lat else float("nan"), "n": len(lat)},
        "unmatched_u": unmatched,
        "actuator_rate_hz": sum(1 for t, _ in act if t_start <= t <= t_stop) / window,
        "probe_hop_ms": {"p50": 1e3 * pct(one_hop, 50), "p99": 1e3 * pct(one_hop, 99)},
        "cpu_percent": {n: 100 * (cpu1[n] - cpu0[n]) / window for n in procs},
    }


# ------------------------------------------------------------------ ping-pong
def _pingpong_role(role: str, ns: str, duration: float) -> None:
    """``ping``: 1 kHz timer sends its send time, records RTT of the echo; ``pong``: echo."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import Float64

    from hyst_vsc_ros.nodes.qos import control_qos
    from hyst_vsc_ros.nodes.spin import make_executor

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f"bench_{role}", namespace=ns)
    ex = make_executor()
    ex.add_node(node)
    stop = []
    signal.signal(signal.SIGINT, lambda *a: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
    if role == "pong":
        pub = node.create_publisher(Float64, "pong", control_qos())
        node.create_subscription(Float64, "ping", lambda m: pub.publish(m), control_qos())
        while not stop:
            ex.spin_once(timeout_sec=0.1)
    else:
        rtts: list[float] = []
        pub = node.create_publisher(Float64, "ping", control_qos())
        node.create_subscription(Float64, "pong",
                                 lambda m: rtts.append(time.perf_counter() - m.data),
                                 control_qos())
        node.create_timer(1e-3, lambda: pub.publish(Float64(data=time.perf_counter())))
        end = time.monotonic() + 60
        while not rtts and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
        t_end = time.monotonic() + 1.0
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.01)
        rtts.clear()
        c0, t0 = cpu_seconds(os.getpid()), time.monotonic()
        while time.monotonic() - t0 < duration and not stop:
            ex.spin_once(timeout_sec=0.01)
        window = time.monotonic() - t0
        print(json.dumps({"rtt_ms": {"p50": 1e3 * pct(rtts, 50), "p99": 1e3 * pct(rtts, 99)},
                          "rate_hz": len(rtts) / window,
                          "cpu_ping": 100 * (cpu_seconds(os.getpid()) - c0) / window}),
              flush=True)
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()


def bench_pingpong(executor: str, duration: float) -> dict:
    ns = f"/pp_{executor}_{os.getpid()}"
    me = [sys.executable, str(Path(__file__).resolve()), "--role"]
    pong = subprocess.Popen([*me, "pong", "--ns", ns], env=_env(executor))
    ping = subprocess.Popen([*me, "ping", "--ns", ns, "--duration", str(duration)],
                            env=_env(executor), stdout=subprocess.PIPE, text=True)
    c0 = None
    time.sleep(2.0)
    c0 = cpu_seconds(pong.pid)
    t0 = time.monotonic()
    out, _ = ping.communicate(timeout=duration + 90)
    cpu_pong = 100 * (cpu_seconds(pong.pid) - c0) / (time.monotonic() - t0)
    pong.send_signal(signal.SIGINT)
    pong.wait(timeout=10)
    res = json.loads(out.strip().splitlines()[-1])
    res["cpu_pong"] = cpu_pong
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--executor", choices=("both", "events", "single"), default="both")
    ap.add_argument("--params", type=Path, default=ROOT / "config" / "fig3.yaml")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    ap.add_argument("--role", choices=("ping", "pong"), help=argparse.SUPPRESS)
    ap.add_argument("--ns", default="/pp", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.role:
        _pingpong_role(args.role, args.ns, args.duration)
        return 0
    executors = ("events", "single") if args.executor == "both" else (args.executor,)
    results = []
    log_dir = Path(tempfile.mkdtemp(prefix="bench_timing_"))
    for ex in executors:
        loop = bench_loop(ex, args.duration, args.params, log_dir)
        pp = bench_pingpong(ex, args.duration)
        loop["pingpong"] = pp
        loop["latency_over_rtt"] = loop["latency_ms"]["p50"] / pp["rtt_ms"]["p50"]
        results.append(loop)
        if not args.json:
            _print(loop)
    if args.json:
        print(json.dumps(results, indent=2))
    return 0


def _print(r: dict) -> None:
    ct, pt, lat, pp = r["controller_timing"], r["plant_timing"], r["latency_ms"], r["pingpong"]
    cpu = ", ".join(f"{n} {v:.0f}%" for n, v in r["cpu_percent"].items())
    print(f"=== executor {r['executor']} (window {r['window_s']:.1f} s, load "
          f"{os.getloadavg()[0]:.1f}) ===\n"
          f"controller timer (whole run, {ct.get('seconds', 0):.1f} s): "
          f"{ct.get('rate_hz', 0):.0f} Hz; period p50 {ct.get('period_ms_p50', 0):.3f} ms, "
          f"p99 {ct.get('period_ms_p99', 0):.3f} ms, max {ct.get('period_ms_max', 0):.1f} ms; "
          f"missed periods {ct.get('missed_periods', 0)}; stale steps in window "
          f"{r['stale_steps']}\n"
          f"plant timer: {pt.get('rate_hz', 0):.0f} Hz; period p50 "
          f"{pt.get('period_ms_p50', 0):.3f} ms, p99 {pt.get('period_ms_p99', 0):.3f} ms, max "
          f"{pt.get('period_ms_max', 0):.1f} ms; missed {pt.get('missed_periods', 0)}\n"
          f"latency joint state stamp -> u (probe receipt): p50 {lat['p50']:.2f} ms, p99 "
          f"{lat['p99']:.2f} ms, max {lat['max']:.1f} ms (n={lat['n']}, u/s "
          f"{r['actuator_rate_hz']:.0f}, unmatched {r['unmatched_u']}); one hop plant -> "
          f"probe: p50 {r['probe_hop_ms']['p50']:.2f} ms, p99 {r['probe_hop_ms']['p99']:.2f} ms\n"
          f"CPU: {cpu}\n"
          f"ping-pong floor: RTT p50 {pp['rtt_ms']['p50']:.2f} ms, p99 {pp['rtt_ms']['p99']:.2f}"
          f" ms at {pp['rate_hz']:.0f} Hz; CPU ping {pp['cpu_ping']:.0f}%, pong "
          f"{pp['cpu_pong']:.0f}%\n"
          f"latency / RTT (p50): {r['latency_over_rtt']:.2f}", flush=True)


if __name__ == "__main__":
    raise SystemExit(main())
