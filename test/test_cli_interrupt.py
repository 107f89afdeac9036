"""Ctrl-C during a command: one line, exit code 130, no traceback (not even from the
workers of a local pool), and nothing cut short left looking complete.

The commands run as a user runs them: the installed ``hyst-vsc`` in a process group of
its own with SIGINT at its default, and SIGINT goes to the whole group, as a terminal
sends it.  Each waits for its progress bar to count work done (a condition with a
deadline, never a fixed sleep) before the interrupt.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from hyst_vsc_ros.io.bag import open_bag
from hyst_vsc_ros.io.runlog import RUN_END_RECORD, load_run, write_sim_log
from hyst_vsc_ros.offline import Run

ROOT = Path(__file__).resolve().parent.parent
FIG3 = ROOT / "config" / "fig3.yaml"
EXE = Path(sys.executable).with_name("hyst-vsc")
DEADLINE = 180.0


def _interrupt_when(argv: list[str], started: str, cwd: Path) -> tuple[int, str]:
    """Run ``hyst-vsc argv``; once its stderr matches ``started``, SIGINT its process
    group; return (exit code, stderr)."""
    def default_sigint() -> None:  # a shell's background job would inherit SIG_IGN
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    proc = subprocess.Popen([str(EXE), *argv], cwd=cwd, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, start_new_session=True,
                            preexec_fn=default_sigint)
    seen: list[str] = []
    matched = threading.Event()

    def read() -> None:
        buf = b""
        while chunk := proc.stderr.read1(4096):
            buf += chunk
            seen.append(chunk.decode(errors="replace"))
            if re.search(started, buf.decode(errors="replace")):
                matched.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        assert matched.wait(DEADLINE), f"never matched {started!r}: {''.join(seen)}"
        assert proc.poll() is None, f"ended before the interrupt: {''.join(seen)}"
        os.killpg(proc.pid, signal.SIGINT)
        code = proc.wait(timeout=DEADLINE)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    reader.join(timeout=10)
    return code, "".join(seen)


@pytest.mark.slow
@pytest.mark.parametrize("engine", ["batch", "scalar"])  # two kinds of pool
def test_ctrl_c_during_a_sweep_on_a_pool_ends_it_with_one_line_and_writes_nothing(
        engine, tmp_path):
    # runs counted by the bar: the pool's workers are inside their tasks
    code, err = _interrupt_when(
        ["sweep", str(FIG3), "-n", "20000", "--workers", "2", "--engine", engine,
         "--out", "sweep"], r"\] [1-9]\d*/20000", tmp_path)
    assert code == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    last = err.strip().splitlines()[-1]
    assert last == ("hyst-vsc sweep: interrupted (Ctrl-C) before it finished: no output of "
                    "it is complete"), err
    assert not (tmp_path / "sweep").exists()


@pytest.mark.slow
def test_ctrl_c_while_simulate_writes_its_log_leaves_a_log_that_says_so(tmp_path):
    code, err = _interrupt_when(
        ["simulate", str(FIG3), "--duration", "200", "--out", "run"],
        r"writing the log \[[#-]+\] [1-9]\d*/", tmp_path)
    assert code == 130, err
    assert "Traceback" not in err, err
    assert "run/log holds the first part of the run and says so" in err
    assert not (tmp_path / "run" / "report.json").exists()
    run = load_run(tmp_path / "run" / "log")  # every record of it reads back
    c = run.completeness
    assert not c["complete"] and c["stop_reason"] == "interrupted"
    assert 0 < run.t[-1] < 200 and c["planned_duration_s"] == 200.0


def test_an_interrupt_while_a_log_is_written_stops_between_samples(tmp_path):
    """SIGINT arrives while samples are written: the writer stops at the next sample
    boundary (no cut record), closes the bag and records how the run ended."""
    run = Run.from_file(FIG3, {"experiment.duration": 3.0})
    res = run.simulate()

    def progress(done: int, total: int) -> None:
        if done == 2000:
            os.kill(os.getpid(), signal.SIGINT)  # handled at once, in this thread

    before = signal.getsignal(signal.SIGINT)
    with pytest.raises(KeyboardInterrupt):
        write_sim_log(res, tmp_path / "log", run.effective_config(), progress=progress)
    assert signal.getsignal(signal.SIGINT) is before  # restored
    end = open_bag(tmp_path / "log").metadata()[RUN_END_RECORD]
    assert end["reason"] == "interrupted" and end["planned_duration_s"] == "3.0"
    back = load_run(tmp_path / "log")
    # samples 0 .. 1999 were written whole, each on every topic; sample 2000 not at all
    assert len(back.t) == 2000  # t goes through integer nanoseconds
    np.testing.assert_array_equal(np.round(back.t * 1e9), np.round(res.t[:2000] * 1e9))
    np.testing.assert_array_equal(back.x, res.x[:2000])
    np.testing.assert_array_equal(back.u, res.u[:2000])
    assert "the run ended: interrupted (Ctrl-C while the offline log was written, after " \
           "t = 1.999 s)" in back.completeness["banner"]


def test_a_log_written_without_interrupt_has_no_run_end_record(tmp_path):
    run = Run.from_file(FIG3, {"experiment.duration": 0.01})
    seen: list[int] = []
    write_sim_log(run.simulate(), tmp_path / "log", run.effective_config(),
                  progress=lambda done, total: seen.append(done))
    assert RUN_END_RECORD not in open_bag(tmp_path / "log").metadata()
    assert seen == [0, 11] and load_run(tmp_path / "log").completeness["complete"]


def test_a_log_made_by_another_command_meanwhile_is_refused_not_a_traceback(
        tmp_path, capsys, monkeypatch):
    """Two ``simulate --out same`` at once: both find ``same`` free, one makes
    ``same/log`` first; the other said so with a traceback of the bag writer."""
    from hyst_vsc_ros.cli import main as cli

    out = tmp_path / "same"
    simulate = Run.simulate

    def and_the_other_command_writes(self, *args, **kwargs):
        (out / "log").mkdir(parents=True)
        (out / "log" / "metadata.yaml").write_text("the other run's")
        return simulate(self, *args, **kwargs)

    monkeypatch.setattr(Run, "simulate", and_the_other_command_writes)
    assert cli(["simulate", str(FIG3), "--duration", "0.01", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and err[0].startswith("simulating"), err  # the one line
    assert "already exists" in err[1] and "nothing overwritten" in err[1], err
    assert (out / "log" / "metadata.yaml").read_text() == "the other run's"
    assert sorted(p.name for p in out.iterdir()) == ["log"]
