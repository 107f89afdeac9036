"""The waits of the test helpers (ros_helpers): on events, complete, with deadlines.

No ROS here: child processes that write and exit, and a thread that notifies.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time

from ros_helpers import Notifier, ProcessOutput, exit_event, stderr_at_exit, wait_processes_end

#: A child that writes a line, then a second one once it reads a line on stdin, then
#: writes 300 KiB (more than a default pipe holds) and exits.
CHILD = """
import sys
print("first", flush=True)
sys.stdin.readline()
print("second", flush=True)
sys.stdout.write("x" * 300_000 + "\\nlast\\n")
"""


def _child() -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", CHILD], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)


def test_output_is_waited_for_as_it_comes_and_is_complete_at_the_exit(tmp_path):
    proc = _child()
    log = tmp_path / "child.log"
    out = ProcessOutput(proc, proc.stdout, log)
    try:
        assert out.wait_for(lambda: "first\n" in out.text(), 30)
        assert "second" not in out.text() and not out.ended.is_set()
        proc.stdin.write(b"go\n")
        proc.stdin.close()
        assert proc.wait(timeout=30) == 0
        # all it wrote before it exited, though no thread may have read it yet
        assert out.text() == "first\nsecond\n" + "x" * 300_000 + "\nlast\n"
        assert out.ended.wait(30)
    finally:
        proc.kill()
        proc.wait()
    assert log.read_text() == out.text()


def test_a_wait_ends_at_the_exit_not_at_its_deadline():
    proc = subprocess.Popen([sys.executable, "-c", "print('bye')"], stdout=subprocess.PIPE)
    out = ProcessOutput(proc, proc.stdout)
    t0 = time.monotonic()
    assert not out.wait_for(lambda: "never" in out.text(), 60)
    assert time.monotonic() - t0 < 30 and out.ended.is_set() and out.text() == "bye\n"
    proc.wait()


def test_exit_of_processes_is_an_event():
    notifier = Notifier()
    sleeper = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"],
                               stdin=subprocess.PIPE)
    ended = exit_event(sleeper, notifier)
    try:
        assert not wait_processes_end([sleeper.pid], 0.05)  # its deadline: still running
        assert not ended.is_set()
        sleeper.stdin.close()  # EOF: it exits
        assert notifier.wait_until(ended.is_set, 60)
        assert wait_processes_end([sleeper.pid], 0)  # ended (not reaped yet)
    finally:
        sleeper.kill()
        sleeper.wait()
    assert wait_processes_end([sleeper.pid], 0)  # reaped: gone


def test_a_notification_between_check_and_wait_is_not_lost():
    """The state changes, then notify: however the threads interleave, the waiter sees it."""
    for _ in range(200):
        notifier = Notifier()
        box: list[int] = []

        def change(n: Notifier = notifier, b: list[int] = box) -> None:
            b.append(1)
            n.notify()

        thread = threading.Thread(target=change)
        thread.start()
        assert notifier.wait_until(lambda b=box: bool(b), 30)
        thread.join()


def _stderr_child(code: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", code], stderr=subprocess.PIPE, text=True)


def test_stderr_at_exit_is_all_of_it_and_a_process_that_hangs_fails_the_test():
    said = "import sys; print('one', file=sys.stderr); print('two', file=sys.stderr)"
    assert stderr_at_exit(_stderr_child(said), 60) == "one\ntwo\n"
    hung = _stderr_child("import signal, sys; print('up', file=sys.stderr, flush=True); "
                  "signal.pause()")
    try:
        stderr_at_exit(hung, 1.0)
    except AssertionError as err:
        assert "did not exit within 1 s: up" in str(err), err
    else:
        raise AssertionError("a process that never exits passed")
    assert hung.returncode == -15  # ended by SIGTERM, not left running
