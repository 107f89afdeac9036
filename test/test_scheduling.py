"""The ``rt_priority`` parameter (hyst_vsc_ros.nodes.scheduling): SCHED_FIFO for a node.

The policy is checked with a fake ``sched_setscheduler`` (no privilege needed); a live
controller process with ``rt_priority: 7`` is then read back from ``/proc``: its
executor's (main) thread under SCHED_FIFO at 7 and the middleware's threads under the
normal scheduler where this machine lets a process do that (a child process tries
first), else a warning and the normal scheduler.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from hyst_vsc_ros.nodes.scheduling import (
    MIDDLEWARE_NICE,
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
            dds = [int(t) for t in os.listdir(f"/proc/{pid}/task")
                   if _comm(pid, t).startswith("dds.")]  # Fast DDS names its threads
            if os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") == "rmw_fastrtps_cpp":
                assert dds  # the middleware's threads (receive, discovery, writer)...
            for tid in dds:  # ...keep the normal scheduler, at a higher weight
                assert os.sched_getscheduler(tid) == os.SCHED_OTHER, _comm(pid, tid)
                assert _nice(pid, tid) == MIDDLEWARE_NICE, _comm(pid, tid)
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
