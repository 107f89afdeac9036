"""The ``rt_priority`` parameter (hyst_vsc_ros.nodes.scheduling): SCHED_FIFO for a node.

The policy is checked with a fake ``sched_setscheduler`` (no privilege needed); a live
controller process with ``rt_priority: 7`` is then read back from ``/proc``: its
executor's (main) thread under SCHED_FIFO at 7, Fast DDS's receive and event threads
under SCHED_FIFO at 6 and its other threads under the normal scheduler at nice -10
where this machine lets a process do that (a child process tries first), else a
warning and the normal scheduler.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from hyst_vsc_ros.nodes import scheduling
from hyst_vsc_ros.nodes.scheduling import (
    MIDDLEWARE_FIFO,
    MIDDLEWARE_NICE,
    apply_rt_priority,
    fifo_middleware_threads,
    middleware_priority,
    renice_other_threads,
    set_fifo_priority,
)

FIFO = getattr(os, "SCHED_FIFO", 1)
OTHER = getattr(os, "SCHED_OTHER", 0)


class FakeScheduler:
    def __init__(self, fail: bool = False) -> None:
        self.calls: list[tuple[int, int, int]] = []
        self.fail = fail

    def __call__(self, tid: int, policy: int, param) -> None:
        if self.fail:
            raise PermissionError(1, "Operation not permitted")
        self.calls.append((tid, policy, param.sched_priority))


needs_fifo = pytest.mark.skipif(not hasattr(os, "SCHED_FIFO"), reason="no SCHED_FIFO")


@needs_fifo
def test_the_calling_thread_only_gets_the_priority():
    fake = FakeScheduler()
    assert set_fifo_priority(5, setscheduler=fake) is None
    assert fake.calls == [(0, FIFO, 5)]  # 0: the calling thread, no other


@needs_fifo
def test_without_permission_the_reason_is_given():
    fake = FakeScheduler(fail=True)
    why = set_fifo_priority(5, setscheduler=fake)
    assert why.startswith("cannot use SCHED_FIFO priority 5: Operation not permitted")
    assert "CAP_SYS_NICE" in why and fake.calls == []


@pytest.mark.parametrize("bad", [0, 100, -3])
def test_a_priority_outside_1_to_99_is_an_error(bad):
    with pytest.raises(ValueError, match=r"rt_priority must be in 1\.\.99"):
        set_fifo_priority(bad, setscheduler=FakeScheduler())


def test_every_other_thread_gets_the_nice_value():
    import threading

    me = threading.get_native_id()
    calls = []
    assert renice_other_threads(-10, setpriority=lambda *a: calls.append(a),
                                tasks=lambda: [me, me + 1, me + 2]) is None
    assert calls == [(os.PRIO_PROCESS, me + 1, -10), (os.PRIO_PROCESS, me + 2, -10)]


def test_a_refused_nice_value_is_said_and_a_vanished_thread_skipped():
    def setter(which: int, tid: int, nice: int) -> None:
        raise (ProcessLookupError() if tid == 1 else PermissionError(13, "Permission denied"))

    why = renice_other_threads(-10, setpriority=setter, tasks=lambda: [1, 2])
    assert why.startswith("cannot give the middleware's threads nice -10: Permission denied")
    assert renice_other_threads(-10, setpriority=setter, tasks=lambda: [1]) is None


#: The threads of a Fast DDS 2.14 participant as /proc names them (a sim_container's).
FAST_DDS_THREADS = [(11, "python"), (12, "dds.shm.wdog"), (13, "dds.ev.0"),
                    (14, "dds.udp.25910"), (15, "dds.shm.25911"), (16, "dds.udp.25911"),
                    (17, "dds.asyn.0.0"), (18, "dds.shm.7000"), (19, "dds.udp.7000")]
RECEIVE_AND_EVENTS = ["dds.ev.0", "dds.udp.25910", "dds.shm.25911", "dds.udp.25911",
                      "dds.shm.7000", "dds.udp.7000"]


def test_the_middleware_priority_is_one_below_the_executors_and_at_least_1():
    assert [middleware_priority(p) for p in (99, 50, 2, 1)] == [98, 49, 1, 1]


@needs_fifo
def test_the_receive_and_event_threads_get_sched_fifo_and_no_other_thread():
    fake = FakeScheduler()
    names, why = fifo_middleware_threads(49, setscheduler=fake,
                                         listed=lambda: FAST_DDS_THREADS)
    assert why is None and names == RECEIVE_AND_EVENTS
    assert fake.calls == [(tid, FIFO, 49) for tid, n in FAST_DDS_THREADS
                          if n in RECEIVE_AND_EVENTS]
    # the watchdog, the asynchronous sender, rclpy's threads, a name that only starts so
    for name in ("dds.shm.wdog", "dds.asyn.0.0", "python", "dds.ev.x", "dds.udp.1x"):
        assert not MIDDLEWARE_FIFO.fullmatch(name), name


@needs_fifo
def test_a_refused_middleware_thread_is_said_and_a_vanished_one_skipped():
    def setter(tid: int, policy: int, param) -> None:
        if tid == 13:
            raise ProcessLookupError()
        if tid == 15:
            raise PermissionError(1, "Operation not permitted")

    names, why = fifo_middleware_threads(49, setscheduler=setter,
                                         listed=lambda: FAST_DDS_THREADS)
    assert names == ["dds.udp.25910"]  # 13 ended, 15 refused: the rest left as they were
    assert why == ("cannot give the middleware's thread dds.shm.25911 SCHED_FIFO priority "
                   "49: Operation not permitted")


@needs_fifo
def test_rt_priority_refused_for_the_executor_leaves_every_thread_as_it_was(monkeypatch):
    calls = []

    def refuse(tid: int, policy: int, param) -> None:
        calls.append(tid)
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    monkeypatch.setattr(os, "setpriority", lambda *a: calls.append(a))
    applied, line = apply_rt_priority(50)
    assert not applied and calls == [0]  # the executor's thread tried, nothing else
    assert line.startswith("cannot use SCHED_FIFO priority 50: Operation not permitted")
    assert line.endswith("; running with the normal scheduler")


@needs_fifo
def test_rt_priority_says_what_each_thread_got(monkeypatch):
    calls, niced = [], []

    def setter(tid: int, policy: int, param) -> None:
        if tid == 18:
            raise PermissionError(1, "Operation not permitted")
        calls.append((tid, policy, param.sched_priority))

    monkeypatch.setattr(os, "sched_setscheduler", setter)
    monkeypatch.setattr(os, "setpriority", lambda which, tid, nice: niced.append((tid, nice)))
    monkeypatch.setattr(scheduling, "threads", lambda: FAST_DDS_THREADS)
    import threading

    release = threading.Event()
    other = threading.Thread(target=release.wait)
    other.start()
    try:
        applied, line = apply_rt_priority(50)
    finally:
        release.set()
        other.join()
    assert applied
    assert calls[0] == (0, FIFO, 50)  # the executor's thread first
    assert calls[1:] == [(13, FIFO, 49), (14, FIFO, 49), (15, FIFO, 49), (16, FIFO, 49)]
    assert (other.native_id, MIDDLEWARE_NICE) in niced  # every other thread: nice -10
    assert threading.get_native_id() not in [tid for tid, _ in niced]
    assert line == ("SCHED_FIFO priority 50 for the executor's thread, 49 for 4 of the "
                    "middleware's threads (receive, events), nice -10 for the others "
                    "(cannot give the middleware's thread dds.shm.7000 SCHED_FIFO "
                    "priority 49: Operation not permitted)")


def _nice(pid: int, tid: object) -> int:
    with open(f"/proc/{pid}/task/{tid}/stat") as f:
        return int(f.read().rsplit(")", 1)[1].split()[16])


def _comm(pid: int, tid: object) -> str:
    with open(f"/proc/{pid}/task/{tid}/comm") as f:
        return f.read().strip()


TRY_FIFO = ("import os\ntry:\n    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(7))\n"
            "    print('yes')\nexcept OSError:\n    print('no')\n")


@pytest.mark.ros
@needs_fifo
def test_a_node_with_rt_priority_runs_its_executor_thread_under_sched_fifo(tmp_path):
    pytest.importorskip("rclpy")
    from ros_helpers import NodeProcess, unique_ns

    allowed = subprocess.run([sys.executable, "-c", TRY_FIFO], capture_output=True,
                             text=True, check=True).stdout.strip() == "yes"
    proc = NodeProcess("controller", tmp_path, ns=unique_ns("rt"), params={"rt_priority": 7})
    try:
        if allowed:
            assert proc.wait_for_output("SCHED_FIFO priority 7 for the executor's thread",
                                        30.0), proc.output()
            pid = proc.popen.pid  # the main thread's id: it runs the executor
            assert os.sched_getscheduler(pid) == os.SCHED_FIFO
            assert os.sched_getparam(pid).sched_priority == 7
            dds = {int(t): _comm(pid, t) for t in os.listdir(f"/proc/{pid}/task")
                   if _comm(pid, t).startswith("dds.")}  # Fast DDS names its threads
            fifo = {t: n for t, n in dds.items() if MIDDLEWARE_FIFO.fullmatch(n)}
            if os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") == "rmw_fastrtps_cpp":
                # its receive threads and its event thread...
                assert any(n.startswith(("dds.shm.", "dds.udp.")) for n in fifo.values())
                assert any(n.startswith("dds.ev.") for n in fifo.values()), dds
                assert set(dds) - set(fifo), dds  # ...and others (watchdog, sender)
            for tid, name in dds.items():
                if tid in fifo:  # just below the executor's thread
                    assert os.sched_getscheduler(tid) == os.SCHED_FIFO, name
                    assert os.sched_getparam(tid).sched_priority == 6, name
                else:  # the normal scheduler, at a higher weight
                    assert os.sched_getscheduler(tid) == os.SCHED_OTHER, name
                    assert _nice(pid, tid) == MIDDLEWARE_NICE, name
            assert proc.wait_for_output(f"6 for {len(fifo)} of the middleware's threads",
                                        30.0), proc.output()
        else:
            assert proc.wait_for_output("cannot use SCHED_FIFO priority 7", 30.0), \
                proc.output()
            assert os.sched_getscheduler(proc.popen.pid) == os.SCHED_OTHER
        assert proc.wait_for_output("controller (nominal", 30.0), proc.output()
    finally:
        assert proc.stop() == 0, proc.output()


@pytest.mark.ros
def test_rt_priority_out_of_range_is_refused_at_start(tmp_path):
    pytest.importorskip("rclpy")
    from ros_helpers import NodeProcess, unique_ns

    proc = NodeProcess("actuator", tmp_path, ns=unique_ns("rt"), params={"rt_priority": 100})
    assert proc.popen.wait(timeout=60) == 2, proc.output()
    out = proc.output()
    assert "rt_priority" in out and "99" in out and "Traceback" not in out, out


def test_freeze_start_heap_collects_the_garbage_then_freezes_what_is_alive():
    import gc
    import weakref

    from hyst_vsc_ros.nodes.spin import freeze_start_heap

    class Thing:
        pass

    garbage, alive = Thing(), Thing()
    garbage.me = garbage  # a cycle: only the collector frees it
    gone = weakref.ref(garbage)
    del garbage
    try:
        freeze_start_heap()
        assert gone() is None  # collected before the freeze, not frozen with it
        assert gc.get_freeze_count() > 0
        # a frozen object is out of every generation: no collection walks it
        assert not any(o is alive for o in gc.get_objects())
    finally:
        gc.unfreeze()
    assert any(o is alive for o in gc.get_objects())


FROZEN_NODE = """
import gc, sys
from rclpy.node import Node
from hyst_vsc_ros.nodes.spin import run_nodes

class Probe(Node):
    def __init__(self):
        super().__init__("freeze_probe")
        self.finished = False
        self.create_timer(0.01, self.tick)

    def tick(self):
        # the node was built before the spin: frozen with the rest of the start-up heap
        print("frozen" if gc.get_freeze_count() > 0
              and not any(o is self for o in gc.get_objects()) else "not frozen", flush=True)
        self.finished = True

sys.exit(run_nodes(lambda: [Probe()], ["probe"], "probe", own_process=True))
"""


@pytest.mark.ros
def test_a_node_process_spins_with_its_start_up_heap_frozen():
    pytest.importorskip("rclpy")
    out = subprocess.run([sys.executable, "-c", FROZEN_NODE], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["frozen"], out.stdout + out.stderr


#: Runs a command without CAP_SYS_NICE (util-linux ``setpriv``): SCHED_FIFO refused.
NO_SYS_NICE = ["setpriv", "--bounding-set", "-sys_nice", "--inh-caps", "-sys_nice"]


def _refused_here() -> bool:
    """True when a child started with :data:`NO_SYS_NICE` may not use SCHED_FIFO."""
    import shutil

    if shutil.which("setpriv") is None:
        return False
    done = subprocess.run([*NO_SYS_NICE, sys.executable, "-c", TRY_FIFO], capture_output=True,
                          text=True)
    return done.returncode == 0 and done.stdout.strip() == "no"


@pytest.mark.ros
@needs_fifo
def test_a_node_that_may_not_use_sched_fifo_warns_and_runs_with_the_normal_scheduler(tmp_path):
    """The refused path for real: no thread of the process gets SCHED_FIFO (neither the
    executor's nor the middleware's), the node says why, runs on and stops with 0."""
    pytest.importorskip("rclpy")
    from ros_helpers import FIG3, PY, NodeProcess, unique_ns

    if not _refused_here():
        pytest.skip("cannot start a process without CAP_SYS_NICE here (setpriv)")
    ns = unique_ns("rt_refused")
    argv = [*NO_SYS_NICE, PY, "-m", "hyst_vsc_ros.nodes.controller_node", "--ros-args",
            "-r", f"__ns:={ns}", "--params-file", str(FIG3), "-p", "rt_priority:=7"]
    proc = NodeProcess("controller", tmp_path, ns=ns, argv=argv)
    try:
        assert proc.wait_for_output("cannot use SCHED_FIFO priority 7: Operation not "
                                    "permitted", 30.0), proc.output()
        assert proc.wait_for_output("controller (nominal", 30.0), proc.output()
        pid = proc.popen.pid  # setpriv execs the interpreter: the same process
        tasks = os.listdir(f"/proc/{pid}/task")
        assert any(_comm(pid, t).startswith("dds.") for t in tasks) or os.environ.get(
            "RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") != "rmw_fastrtps_cpp"
        for tid in tasks:
            assert os.sched_getscheduler(int(tid)) == os.SCHED_OTHER, _comm(pid, tid)
        assert "running with the normal scheduler" in proc.output()
        assert "for the executor's thread" not in proc.output()  # no success line
    finally:
        assert proc.stop() == 0, proc.output()
