"""Timing of the loop in both clock modes, against floors measured in the same run.

    python bench/bench_timing.py [--duration 10] [--steps 3000] [--params config/fig3.yaml]
                                 [--repeat N] [--rt-priority P] [--cpu-dma-latency US]

Floors (bare rclpy processes, std_msgs/Float64, RELIABLE depth 10, no compute, every
hop done in the subscription's callback):

* ping-pong: two processes bounce one message; round-trip time p50 / p99;
* ring of three: one message passed A -> B -> C -> A; round trips per second (a
  sim-mode step is such a ring: plant -> controller -> actuator -> plant).

Each floor is measured with every configuration of ``FLOOR_EXECUTORS`` (the nodes' own
EventsExecutor, the SingleThreadedExecutor, and the EventsExecutor with Fast DDS on UDP
only) and is the fastest of them; the output names the one that won (``won``) and
gives all (``by_executor``).  A node figure better than its floor is reported as a bug
in the floor.  A floor process that gets no message for 2 s while timing looks in its
reader: a message there that the executor was never woken for is taken by hand and
counted (``lost_wakeups_taken``).  The other processes wait until their last message is
acknowledged before they exit (a writer destroyed right after its publish can take the
sample along: process 0 then waited for the last round trip until its deadline).  The
ping-pong is also measured between two nodes in one process (``pingpong_one_process``:
the floor of wall mode in one process), as the ring of three is (``ring3_one_process``).

The loop's message skeleton (:mod:`loop_skeleton`): three bare processes with the
nodes' executor, topics, types, QoS and readers and no compute -- sim mode without and
with the recorder's readers, wall mode at 1 kHz with the probe's readers.  It is the
floor of this message set: a target the skeleton misses is out of reach here for any
work in the nodes; a target only the nodes miss is theirs to close.

Sim mode (``hyst-vsc bringup --real-time-factor 0``, ``--steps`` steps): steps per
second between the plant's "connected" and "run complete" log lines, without and with
the recorder, and their ratio to the ring.

Wall mode at ``plant_rate_hz`` (1 kHz) for ``--duration`` s, with a process per node
and in one process (``sim_container``): the plant's rate, missed periods and p99 period
(its ``timing:`` line), the joint state -> u latency p50 / p99 (``actuator/state`` row
time - the stamp of the state the controller used, one host, one clock) and its ratio
to the ping-pong RTT p50 (one process: also to the one-process ping-pong), CPU per
process.  Last, the targets
(sim steps/s with the recorder >= 0.70 x ring; wall missed periods <= 1 %, latency p50
<= 1.5 x RTT p50, p99 period <= 2 ms) with the nodes' figure, the floor (the skeleton's,
plus the warm compute on the step's path for the sim rate and the latency) and a
verdict.  ``--repeat N`` makes N whole runs in a row and adds, per target, the medians
and ranges of the nodes and the floor, the runs that met it and the verdict of the
medians.  ``--rt-priority P``: every process of the loop (floors, skeleton, nodes; not
the probe) runs its executor's thread under SCHED_FIFO at P once its node exists, as a
node's ``rt_priority`` does (``hyst_vsc_ros.nodes.scheduling``: Fast DDS's receive and
event threads at P - 1, its other threads at nice -10); the figures are then those of a
real-time set-up, floors included.  ``--cpu-dma-latency US`` holds
``/dev/cpu_dma_latency`` at US µs for the run (PM QoS, as cyclictest does; with 0 an idle
CPU polls instead of halting, so a woken process need not wait for its CPU to wake; it
applies to the whole machine while the bench runs).  Figures only; nothing is asserted.
Every process uses ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and the environment's
ROS_DOMAIN_ID (else one derived from the pid).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import signal
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))
import loop_skeleton  # noqa: E402  (the bench folder is not a package)

DOMAIN = os.environ.get("ROS_DOMAIN_ID", "").strip()
os.environ["ROS_DOMAIN_ID"] = DOMAIN if DOMAIN.isdigit() else str(os.getpid() % 90 + 5)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
PY = sys.executable


def _env(config: str = "") -> dict[str, str]:
    """The children's environment; ``config``: a floor configuration (its transport)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    if config.endswith("+udp"):  # Fast DDS without its shared-memory transport
        env["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    return env


def _cpu(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _say(text: str) -> None:
    print(f"[bench] {text}", file=sys.stderr, flush=True)


# ---------------------------------------------------------------------- floors
_PROBE, _DONE = -1.0, -2.0  # ring messages that are not timed: connection probe, end
#: Seconds without a message while timing after which a ring process looks in its reader.
_STALL_S = 2.0


#: Configurations a floor is measured with; the floor is the fastest of them.  An
#: executor (``events`` is the nodes' own: :func:`hyst_vsc_ros.nodes.spin.make_executor`),
#: ``+udp``: Fast DDS with UDP only (``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``; the default
#: adds shared memory, which the nodes use).
FLOOR_EXECUTORS: tuple[str, ...] = ("events", "single", "events+udp")
_RUN = iter(range(1, 1 << 30))  # a namespace of its own for each ring


def _role(role: str, ns: str, count: int, ring: int, rt_priority: int = 0,
          executor_name: str = "events") -> None:
    """One bare process: index ``role`` of a ring of ``ring`` (0 starts and times).

    Process 0 first sends probes until one comes back around (every reader of the ring
    has then matched its writer: a sample sent earlier may be lost for a reader that
    has not), then times ``count`` round trips one at a time, then sends ``_DONE``.
    The others stop once they passed on ``count`` timed messages, or ``_DONE``.
    Every hop is done inside the subscription's callback (process 0 sends the next
    message from the callback that took the last one back), and the loop spins the
    executor ``executor_name`` as a node's ``main`` does (``spin_once`` calls): the
    least a process of this message set can do per message.
    """
    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    from hyst_vsc_ros.nodes.spin import make_executor

    rclpy.init()
    i = int(role)
    node = rclpy.create_node(f"r{i}", namespace=ns)
    executor = make_executor(executor_name.split("+")[0])
    executor.add_node(node)
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(Float64, f"hop{(i + 1) % ring}", qos)
    got: list[float] = []  # data of what came in (process 0: before timing only)
    rtt: list[float] = []  # process 0, timing: one round trip each
    timing = [False]
    sent = [0.0]
    msg = Float64()
    clock = time.perf_counter

    def on_message(m: Float64) -> None:
        if i != 0:
            got.append(m.data)
            pub.publish(m)
        elif timing[0] and m.data >= 0.0:
            now = clock()
            rtt.append(now - sent[0])
            if len(rtt) < count:
                sent[0] = msg.data = clock()
                pub.publish(msg)
        else:
            got.append(m.data)

    sub = node.create_subscription(Float64, f"hop{i}", on_message, qos)
    stall = {"seen": 0, "since": time.monotonic(), "woken": 0}

    def watch() -> None:
        """A ring that went quiet for _STALL_S while timing: a message in this process's
        reader that the executor was never woken for is taken by hand (counted as a lost
        wake-up in the output; none was seen in the runs of docs/benchmarks.md)."""
        n = len(got) + len(rtt)
        if n != stall["seen"] or not (timing[0] or (i != 0 and n)):
            stall["seen"], stall["since"] = n, time.monotonic()
            return
        if time.monotonic() - stall["since"] < _STALL_S:
            return
        stall["since"] = time.monotonic()
        waiting = sub.handle.take_message(Float64, False)
        if waiting is not None:
            stall["woken"] += 1
            _say(f"ring of {ring}, process {i}: a message waited {_STALL_S:g} s in the "
                 "reader without a wake-up of the executor; taken by hand")
            on_message(waiting[0])

    def spin_until(condition, seconds: float, what: str) -> None:
        end = time.monotonic() + seconds
        while not condition():
            if time.monotonic() > end:
                raise SystemExit(f"ring of {ring}, process {i}: {what} within {seconds:g} s")
            executor.spin_once(timeout_sec=0.05)
            watch()

    spin_until(lambda: pub.get_subscription_count() >= 1
               and node.count_publishers(f"hop{i}") >= 1, 60, "not matched")
    if rt_priority:  # as a node's rt_priority (nodes.scheduling)
        from hyst_vsc_ros.nodes.scheduling import apply_rt_priority

        apply_rt_priority(rt_priority)
    if i == 0:
        last = [0.0]

        def probe_returned() -> bool:
            if time.monotonic() - last[0] > 0.05:
                last[0] = time.monotonic()
                pub.publish(Float64(data=_PROBE))
            return _PROBE in got

        spin_until(probe_returned, 60, "no probe came back")
        spin_until(lambda: time.monotonic() - last[0] >= 0.5, 5, "late probes")
        timing[0] = True  # late probes are in; from here every message is timed
        start = clock()
        sent[0] = msg.data = clock()
        pub.publish(msg)
        spin_until(lambda: len(rtt) >= count, 10 + count * 0.01,
                   f"{count} round trips did not come back")
        total = clock() - start
        pub.publish(Float64(data=_DONE))  # the others may stop (not awaited: a process
        # that stops right after passing it on may take it along)
        print(json.dumps({"executor": executor_name,
                          "rtt_ms_p50": 1e3 * float(np.percentile(rtt, 50)),
                          "rtt_ms_p99": 1e3 * float(np.percentile(rtt, 99)),
                          "round_trips_per_s": count / total,
                          "lost_wakeups_taken": stall["woken"]}), flush=True)
    else:
        def finished() -> bool:
            return bool(got) and (got[-1] == _DONE
                                  or sum(1 for d in got if d >= 0.0) >= count)

        spin_until(finished, 300, "no end")
        # the last message passed on must reach the next process before this one goes:
        # a writer destroyed right after its publish may take the sample along, and
        # process 0 then waits for that round trip until its deadline (the "stall" of
        # the EventsExecutor's ping-pong in earlier runs: docs/benchmarks.md)
        if not pub.wait_for_all_acked(Duration(seconds=10)):
            _say(f"ring of {ring}, process {i}: the last message was not acknowledged "
                 "within 10 s")
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()


def _ring_in_process(ns: str, count: int, ring: int, rt_priority: int = 0,
                     executor_name: str = "events") -> None:
    """The ring of ``ring`` nodes in one process and one executor (the floor of a
    single-process loop: ``hyst-vsc bringup --single-process``); prints what
    :func:`_role` 0 prints.  As there, every hop is done in the subscription's
    callback, and node 0 probes until a message comes back around before it times."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    from hyst_vsc_ros.nodes.spin import make_executor

    rclpy.init()
    executor = make_executor(executor_name.split("+")[0])
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    nodes = [rclpy.create_node(f"r{i}", namespace=ns) for i in range(ring)]
    pubs = [n.create_publisher(Float64, f"hop{(i + 1) % ring}", qos)
            for i, n in enumerate(nodes)]
    back: list[float] = []  # what came back to node 0
    rtt: list[float] = []
    clock = time.perf_counter
    msg = Float64()
    sent = [0.0]
    timing = [False]

    def forward(pub):
        return lambda m: pub.publish(m)

    def on_back(m: Float64) -> None:
        if timing[0] and m.data >= 0.0:
            rtt.append(clock() - sent[0])
            if len(rtt) < count:
                sent[0] = msg.data = clock()
                pubs[0].publish(msg)
        else:
            back.append(m.data)

    nodes[0].create_subscription(Float64, "hop0", on_back, qos)
    for i in range(1, ring):
        nodes[i].create_subscription(Float64, f"hop{i}", forward(pubs[i]), qos)
    for n in nodes:
        executor.add_node(n)
    if rt_priority:
        from hyst_vsc_ros.nodes.scheduling import apply_rt_priority

        apply_rt_priority(rt_priority)

    def spin_until(condition, seconds: float, what: str) -> None:
        end = time.monotonic() + seconds
        while not condition():
            if time.monotonic() > end:
                raise SystemExit(f"ring of {ring} in one process: {what} within {seconds:g} s")
            executor.spin_once(timeout_sec=0.05)

    last = [0.0]

    def probe_returned() -> bool:
        if time.monotonic() - last[0] > 0.05:
            last[0] = time.monotonic()
            pubs[0].publish(Float64(data=_PROBE))
        return _PROBE in back

    spin_until(probe_returned, 60, "no probe came back")
    spin_until(lambda: time.monotonic() - last[0] >= 0.5, 5, "late probes")
    timing[0] = True
    start = clock()
    sent[0] = msg.data = clock()
    pubs[0].publish(msg)
    spin_until(lambda: len(rtt) >= count, 10 + count * 0.01,
               f"{count} round trips did not come back")
    total = clock() - start
    print(json.dumps({"executor": executor_name,
                      "rtt_ms_p50": 1e3 * float(np.percentile(rtt, 50)),
                      "rtt_ms_p99": 1e3 * float(np.percentile(rtt, 99)),
                      "round_trips_per_s": count / total}), flush=True)
    executor.shutdown()
    for n in nodes:
        n.destroy_node()
    rclpy.try_shutdown()


def bench_ring_in_process(size: int, count: int, rt_priority: int = 0,
                          executor_name: str = "events") -> dict:
    """:func:`_ring_in_process` in a process of its own; its figures."""
    ns = f"/ring{size}_1p_{executor_name.replace('+', '_')}_{os.getpid()}_{next(_RUN)}"
    done = subprocess.run([PY, __file__, "--role", "all", "--ns", ns, "--count", str(count),
                           "--ring", str(size), "--rt-priority", str(rt_priority),
                           "--executor", executor_name], env=_env(executor_name),
                          capture_output=True,
                          text=True, timeout=300)
    lines = done.stdout.strip().splitlines()
    if done.returncode != 0 or not lines:
        raise RuntimeError(f"ring of {size} in one process ({executor_name}) failed: exit "
                           f"code {done.returncode}: {done.stderr[-500:]}")
    return json.loads(lines[-1])


def bench_ring(size: int, count: int, rt_priority: int = 0,
               executor_name: str = "events") -> dict:
    ns = f"/ring{size}_{executor_name.replace('+', '_')}_{os.getpid()}_{next(_RUN)}"
    procs = [subprocess.Popen([PY, __file__, "--role", str(i), "--ns", ns, "--count",
                               str(count), "--ring", str(size), "--rt-priority",
                               str(rt_priority), "--executor", executor_name],
                              env=_env(executor_name),
                              stdout=subprocess.PIPE, text=True) for i in range(size)]
    out = procs[0].communicate(timeout=300)[0]
    for i, p in enumerate(procs[1:], start=1):
        _reap(p, 60, f"ring of {size}, process {i}")
    lines = out.strip().splitlines()
    if procs[0].returncode != 0 or not lines:
        raise RuntimeError(f"ring of {size} ({executor_name}) failed: exit code "
                           f"{procs[0].returncode} (its stderr says why)")
    return json.loads(lines[-1])


def best_floor(size: int, count: int, rt_priority: int = 0, one_process: bool = False
               ) -> dict:
    """The ring of ``size`` with every configuration of :data:`FLOOR_EXECUTORS`, and the
    fastest of them (``size`` 2: the lowest RTT p50; else the most round trips per s).

    A floor is the fastest bare configuration of rclpy here: one slower than the
    nodes' own loop would flatter the nodes.  ``one_process``: the ring's nodes in one
    process (:func:`_ring_in_process`), the floor of ``bringup --single-process``.
    """
    tried, failed = {}, {}
    ring = bench_ring_in_process if one_process else bench_ring
    for name in FLOOR_EXECUTORS:
        try:
            tried[name] = ring(size, count, rt_priority, name)
        except RuntimeError as err:  # a configuration that fails is no floor; say so
            failed[name] = str(err)
            _say(str(err))
    if not tried:
        raise RuntimeError(f"every configuration of the ring of {size} failed: {failed}")
    if size == 2:
        won = min(tried, key=lambda n: tried[n]["rtt_ms_p50"])
    else:
        won = max(tried, key=lambda n: tried[n]["round_trips_per_s"])
    return {**tried[won], "won": won, "by_executor": tried, "failed": failed}


def _reap(proc: subprocess.Popen, timeout: float, what: str) -> None:
    """Wait for a helper that has done its part; kill it if it does not exit in time.

    A helper stuck on its way out (seen once: a ring process under SCHED_FIFO spinning
    in its shutdown) must not stay behind, least of all at a real-time priority; the
    figures come from the processes that finished, so they stand.
    """
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        _say(f"{what} had not exited {timeout:g} s after its part was done: killed")


# ---------------------------------------------------------------------- compute
def path_compute(params: Path, n: int = 3000) -> dict:
    """Warm per-call cost [us] of the work on the path of one step, offline, in this
    process: the plant's ZOH RK4 over one period, one ``ControlStep.update`` up to the
    send of v (the law's commit and the diagnostics come after it) and one hysteresis
    step (the same objects the nodes build from the file).  The least any node adds to
    the skeleton's figures: in the nodes each callback starts cold."""
    from hyst_vsc_ros import experiment
    from hyst_vsc_ros.core.control_step import ControlStep
    from hyst_vsc_ros.core.plants import make_zoh
    from hyst_vsc_ros.io.yaml_config import load_params_file, node_params

    doc = load_params_file(params)
    pp, pc, pa = (node_params(doc, n_) for n_ in ("plant", "controller", "actuator"))
    period = 1.0 / float(pp["plant_rate_hz"])
    advance = make_zoh(experiment.true_plant(pp), period, float(pp["integration_step"]))
    step = ControlStep(experiment.make_law(pc), float(pc["initial.v"]), stale_limit=1.0)
    actuator = experiment.make_actuator(pa)
    xs, vs = [], []
    x = tuple(float(a) for a in experiment.initial_state(pp))
    u = actuator.state[1]
    for k in range(n):  # a closed-loop trajectory, so each part sees realistic inputs
        xs.append(x)
        v = step.update(x, k * period).v
        vs.append(v)
        u = actuator.step(v)
        x = advance(x, u)
    step = ControlStep(experiment.make_law(pc), float(pc["initial.v"]), stale_limit=1.0)
    actuator = experiment.make_actuator(pa)
    t0 = time.perf_counter()
    for x in xs:
        advance(x, u)
    t1 = time.perf_counter()
    marks: list[float] = []
    mark = marks.append
    for k, x in enumerate(xs):  # up to the send of v: the law's commit comes after it
        mark(time.perf_counter())
        step.update(x, k * period, send=lambda _v: mark(time.perf_counter()))
    to_send = sum(marks[1::2]) - sum(marks[0::2])
    t2 = time.perf_counter()
    for v in vs:
        actuator.step(v)
    t3 = time.perf_counter()
    us = {"plant_rk4": 1e6 * (t1 - t0) / n, "control_step_to_send": 1e6 * to_send / n,
          "hysteresis": 1e6 * (t3 - t2) / n}
    us["total"] = sum(us.values())
    return us


# ---------------------------------------------------------------------- sim mode
_STAMP = re.compile(r"\[(\d+\.\d+)\]")


def _line_time(text: str, what: str) -> float:
    line = next(t for t in text.splitlines() if what in t)
    return float(_STAMP.search(line).group(1))


def _summary(log: str) -> dict:
    """The plant's final ``timing: {...}`` line."""
    return json.loads("{" + log.rsplit("timing: {", 1)[1].splitlines()[0])


def _tree_cpu(root) -> dict[str, float]:
    """CPU seconds (user + system) of each process under ``root`` (a psutil.Process),
    by name: the node module, ``recorder`` or ``bringup``."""
    import psutil

    out: dict[str, float] = {}
    for proc in [root, *root.children(recursive=True)]:
        try:
            cmd = proc.cmdline()
            t = proc.cpu_times()
        except psutil.Error:
            continue
        mod = next((c for c in cmd if c.startswith("hyst_vsc_ros.")), "?")
        name = ("bringup" if mod == "hyst_vsc_ros.cli" else
                mod.rsplit(".", 1)[-1].removesuffix("_node"))
        name = "recorder" if name == "record" else name
        out[name] = out.get(name, 0.0) + t.user + t.system
    return out


def bench_sim(params: Path, steps: int, record: bool, tmp: Path, rt_priority: int = 0,
              single_process: bool = False) -> dict:
    """Steps per second of ``hyst-vsc bringup --real-time-factor 0`` (``single_process``:
    with ``--single-process``) between the plant's "connected" and "run complete" lines,
    and the CPU time per step of each process in that span (sampled when the lines
    appear in the log, every 10 ms: a work figure the machine's load barely moves)."""
    import psutil

    logs = tmp / (("sim1p" if single_process else "sim") + ("_rec" if record else ""))
    args = [PY, "-m", "hyst_vsc_ros.cli", "bringup", str(params), "--duration",
            str(steps / 1000), "--real-time-factor", "0", "--log-dir", str(logs),
            "--rt-priority", str(rt_priority)]
    if record:
        args += ["--record", str(logs / "bag")]
    if single_process:
        args += ["--single-process"]
    log = logs / ("sim_container.log" if single_process else "plant.log")
    proc = subprocess.Popen(args, env=_env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    root = psutil.Process(proc.pid)
    marks: list[dict[str, float]] = []
    for what in ("plant]: connected after", "plant]: run complete"):
        while proc.poll() is None:
            if log.exists() and what in log.read_text():
                marks.append(_tree_cpu(root))
                break
            time.sleep(0.01)
    err = proc.communicate(timeout=600)[1]
    if proc.returncode != 0 or len(marks) < 2:
        raise RuntimeError(err[-2000:])
    plant = log.read_text()
    span = (_line_time(plant, "plant]: run complete")
            - _line_time(plant, "plant]: connected after"))
    late = _summary(plant)["late_steps"]
    cpu = {n: round(1e6 * (marks[1][n] - marks[0].get(n, 0.0)) / (steps + 1), 1)
           for n in marks[1]}
    cpu["total"] = round(sum(cpu.values()), 1)
    return {"steps": steps + 1, "seconds": span, "steps_per_s": (steps + 1) / span,
            "late_steps": late, "cpu_us_per_step": cpu}


# ---------------------------------------------------------------------- wall mode
def bench_wall(params: Path, duration: float, tmp: Path, rt_priority: int = 0,
               single_process: bool = False) -> dict:
    """The nodes in wall mode for ``duration`` s (``single_process``: ``sim_container``
    with ``clock: wall``): the plant's timing line, the joint state -> u latency from
    the probe's rows, CPU per process.  The probe takes its two topics raw with the
    EventsExecutor and reads them afterwards (as the skeleton's probe readers do: the
    least it can take from the two cores the loop runs on)."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray

    from hyst_vsc_ros import topics

    ns = f"/wall_{os.getpid()}_{next(_RUN)}"
    ros = ["--ros-args", "--params-file", str(params), "-r", f"__ns:={ns}", "-p",
           "clock:=wall", "-p", "experiment.duration:=1000000.0",
           "-p", f"rt_priority:={rt_priority}"]
    modules = ({"sim_container": "hyst_vsc_ros.nodes.sim_container"} if single_process else
               {n: f"hyst_vsc_ros.nodes.{n}_node" for n in topics.NODES})
    procs = {n: subprocess.Popen([PY, "-m", m, *ros], env=_env(),
                                 stdout=open(tmp / f"{n}.log", "w"),
                                 stderr=subprocess.STDOUT) for n, m in modules.items()}
    rclpy.init()
    node = rclpy.create_node("bench_probe", namespace=ns)
    executor = EventsExecutor()
    executor.add_node(node)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    raw_diag: list[bytes] = []
    raw_rows: list[bytes] = []
    node.create_subscription(Float64MultiArray, topics.CONTROLLER_DIAGNOSTICS,
                             raw_diag.append, qos, raw=True)
    node.create_subscription(Float64MultiArray, topics.ACTUATOR_STATE, raw_rows.append, qos,
                             raw=True)
    try:
        end = time.monotonic() + 60
        while not raw_diag and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
        cpu0 = {n: _cpu(p.pid) for n, p in procs.items()}
        t0 = time.monotonic()
        n0, r0 = len(raw_diag), len(raw_rows)
        while time.monotonic() - t0 < duration:
            executor.spin_once(timeout_sec=0.1)
        cpu = {n: (_cpu(p.pid) - cpu0[n]) / duration for n, p in procs.items()}
    except ExternalShutdownException:
        raise RuntimeError("wall mode: the probe's context was shut down") from None
    finally:
        for p in procs.values():
            p.send_signal(signal.SIGINT)
        for n, p in procs.items():
            _reap(p, 30, f"the {n} process (wall mode)")
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    i_t = topics.CONTROLLER_DIAG_FIELDS.index("t_state")
    i_v = topics.CONTROLLER_DIAG_FIELDS.index("v")
    d = [(m.data[i_t], m.data[i_v]) for m in
         (deserialize_message(b, Float64MultiArray) for b in raw_diag[n0:])]
    rows = [(m.data[4], m.data[0]) for m in
            (deserialize_message(b, Float64MultiArray) for b in raw_rows[r0:])]
    # the actuator's row for a v carries that v: pair them by value (a v that repeats,
    # e.g. a held one, is left out)
    seen: dict[float, list[float]] = {}
    for t_row, v in rows:
        if np.isfinite(t_row):
            seen.setdefault(v, []).append(t_row)
    lat = np.array([seen[v][0] - t for t, v in d if len(seen.get(v, ())) == 1])
    plant = (tmp / (("sim_container" if single_process else "plant") + ".log")).read_text()
    timing = _summary(plant)
    return {"plant": timing, "steps": len(d), "latency_pairs": len(lat),
            "latency_ms_p50": 1e3 * float(np.percentile(lat, 50)) if len(lat) else None,
            "latency_ms_p99": 1e3 * float(np.percentile(lat, 99)) if len(lat) else None,
            "cpu_per_node": cpu}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=10.0, help="wall-mode seconds")
    ap.add_argument("--steps", type=int, default=3000, help="sim-mode steps")
    ap.add_argument("--params", type=Path, default=ROOT / "config" / "fig3.yaml")
    ap.add_argument("--count", type=int, default=3000, help="floor round trips")
    ap.add_argument("--repeat", type=int, default=1,
                    help="whole runs in a row; > 1 adds a summary of medians per target")
    ap.add_argument("--rt-priority", type=int, default=0, metavar="P",
                    help="SCHED_FIFO priority 1-99 for the executor thread of every "
                         "process of the loop, floors included (0: none)")
    ap.add_argument("--cpu-dma-latency", type=int, default=None, metavar="US",
                    help="hold /dev/cpu_dma_latency at US microseconds for the run (0: "
                         "idle CPUs poll instead of halting; needs root)")
    ap.add_argument("--part", choices=("all", "sim", "wall"), default="all",
                    help="sim: the ring floors and sim mode; wall: the ping-pong floor and "
                         "wall mode (default all)")
    ap.add_argument("--role", help=argparse.SUPPRESS)
    ap.add_argument("--ns", help=argparse.SUPPRESS)
    ap.add_argument("--ring", type=int, default=2, help=argparse.SUPPRESS)
    ap.add_argument("--executor", default="events", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.role == "all":
        _ring_in_process(args.ns, args.count, args.ring, args.rt_priority, args.executor)
        return 0
    if args.role is not None:
        _role(args.role, args.ns, args.count, args.ring, args.rt_priority, args.executor)
        return 0
    if args.rt_priority:  # may this machine? (then back: children must not inherit it)
        from hyst_vsc_ros.nodes.scheduling import set_fifo_priority

        why = set_fifo_priority(args.rt_priority)
        if why is not None:
            print(f"bench_timing: error: {why}", file=sys.stderr)
            return 2
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    if args.cpu_dma_latency is not None:
        why = _hold_cpu_dma_latency(args.cpu_dma_latency)
        if why is not None:
            print(f"bench_timing: error: {why}", file=sys.stderr)
            return 2
    runs = []
    for i in range(args.repeat):
        if args.repeat > 1:
            _say(f"run {i + 1} of {args.repeat}")
        runs.append(one_run(args))
    if args.repeat == 1:
        print(json.dumps(runs[0], indent=1))
    else:
        print(json.dumps({"runs": runs, "summary": summarize(runs),
                          "conditions": conditions(runs)}, indent=1))
    _say(table(runs))
    return 0


_FLOORS = ("pingpong", "pingpong_one_process", "ring3", "ring3_one_process")


def conditions(runs: list[dict]) -> dict:
    """The load averages (1 min, at the start and end of each run) and the executor that
    won each floor in each run."""
    return {"load_average_1min": [[r["load_average_at_start"][0],
                                   r["load_average_at_end"][0]] for r in runs],
            "floors_won": {f: [r[f]["won"] for r in runs] for f in _FLOORS if f in runs[0]}}


def table(runs: list[dict]) -> str:
    """The targets as text: per target the nodes' median (range), the floor's median,
    the limit and the verdict of the medians; then the load and the floors' winners."""
    lines = [f"targets, medians of {len(runs)} run(s):"]
    for row in summarize(runs):
        lo, hi = row["nodes_range"]
        lines.append(f"  {row['target']}: {row['nodes_median']:.3f} ({lo:.3f}-{hi:.3f}), "
                     f"floor {row['floor_median']:.3f}, limit {row['limit']:g}, met in "
                     f"{row['nodes_met_in']}/{row['runs']}: {row['verdict_of_medians']}")
    if "wall_one_process" in runs[0]:
        own = [r["wall_one_process"]["latency_p50_over_one_process_rtt_p50"] for r in runs]
        own = [x for x in own if x is not None]
        if own:
            lines.append("  wall one process: latency p50 / its own floor (the one-process "
                         "ping-pong RTT p50): " + ", ".join(f"{x:.2f}" for x in own)
                         + f", median {float(np.median(own)):.2f} (below 1: a bug in the "
                         "floor)")
    cond = conditions(runs)
    lines.append("  load average (1 min, start/end of each run): " + ", ".join(
        f"{a:.1f}/{b:.1f}" for a, b in cond["load_average_1min"]))
    lines.append("  floors won by: " + "; ".join(
        f"{f} {', '.join(w)}" for f, w in cond["floors_won"].items()))
    return "\n".join(lines)


_DMA_FD: list[int] = []  # kept open: the kernel's request lasts as long as the file


def _hold_cpu_dma_latency(us: int) -> str | None:
    """Ask the kernel (PM QoS) for at most ``us`` µs of CPU wake-up latency, for the
    life of this process, as cyclictest does; None, or why not."""
    if us < 0:
        return f"--cpu-dma-latency must be >= 0, got {us}"
    try:
        fd = os.open("/dev/cpu_dma_latency", os.O_WRONLY)
        os.write(fd, struct.pack("i", us))
    except OSError as err:
        return f"cannot hold /dev/cpu_dma_latency at {us} us: {err.strerror}"
    _DMA_FD.append(fd)
    return None


def one_run(args: argparse.Namespace) -> dict:
    """Every figure of one run (module docstring), the targets' verdicts included;
    ``args.part``: ``sim``, ``wall`` or ``all`` of them."""
    out: dict = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                 "rt_priority": args.rt_priority, "cpu_dma_latency_us": args.cpu_dma_latency,
                 "load_average_at_start": list(os.getloadavg())}
    sim, wall = args.part in ("sim", "all"), args.part in ("wall", "all")
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        if wall:
            _say("floor: ping-pong, " + ", ".join(FLOOR_EXECUTORS))
            out["pingpong"] = best_floor(2, args.count, args.rt_priority)
            _say(f"floor: ping-pong: {out['pingpong']['won']} won")
            _say("floor: ping-pong in one process, " + ", ".join(FLOOR_EXECUTORS))
            out["pingpong_one_process"] = best_floor(2, args.count, args.rt_priority, True)
            _say(f"floor: ping-pong in one process: {out['pingpong_one_process']['won']} won")
        if sim:
            _say("floor: ring of three, " + ", ".join(FLOOR_EXECUTORS))
            out["ring3"] = best_floor(3, args.count, args.rt_priority)
            _say(f"floor: ring of three: {out['ring3']['won']} won")
            _say("floor: ring of three in one process, " + ", ".join(FLOOR_EXECUTORS))
            out["ring3_one_process"] = best_floor(3, args.count, args.rt_priority, True)
            _say(f"floor: ring of three in one process: {out['ring3_one_process']['won']} "
                 "won")
        _say("the work on a step's path, offline")
        out["path_compute_us"] = path_compute(args.params)
        if sim:
            _sim_part(args, out, tmp)
        if wall:
            _wall_part(args, out, tmp)
    out["load_average_at_end"] = list(os.getloadavg())
    out["targets"] = targets(out)
    return out


def _sim_part(args: argparse.Namespace, out: dict, tmp: Path) -> None:
    for single in (False, True):
        for record in (False, True):
            _say(f"sim mode, {args.steps} steps" + (" + recorder" if record else "")
                 + (", one process" if single else ""))
            key = "sim" + ("_one_process" if single else "") + (
                "_recorded" if record else "")
            out[key] = bench_sim(args.params, args.steps, record, tmp, args.rt_priority,
                                 single)
            out[key]["ratio_to_ring"] = (out[key]["steps_per_s"]
                                         / out["ring3"]["round_trips_per_s"])
            if single:
                out[key]["ratio_to_one_process_ring"] = (
                    out[key]["steps_per_s"] / out["ring3_one_process"]["round_trips_per_s"])
    for sink in ("none", "recorder"):
        key = "skeleton_sim" + ("_recorded" if sink == "recorder" else "")
        _say(f"floor: message skeleton, sim, {args.steps} steps"
             + (" + the recorder's readers" if sink == "recorder" else ""))
        out[key] = loop_skeleton.run("sim", args.steps, sink=sink,
                                     rt_priority=args.rt_priority)
        out[key]["ratio_to_ring"] = (out[key]["steps_per_s"]
                                     / out["ring3"]["round_trips_per_s"])


def _wall_part(args: argparse.Namespace, out: dict, tmp: Path) -> None:
    _say(f"floor: message skeleton, wall, {args.duration:g} s")
    out["skeleton_wall"] = loop_skeleton.run("wall", duration=args.duration, sink="probe",
                                             rt_priority=args.rt_priority)
    out["skeleton_wall"]["latency_p50_over_rtt_p50"] = (
        out["skeleton_wall"]["latency_ms_p50"] / out["pingpong"]["rtt_ms_p50"])
    _say(f"wall mode, {args.duration:g} s")
    wall_dir = tmp / "wall"
    wall_dir.mkdir()
    out["wall"] = bench_wall(args.params, args.duration, wall_dir, args.rt_priority)
    p50 = out["wall"]["latency_ms_p50"]
    out["wall"]["latency_p50_over_rtt_p50"] = (
        p50 / out["pingpong"]["rtt_ms_p50"] if p50 is not None else None)
    _say(f"wall mode in one process, {args.duration:g} s")
    one_dir = tmp / "wall_one_process"
    one_dir.mkdir()
    one = out["wall_one_process"] = bench_wall(args.params, args.duration, one_dir,
                                               args.rt_priority, single_process=True)
    p50 = one["latency_ms_p50"]
    one["latency_p50_over_rtt_p50"] = (p50 / out["pingpong"]["rtt_ms_p50"]
                                       if p50 is not None else None)
    # against its own floor, the ping-pong of two nodes in one process (>= 1 or a bug)
    one["latency_p50_over_one_process_rtt_p50"] = (
        p50 / out["pingpong_one_process"]["rtt_ms_p50"] if p50 is not None else None)


def summarize(runs: list[dict]) -> list[dict]:
    """Per target over the runs: the nodes' and the floor's median and range, how many
    runs met the limit, and the verdict of the medians (one run decides nothing alone
    on a shared machine)."""
    out = []
    for i, first in enumerate(runs[0]["targets"]):
        nodes = [r["targets"][i]["nodes"] for r in runs]
        floor = [r["targets"][i]["floor"] for r in runs]
        hi = first["higher_is_better"]
        lim = first["limit"]
        met = sum(1 for v in nodes if (v >= lim if hi else v <= lim))
        out.append({"target": first["target"], "limit": lim, "runs": len(runs),
                    "nodes_median": float(np.median(nodes)),
                    "nodes_range": [min(nodes), max(nodes)], "nodes_met_in": met,
                    "floor_median": float(np.median(floor)),
                    "floor_range": [min(floor), max(floor)],
                    "verdict_of_medians": _verdict(float(np.median(nodes)),
                                                   float(np.median(floor)), lim, hi)})
    return out


def _verdict(nodes: float, floor: float, limit: float, higher_is_better: bool) -> str:
    ok = (lambda x: x >= limit) if higher_is_better else (lambda x: x <= limit)
    if (nodes > floor) if higher_is_better else (nodes < floor):
        beaten = "; the nodes beat their floor: a bug in the floor"
    else:
        beaten = ""
    if ok(nodes):
        return "met" + beaten
    if not ok(floor):
        return "not met; out of reach here: the floor misses it too" + beaten
    return "not met; the floor meets it: the nodes' own overhead"


def targets(out: dict) -> list[dict]:
    """Each target: the nodes' figure, the floor, the limit and the verdict (of the
    parts that ran).

    The floor is the message skeleton's figure plus the warm compute on the step's path
    (:func:`path_compute`) where the target is a time along that path (sim steps/s,
    wall latency); for the wall timer's missed periods and p99 it is the skeleton's.
    """
    work_s = 1e-6 * out["path_compute_us"]["total"]
    rows = []
    if "ring3" in out and "sim_recorded" in out:
        ring = out["ring3"]["round_trips_per_s"]
        sim_floor = 1.0 / (1.0 / out["skeleton_sim_recorded"]["steps_per_s"] + work_s) / ring
        one = out["sim_one_process_recorded"]
        rows += [
            ("sim steps/s with the recorder / ring", out["sim_recorded"]["ratio_to_ring"],
             sim_floor, 0.70, True),
            # its floor: the ring of three nodes in one process (a one-process loop
            # beating the three-process ring is no bug in that floor)
            ("sim steps/s with the recorder, one process / ring", one["ratio_to_ring"],
             out["ring3_one_process"]["round_trips_per_s"] / ring, 0.70, True),
        ]
    if "wall" in out:
        rtt = out["pingpong"]["rtt_ms_p50"]
        wall, skel = out["wall"], out["skeleton_wall"]
        missed = wall["plant"]["missed_periods"] / max(wall["plant"]["steps"], 1)
        lat = (wall["latency_ms_p50"] / rtt if wall["latency_ms_p50"] is not None
               else math.inf)
        rows += [
            ("wall missed periods (fraction)", missed, skel["missed_fraction"], 0.01, False),
            ("wall latency p50 / RTT p50", lat,
             (skel["latency_ms_p50"] + 1e3 * work_s) / rtt, 1.5, False),
            ("wall period p99 [ms]", wall["plant"]["period_ms_p99"], skel["period_ms_p99"],
             2.0, False),
        ]
    if "wall_one_process" in out:
        rtt = out["pingpong"]["rtt_ms_p50"]
        one = out["wall_one_process"]
        lat = (one["latency_ms_p50"] / rtt if one["latency_ms_p50"] is not None
               else math.inf)
        # floors: the ping-pong of two nodes in one process (plus the warm path work)
        # and, for the timer's figures, a perfect 1 kHz timer
        rows += [
            ("wall one process: missed periods (fraction)",
             one["plant"]["missed_periods"] / max(one["plant"]["steps"], 1), 0.0, 0.01,
             False),
            ("wall one process: latency p50 / RTT p50",
             lat, (out["pingpong_one_process"]["rtt_ms_p50"] + 1e3 * work_s) / rtt, 1.5,
             False),
            ("wall one process: period p99 [ms]", one["plant"]["period_ms_p99"], 1.0, 2.0,
             False),
        ]
    return [{"target": name, "nodes": round(a, 4), "floor": round(b, 4), "limit": lim,
             "higher_is_better": hi, "verdict": _verdict(a, b, lim, hi)}
            for name, a, b, lim, hi in rows]


if __name__ == "__main__":
    raise SystemExit(main())
