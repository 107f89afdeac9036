"""Test environment shared by every test file (loaded by pytest before any test module).

Network rule: every rclpy process of a test run -- this one and every subprocess, which
inherit the environment -- keeps DDS discovery on this machine
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) and uses the run's ``ROS_DOMAIN_ID``: the
outer environment's if it sets one, else one this run claims (:func:`claim_domain`), so
that runs on the same machine, even started at the same moment, do not see each other.
Plots render off-screen.
"""

from __future__ import annotations

import os
import signal
import socket
import sys
import warnings
from pathlib import Path

import pytest


def claim_domain() -> tuple[int, socket.socket | None]:
    """A ROS domain that no process on this machine uses, and a socket that holds it:
    the claim ``hyst-vsc bringup`` makes (:mod:`hyst_vsc_ros.commands.domain`; the bind
    is atomic, so two test runs that look at the same moment cannot both claim it, and
    the claim ends with this process)."""
    from hyst_vsc_ros.commands.domain import claim_free_domain

    claim = claim_free_domain()
    if claim is None:
        return os.getpid() % 90 + 5, None  # every domain busy: fall back to the old rule
    return claim


_DOMAIN = os.environ.get("ROS_DOMAIN_ID", "").strip()
if _DOMAIN.isdigit():
    DOMAIN_ID, _DOMAIN_CLAIM = int(_DOMAIN), None
else:
    DOMAIN_ID, _DOMAIN_CLAIM = claim_domain()
os.environ["ROS_DOMAIN_ID"] = str(DOMAIN_ID)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("MPLBACKEND", "Agg")

# test helpers (ros_helpers, reference) import as top-level modules
sys.path.insert(0, str(Path(__file__).resolve().parent))


def pytest_report_header(config):
    how = "from the environment" if _DOMAIN.isdigit() else (
        "claimed: no other process on this machine uses it" if _DOMAIN_CLAIM is not None
        else "every domain looked busy: from the pid")
    return f"ROS_DOMAIN_ID={DOMAIN_ID} ({how}), ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST"


_ctrl_c = False  # SIGINT or SIGTERM has come (pytest_sessionstart)


def pytest_sessionstart(session):
    """Ctrl-C (SIGINT) and SIGTERM (``timeout``, a CI job cancelled) stop the run after
    the test they interrupt, through the tests' own cleanup.

    pytest stops on a ``KeyboardInterrupt`` that leaves a test, but a test's ``finally:
    assert proc.stop() == 0`` replaces it by an AssertionError (the node got the SIGINT
    too, or was cut in its start-up), and the run would go on with the next test.
    SIGTERM would end pytest at once: no ``finally``, no atexit, and every node started
    in a session of its own (:class:`ros_helpers.NodeProcess`) would run on for ever.
    A signal that is ignored (SIGINT in a background job of a non-interactive shell)
    stays ignored."""
    def interrupt(signum, frame):
        global _ctrl_c
        _ctrl_c = True
        raise KeyboardInterrupt(signal.Signals(signum).name)

    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(sig) in (signal.default_int_handler, signal.SIG_DFL):
            previous[sig] = signal.signal(sig, interrupt)

    def restore_in_child() -> None:
        # a child forked by a test keeps the usual actions: Pool.terminate() SIGTERMs
        # its workers and waits for them to die (with this handler one lived on, in a
        # queue lock, and the run hung)
        for sig, handler in previous.items():
            try:
                signal.signal(sig, handler)
            except ValueError:  # forked from a thread other than the main one
                pass

    os.register_at_fork(after_in_child=restore_in_child)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    yield
    if _ctrl_c:
        item.session.shouldstop = "interrupted by a signal (SIGINT or SIGTERM)"


def pytest_collection_modifyitems(config, items):
    """Every test that starts rclpy processes (marker ``ros``) is also ``slow``: the quick
    selection ``-m "not slow"`` stays free of DDS discovery and process start-up."""
    for item in items:
        if item.get_closest_marker("ros") is not None:
            item.add_marker(pytest.mark.slow)


def _children() -> dict[int, int]:
    """pid -> parent pid of every process on the machine (from /proc)."""
    parents = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat", "rb") as f:
                    stat = f.read()
            except OSError:
                continue
            # "pid (comm) state ppid ...": comm may hold spaces and parentheses
            parents[int(entry)] = int(stat[stat.rindex(b")") + 2:].split()[1])
    return parents


def _descendants(root: int) -> list[int]:
    parents = _children()
    found, frontier = [], [root]
    while frontier:
        kids = [pid for pid, ppid in parents.items() if ppid in frontier]
        found += kids
        frontier = kids
    return found


def _running(pid: int) -> bool:
    """Alive and not a zombie (a finished child that its Popen object has not reaped)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read()
    except OSError:
        return False
    return stat[stat.rindex(b")") + 2:stat.rindex(b")") + 3] != b"Z"


def _cmdline(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return f.read().replace(b"\0", b" ").decode(errors="replace").strip()
    except OSError:
        return ""


@pytest.fixture(autouse=True)
def no_half_created_dds_segment():
    """Before each test: remove the Fast DDS shared-memory segments that a killed
    process left half-created (:mod:`hyst_vsc_ros.nodes.fastdds_shm`): a participant
    given such a segment's port waits for it for ever inside ``rmw_create_node``."""
    from hyst_vsc_ros.nodes.fastdds_shm import remove_stale_segments

    removed = remove_stale_segments()
    if removed:
        warnings.warn(f"removed {len(removed)} half-created Fast DDS shared-memory "
                      f"segment(s) left by a killed process: "
                      f"{', '.join(p.name for p in removed)}", stacklevel=1)
    yield


@pytest.fixture(autouse=True, scope="module")
def no_process_outlives_its_module(request):
    """After a test file, no process it started may still run: a node or player left
    behind by a failed test would publish into the next files' tests.  Leftovers are
    killed and named in a warning (multiprocessing's helper processes excepted)."""
    yield
    if not os.path.isdir("/proc"):
        return
    left = [(pid, _cmdline(pid)) for pid in _descendants(os.getpid()) if _running(pid)]
    left = [(pid, cmd) for pid, cmd in left if "multiprocessing" not in cmd]
    # SIGTERM first: a process killed while it creates its DDS participant leaves a
    # half-created shared-memory segment behind (hyst_vsc_ros.nodes.fastdds_shm)
    for pid, _ in left:
        try:
            os.kill(pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
    from ros_helpers import wait_processes_end

    wait_processes_end([pid for pid, _ in left], 10.0)
    for pid, _ in left:
        if _running(pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    if left:
        warnings.warn(f"{request.module.__name__} left {len(left)} process(es) running, "
                      f"killed: {'; '.join(cmd[:120] for _, cmd in left)}", stacklevel=1)
