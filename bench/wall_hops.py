"""Where the wall-mode latency goes, hop by hop: stamps at every callback and publish.

    python bench/wall_hops.py [--duration 10] [--rt-priority 50] [--set-up nodes|skeleton|one]
                              [--params config/fig3.yaml]

Runs the wall-mode loop at 1 kHz (``nodes``: the three node processes; ``skeleton``:
``loop_skeleton.py``'s three bare processes; ``one``: ``sim_container`` with
``clock: wall``, the nodes in one process) with every process instrumented the same way
(:func:`install`, before its nodes exist): ``time.monotonic_ns()`` (one clock for every
process of the host) on entering each timer and subscription callback and around each
``publish``, each event keyed by what it carries (a joint state by its stamp, a
Float64 by its value; a publish inside a callback by the callback's key).  Then it
pairs the events of one step across the processes (plant timer -> its ``joint_states``
publish -> the controller's callback -> its ``v`` publish -> the actuator's callback
-> its ``u`` publish) and prints the median of each hop [µs] and of the whole path
(JSON on stdout).  The instrumentation costs each stamp about 0.3 µs; it is the same
in every set-up, so the set-ups compare.  Figures only, nothing asserted.
"""

from __future__ import annotations

import argparse
import atexit
import json
import os
import pickle
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

#: Environment variable naming the directory a traced process writes its events to.
TRACE_ENV = "HYST_VSC_HOPS_TRACE"

#: The path's hops, in order: (name, (event, topic) it starts at, (event, topic) it ends at)
HOPS = (
    ("plant: timer entry -> joint_states publish starts (integrate to now, fill)",
     ("timer", "plant"), ("pub0", "joint_states")),
    ("plant: joint_states publish", ("pub0", "joint_states"), ("pub1", "joint_states")),
    ("joint_states published -> controller callback entered",
     ("pub1", "joint_states"), ("cb", "joint_states")),
    ("controller: callback -> v publish starts (read, ControlStep.update to the send)",
     ("cb", "joint_states"), ("pub0", "v")),
    ("controller: v publish", ("pub0", "v"), ("pub1", "v")),
    ("v published -> actuator callback entered", ("pub1", "v"), ("cb", "v")),
    ("actuator: callback -> u publish starts (hysteresis step)", ("cb", "v"), ("pub0", "u")),
    ("actuator: u publish", ("pub0", "u"), ("pub1", "u")),
)


def _key(topic: str, msg: object) -> object:
    """What identifies a message along the path (raw bytes: kept, read afterwards)."""
    if isinstance(msg, (bytes, bytearray, memoryview)):
        return bytes(msg)
    data = getattr(msg, "data", None)
    if isinstance(data, float):
        return data
    header = getattr(msg, "header", None)
    if header is not None:
        return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec
    return None


def install(out_dir: str, label: str) -> None:
    """Stamp every timer and subscription callback and every publish of this process
    (nodes created after this call); the events go to ``out_dir/label-<pid>.pkl`` at exit."""
    from rclpy.node import Node
    from rclpy.publisher import Publisher

    events: list[tuple] = []
    add = events.append
    now = time.monotonic_ns
    current: list[object] = [None]  # the key of the callback running now
    names: dict[int, str] = {}

    def short(topic: str) -> str:
        return topic.rsplit("/", 1)[-1]

    orig_sub = Node.create_subscription
    orig_timer = Node.create_timer
    orig_publish = Publisher.publish

    def create_subscription(self, msg_type, topic, callback, *args, **kwargs):
        name = short(topic)

        def traced(msg):
            t = now()
            key = _key(name, msg)
            current[0] = key
            add(("cb", name, key, t, self.get_name()))
            try:
                return callback(msg)
            finally:
                current[0] = None

        return orig_sub(self, msg_type, topic, traced, *args, **kwargs)

    def create_timer(self, period, callback, *args, **kwargs):
        node = self.get_name()

        def traced():
            t = now()
            current[0] = ("timer", t)
            add(("timer", node, None, t, node))
            try:
                return callback()
            finally:
                current[0] = None

        return orig_timer(self, period, traced, *args, **kwargs)

    def publish(self, msg):
        name = names.get(id(self))
        if name is None:
            name = names[id(self)] = short(self.topic_name)
        t0 = now()
        orig_publish(self, msg)
        t1 = now()
        own = _key(name, msg)
        add(("pub", name, (current[0], own), (t0, t1), ""))

    Node.create_subscription = create_subscription
    Node.create_timer = create_timer
    Publisher.publish = publish

    def dump() -> None:
        path = Path(out_dir) / f"{label}-{os.getpid()}.pkl"
        with open(path, "wb") as f:
            pickle.dump(events, f)

    atexit.register(dump)


# ---------------------------------------------------------------------- analysis
def _stamp_of(key: object) -> object:
    if isinstance(key, bytes):
        from hyst_vsc_ros import topics
        from hyst_vsc_ros.io.joint_state_cdr import read_joint

        return read_joint(key, topics.JOINT_NAME).stamp_ns
    return key


def pair_steps(events: list[tuple]) -> list[dict[tuple[str, str], int]]:
    """One dict per step of the path: (event, topic) -> monotonic ns (module docstring).

    The plant's timer tick that published a joint state starts a step; the state is
    followed by its stamp into the controller, the controller's v by the callback it
    was published from, the v by its value into the actuator (a v that repeats is left
    out: it cannot be told apart) and the u by the actuator's callback.
    """
    js_pub: dict[object, tuple] = {}  # stamp -> (timer t, pub t0, t1)
    js_cb: dict[object, int] = {}
    v_by_stamp: dict[object, tuple[float, int, int]] = {}
    v_cb: dict[float, list[int]] = {}
    u_by_v: dict[float, tuple[int, int]] = {}
    for kind, topic, key, t, _node in events:
        if kind == "pub":
            parent, own = key
            if topic == "joint_states" and isinstance(parent, tuple):
                js_pub[own] = (parent[1], *t)
            elif topic == "v" and parent is not None:
                v_by_stamp[_stamp_of(parent)] = (own, *t)
            elif topic == "u" and isinstance(parent, float):
                u_by_v.setdefault(parent, t)
        elif kind == "cb" and topic == "joint_states":
            js_cb.setdefault(_stamp_of(key), t)
        elif kind == "cb" and topic == "v":
            v_cb.setdefault(key, []).append(t)
    steps = []
    for stamp, (t_tick, p0, p1) in js_pub.items():
        if stamp not in js_cb or stamp not in v_by_stamp:
            continue
        v, v0, v1 = v_by_stamp[stamp]
        if len(v_cb.get(v, ())) != 1 or v not in u_by_v:
            continue
        u0, u1 = u_by_v[v]
        steps.append({("timer", "plant"): t_tick, ("pub0", "joint_states"): p0,
                      ("pub1", "joint_states"): p1, ("cb", "joint_states"): js_cb[stamp],
                      ("pub0", "v"): v0, ("pub1", "v"): v1, ("cb", "v"): v_cb[v][0],
                      ("pub0", "u"): u0, ("pub1", "u"): u1})
    return steps


def summarize(steps: list[dict], skip: int = 200) -> dict:
    """Median [µs] of each hop and of the whole path (timer entry -> u out), p99 of the
    whole; the first ``skip`` steps (the start) are left out."""
    import numpy as np

    steps = steps[skip:]
    out: dict = {"steps_paired": len(steps)}
    if not steps:
        return out
    for name, a, b in HOPS:
        out[name] = round(float(np.median([(s[b] - s[a]) * 1e-3 for s in steps])), 1)
    whole = [(s[("pub1", "u")] - s[("timer", "plant")]) * 1e-3 for s in steps]
    out["whole path: timer entry -> u out, p50"] = round(float(np.median(whole)), 1)
    out["whole path: timer entry -> u out, p99"] = round(float(np.percentile(whole, 99)), 1)
    return out


def load(trace_dir: Path) -> list[tuple]:
    events: list[tuple] = []
    for path in sorted(trace_dir.glob("*.pkl")):
        with open(path, "rb") as f:
            events += pickle.load(f)
    return events


# ---------------------------------------------------------------------- runs
def _env(trace_dir: Path) -> dict[str, str]:
    env = dict(os.environ, PYTHONUNBUFFERED="1", ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), str(ROOT / "bench"),
                                                      env.get("PYTHONPATH")]))
    env[TRACE_ENV] = str(trace_dir)
    return env


def run_nodes(params: Path, duration: float, rt_priority: int, one_process: bool,
              trace_dir: Path) -> None:
    """The nodes (three processes, or sim_container) in wall mode for ``duration`` s."""
    ns = f"/hops_{os.getpid()}"
    ros = ["--ros-args", "--params-file", str(params), "-r", f"__ns:={ns}", "-p",
           "clock:=wall", "-p", "experiment.duration:=1000000.0",
           "-p", f"rt_priority:={rt_priority}"]
    modules = (["hyst_vsc_ros.nodes.sim_container"] if one_process else
               [f"hyst_vsc_ros.nodes.{n}_node" for n in ("plant", "actuator", "controller")])
    procs = [subprocess.Popen([sys.executable, __file__, "--run-module", m, "--", *ros],
                              env=_env(trace_dir), stdout=subprocess.DEVNULL,
                              stderr=open(trace_dir / f"{m.rsplit('.', 1)[1]}.log", "w"))
             for m in modules]
    plant_log = trace_dir / ("sim_container.log" if one_process else "plant_node.log")
    end = time.monotonic() + 120
    while "loop starts" not in plant_log.read_text() and time.monotonic() < end:
        time.sleep(0.05)
    time.sleep(duration)
    for p in procs:
        p.send_signal(signal.SIGINT)
    for p in procs:
        p.wait(timeout=60)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--rt-priority", type=int, default=0)
    ap.add_argument("--set-up", choices=("nodes", "skeleton", "one"), default="nodes")
    ap.add_argument("--params", type=Path, default=ROOT / "config" / "fig3.yaml")
    ap.add_argument("--run-module", help=argparse.SUPPRESS)
    args, rest = ap.parse_known_args(argv)
    if args.run_module:  # a traced node process
        import runpy

        install(os.environ[TRACE_ENV], args.run_module.rsplit(".", 1)[1])
        sys.argv = [args.run_module, *[a for a in rest if a != "--"]]
        runpy.run_module(args.run_module, run_name="__main__")
        return 0
    os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 90 + 5))
    with tempfile.TemporaryDirectory() as tmp:
        trace_dir = Path(tmp)
        if args.set_up == "skeleton":
            import loop_skeleton

            os.environ[TRACE_ENV] = str(trace_dir)
            loop_skeleton.run("wall", duration=args.duration, sink="probe",
                              rt_priority=args.rt_priority)
        else:
            run_nodes(args.params, args.duration, args.rt_priority, args.set_up == "one",
                      trace_dir)
        out = summarize(pair_steps(load(trace_dir)))
    out = {"set_up": args.set_up, "rt_priority": args.rt_priority,
           "load_average_1min": os.getloadavg()[0], **out}
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
