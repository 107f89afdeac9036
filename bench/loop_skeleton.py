"""The loop's message skeleton: the nodes' topics, types, QoS and readers, with no compute.

A floor for ``bench_timing.py``.  Three bare rclpy processes (the EventsExecutor, as the
nodes spin) publish, per step, exactly what the plant, the controller and the actuator
publish, to the same readers, and do nothing else:

* ``P`` (plant): ``/clock`` (sim) and ``joint_states``; reads ``actuator/state``
  (sim: the next step starts on the row; wall: a 1 kHz timer) and ``u`` (wall);
* ``C`` (controller): reads ``joint_states`` (raw, with ``io.joint_state_cdr``, as the
  controller does); publishes ``v`` and a diagnostics row;
* ``A`` (actuator): reads ``v`` (and, in sim, ``/clock`` through its own reliable reader);
  publishes ``actuator/state`` and ``u``;
* ``S`` (optional): the readers the bench adds, taking messages and doing nothing:
  ``--sink recorder``, the recorder's (raw, RELIABLE, DEPTH_RECORDER) of the five run
  topics; ``--sink probe``, those of bench_timing's wall-mode probe (the diagnostics and
  ``actuator/state``).

In sim mode every node runs with ``use_sim_time`` (rclpy's own ``/clock`` reader), as
the nodes do.  Sim figures: steps per second.  Wall figures: the timer's rate, missed
periods and p99 (:class:`~hyst_vsc_ros.nodes.timing.PeriodStats`, as the plant counts
them) and the joint state -> u latency, measured as the nodes' is: ``P`` takes the
state's time on entering its timer callback (before it fills the message, as the plant
stamps before it integrates and publishes); ``A`` publishes u first and then the row,
stamped with ``time.time()`` once u is out (the actuator's order and stamp in wall
mode).  What the nodes reach above these figures is their own work; what is below
them is out of reach for this message set on the machine it ran on.  Run by
``bench_timing.py``; by hand::

    python bench/loop_skeleton.py --mode sim --steps 3000 [--sink recorder]
    python bench/loop_skeleton.py --mode wall --duration 10 [--sink probe]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

ROLES = ("P", "C", "A", "S")
SINKS = ("none", "recorder", "probe")
_DIAG_LEN = 12
_ROW_LEN = 5


def _role(role: str, ns: str, mode: str, steps: int, duration: float, sink: str,
          rt_priority: int = 0) -> None:
    import numpy as np
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

    from hyst_vsc_ros import topics
    from hyst_vsc_ros.io.joint_state_cdr import read_joint
    from hyst_vsc_ros.nodes.qos import clock_qos, control_qos, diagnostics_qos
    from hyst_vsc_ros.nodes.timing import PeriodStats

    sim = mode == "sim"
    trace = os.environ.get("HYST_VSC_HOPS_TRACE")
    if trace:  # wall_hops.py: stamps at every callback and publish
        from wall_hops import install

        install(trace, f"skel_{role}")
    rclpy.init()
    node = rclpy.create_node(f"skel_{role}", namespace=ns)
    if sim and role != "S":
        node.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, True)])
    executor = EventsExecutor()
    executor.add_node(node)
    if rt_priority and role != "S":  # as the nodes' rt_priority: this thread only
        from hyst_vsc_ros.nodes.scheduling import apply_rt_priority

        apply_rt_priority(rt_priority)
    qos = control_qos()
    out: dict = {}

    def spin_until(pred, seconds: float) -> bool:
        end = time.monotonic() + seconds
        while not pred() and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        return pred()

    if role == "S":
        names = ([topics.CONTROLLER_DIAGNOSTICS, topics.ACTUATOR_STATE] if sink == "probe"
                 else [n for n in topics.TYPES if n != topics.PLANT_DIAGNOSTICS])
        for name in names:
            type_name = topics.TYPES[name]
            cls = {"JointState": JointState, "Float64": Float64,
                   "Float64MultiArray": Float64MultiArray}[type_name.rsplit("/", 1)[1]]
            node.create_subscription(cls, name, lambda m: None,
                                     control_qos(topics.DEPTH_RECORDER), raw=True)
        spin_until(lambda: False, duration + 120)
        return
    if role == "C":
        v_pub = node.create_publisher(Float64, topics.V, qos)
        d_pub = node.create_publisher(Float64MultiArray, topics.CONTROLLER_DIAGNOSTICS,
                                      diagnostics_qos())
        layout = [MultiArrayDimension(label=",".join(topics.CONTROLLER_DIAG_FIELDS),
                                      size=_DIAG_LEN, stride=_DIAG_LEN)]

        def on_state(raw: bytes) -> None:  # read as the controller reads it
            position = read_joint(raw, topics.JOINT_NAME).position
            v_pub.publish(Float64(data=position))
            d = Float64MultiArray(data=[position] * _DIAG_LEN)
            d.layout.dim = layout
            d_pub.publish(d)

        node.create_subscription(JointState, topics.JOINT_STATES, on_state, qos, raw=True)
        spin_until(lambda: False, duration + 120)
        return
    if role == "A":
        sim_ns = [0]
        u_pub = node.create_publisher(Float64, topics.U, qos)
        s_pub = node.create_publisher(Float64MultiArray, topics.ACTUATOR_STATE, qos)
        layout = [MultiArrayDimension(label=",".join(topics.ACTUATOR_STATE_FIELDS),
                                      size=_ROW_LEN, stride=_ROW_LEN)]
        if sim:
            def on_clock(m: Clock) -> None:
                sim_ns[0] = m.clock.sec * 1_000_000_000 + m.clock.nanosec

            node.create_subscription(Clock, topics.CLOCK, on_clock, control_qos(1))

        def publish_row(v: float, t: float) -> None:
            row = Float64MultiArray(data=[v, v, -1.0, 0.0, t])
            row.layout.dim = layout
            s_pub.publish(row)

        def on_v(m: Float64) -> None:
            # the actuator's order and stamps: what the plant waits for goes first (sim:
            # the row; wall: u), a wall row is stamped once u is published
            if sim:
                publish_row(m.data, sim_ns[0] * 1e-9)
                u_pub.publish(Float64(data=m.data))
            else:
                u_pub.publish(Float64(data=m.data))
                publish_row(m.data, time.time())

        node.create_subscription(Float64, topics.V, on_v, qos)
        spin_until(lambda: False, duration + 120)
        return
    # ---- P: drives the loop and measures
    js_pub = node.create_publisher(JointState, topics.JOINT_STATES, qos)
    clk_pub = node.create_publisher(Clock, topics.CLOCK, clock_qos()) if sim else None
    sent: dict[int, float] = {}
    latency: list[float] = []
    answered = [0]
    k = [0]

    tick = Clock()
    m = JointState(name=[topics.JOINT_NAME], position=[0.0], velocity=[0.0], effort=[0.0])

    def publish_state(i: int, t_sent: float | None = None) -> None:
        # the plant's messages, refilled as the plant refills them
        sec_ns = divmod(max(i, 0) * 1_000_000, 1_000_000_000)
        if clk_pub is not None:
            tick.clock.sec, tick.clock.nanosec = sec_ns
            clk_pub.publish(tick)
        m.header.stamp.sec, m.header.stamp.nanosec = sec_ns
        m.position[0] = float(i)
        sent[i] = time.time() if t_sent is None else t_sent
        js_pub.publish(m)

    def on_row(m: Float64MultiArray) -> None:
        i = int(m.data[0])
        answered[0] += 1
        if not sim and i in sent:
            latency.append(m.data[4] - sent.pop(i))
        if sim and i == k[0] and i < steps:
            k[0] += 1
            publish_state(k[0])

    node.create_subscription(Float64MultiArray, topics.ACTUATOR_STATE, on_row, qos)
    if not sim:
        node.create_subscription(Float64, topics.U, lambda m: None, qos)
    readers = 2 if sink == "recorder" else 1
    ok = spin_until(lambda: js_pub.get_subscription_count() >= readers
                    and node.count_publishers(topics.ACTUATOR_STATE) >= 1, 60.0)
    if not ok:
        raise SystemExit("the skeleton did not connect within 60 s")
    # the chain's own readers match too (C's v -> A, A's row -> P): probe until answered
    spin_until(lambda: False, 1.0)
    spin_until(lambda: (publish_state(-1), answered[0] > 0)[1], 30.0)
    spin_until(lambda: False, 0.5)
    if sim:
        answered[0] = 0
        t0 = time.perf_counter()
        publish_state(0)
        spin_until(lambda: answered[0] > steps, 600.0)
        span = time.perf_counter() - t0
        out = {"steps": answered[0], "steps_per_s": answered[0] / span}
    else:
        stats = PeriodStats(1e-3)
        latency.clear()

        def on_timer() -> None:  # as the plant: the state's time is the timer's entry
            t = time.time()
            stats.tick(time.monotonic_ns())
            k[0] += 1
            publish_state(k[0], t)

        node.create_timer(1e-3, on_timer)
        spin_until(lambda: False, duration)
        lat = np.array(latency)
        out = dict(stats.summary())
        out["missed_fraction"] = out["missed_periods"] / max(out["steps"], 1)
        out["latency_ms_p50"] = 1e3 * float(np.percentile(lat, 50))
        out["latency_ms_p99"] = 1e3 * float(np.percentile(lat, 99))
    print(json.dumps(out), flush=True)


def run(mode: str, steps: int = 3000, duration: float = 10.0, sink: str = "none",
        rt_priority: int = 0) -> dict:
    """Start the skeleton's processes, return P's figures (the others are then stopped)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    ns = f"/skel_{mode}_{os.getpid()}"
    roles = [r for r in ROLES if r != "S" or sink != "none"]
    procs = {r: subprocess.Popen(
        [sys.executable, __file__, "--role", r, "--ns", ns, "--mode", mode, "--steps",
         str(steps), "--duration", str(duration), "--sink", sink, "--rt-priority",
         str(rt_priority)], env=env,
        stdout=subprocess.PIPE if r == "P" else subprocess.DEVNULL, text=True)
        for r in reversed(roles)}
    try:
        text = procs["P"].communicate(timeout=duration + 900)[0]
    finally:  # SIGINT first: a killed process leaves its Fast DDS shared memory behind
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs.values():
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    if procs["P"].returncode != 0:
        raise RuntimeError(f"loop skeleton ({mode}) failed: exit code {procs['P'].returncode}")
    return json.loads(text.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mode", choices=("sim", "wall"), default="sim")
    ap.add_argument("--steps", type=int, default=3000, help="sim-mode steps")
    ap.add_argument("--duration", type=float, default=10.0, help="wall-mode seconds")
    ap.add_argument("--sink", choices=SINKS, default="none",
                    help="add the recorder's or the wall probe's readers")
    ap.add_argument("--rt-priority", type=int, default=0, metavar="P",
                    help="SCHED_FIFO priority of P, C and A's executor thread (0: none)")
    ap.add_argument("--role", choices=ROLES, help=argparse.SUPPRESS)
    ap.add_argument("--ns", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.role is None:
        os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 90 + 5))
        print(json.dumps(run(args.mode, args.steps, args.duration, args.sink,
                             args.rt_priority)))
        return 0
    from rclpy.executors import ExternalShutdownException

    try:
        _role(args.role, args.ns, args.mode, args.steps, args.duration, args.sink,
              args.rt_priority)
    except (KeyboardInterrupt, ExternalShutdownException):  # how run() stops the helpers
        pass  # (rclpy's SIGINT handler may shut the context down first)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
