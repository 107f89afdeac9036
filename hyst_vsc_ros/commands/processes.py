"""Child processes of ``hyst-vsc bringup``: start, watch, stop in order, say why one ended."""

from __future__ import annotations

import contextlib
import signal
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

__all__ = ["ProcSpec", "Proc", "crashed", "report_crash", "start", "stop_all"]


def say(msg: str) -> None:
    print(f"[bringup] {msg}", file=sys.stderr, flush=True)


@dataclass
class ProcSpec:
    """One process to start: a name, its argv and whether it is stopped last."""

    name: str
    argv: list[str]
    last: bool = False  # stopped after every other process (the recorder)


@dataclass
class Proc:
    spec: ProcSpec
    popen: subprocess.Popen
    log: IO[Any] | None
    log_path: Path | None
    returncode: int | None = None
    escalated: str = ""  # "", "SIGTERM" or "SIGKILL"
    asked_to_stop: bool = False
    extra: dict[str, Any] = field(default_factory=dict)


def _pdeathsig() -> Any:
    """A ``preexec_fn`` that makes the child get SIGTERM when bringup dies (Linux), or None.

    libc is loaded here, in the parent: the child only calls ``prctl``.
    """
    try:
        import ctypes

        prctl = ctypes.CDLL("libc.so.6", use_errno=True).prctl
    except (OSError, AttributeError):
        return None

    def setup() -> None:  # pragma: no cover - runs in the child
        prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG

    return setup


_PREEXEC = _pdeathsig()


def start(spec: ProcSpec, env: dict[str, str], log_dir: Path | None) -> Proc:
    log, log_path = None, None
    if log_dir is not None:
        log_path = log_dir / f"{spec.name}.log"
        log = open(log_path, "w")  # closed in _stop_one
    # own process group: a terminal's Ctrl-C reaches bringup only, which stops the
    # processes in order (the recorder last)
    popen = subprocess.Popen(spec.argv, env=env, stdin=subprocess.DEVNULL,
                             stdout=log if log else None,
                             stderr=subprocess.STDOUT if log else None,
                             process_group=0, preexec_fn=_PREEXEC)
    say(f"started {spec.name} (pid {popen.pid})")
    return Proc(spec, popen, log, log_path)


def crashed(procs: list[Proc]) -> Proc | None:
    for p in procs:
        if p.popen.poll() is not None and not p.asked_to_stop:
            p.returncode = p.popen.returncode
            return p
    return None


def _tail(p: Proc, lines: int = 15) -> str:
    if p.log_path is None:
        return ""
    with contextlib.suppress(OSError):
        p.log.flush() if p.log else None
        text = p.log_path.read_text(errors="replace").splitlines()[-lines:]
        return "\n".join("    " + t for t in text)
    return ""


def _reason(p: Proc) -> str:
    """The node's last error line (from its log), if there is one."""
    if p.log_path is None:
        return ""
    with contextlib.suppress(OSError):
        if p.log:
            p.log.flush()
        for line in reversed(p.log_path.read_text(errors="replace").splitlines()):
            if "[ERROR]" in line or "error:" in line:
                return line.split("]: ", 1)[-1].strip()
    return ""


def report_crash(p: Proc) -> int:
    """Say which node stopped and why; the exit code for it (2 if the node chose 2)."""
    why = _reason(p)
    p.extra["reason"] = why
    say(f"error: {p.spec.name} stopped with exit code {p.returncode}"
         + (f": {why}" if why else " (its last lines are in its output above)"))
    tail = _tail(p)
    if tail and not why:
        say(f"last lines of {p.log_path}:\n{tail}")
    return 2 if p.returncode == 2 else 1


def _stop_one(p: Proc, grace: float) -> None:
    p.asked_to_stop = True
    if p.popen.poll() is None:
        for sig, name in ((signal.SIGINT, ""), (signal.SIGTERM, "SIGTERM"),
                          (signal.SIGKILL, "SIGKILL")):
            with contextlib.suppress(ProcessLookupError):
                p.popen.send_signal(sig)
            p.escalated = name
            try:
                p.popen.wait(timeout=grace)
                break
            except subprocess.TimeoutExpired:
                continue
        else:
            p.popen.wait()
    p.returncode = p.popen.returncode if p.returncode is None else p.returncode
    if p.log:
        p.log.close()


def stop_all(procs: list[Proc], grace: float) -> int:
    """Stop the nodes (reverse start order), then the ``last`` ones; 1 if any failed."""
    order = [p for p in reversed(procs) if not p.spec.last]
    order += [p for p in procs if p.spec.last]
    code = 0
    for p in order:
        was_running = p.popen.poll() is None and not p.asked_to_stop
        _stop_one(p, grace)
        how = f" after {p.escalated}" if p.escalated else ""
        if p.returncode != 0 or p.escalated == "SIGKILL" or not was_running:
            code = 1
            say(f"{p.spec.name}: exit code {p.returncode}{how}"
                 + ("" if was_running else " (had already exited)"))
        else:
            say(f"{p.spec.name}: stopped cleanly{how}")
    return code
