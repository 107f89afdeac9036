"""Outputs claimed by one command at a time: two commands writing one output at once
would mix their files (a report's JSON of one log and its PNG of the other).

:func:`claim_output` takes an exclusive ``flock`` on a lock file named after the
output's absolute path, in a directory of the temporary directory (the output's own
directory gets nothing); the kernel drops the lock when the process ends, however it
ends.  A second command claiming the same path is refused, naming the first one's pid.
:func:`release_outputs` gives them all back (the command line calls it when a command
ends, so that commands run one after the other in one process do not refuse each other).
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import tempfile
from pathlib import Path

__all__ = ["claim_output", "release_outputs"]

#: The output paths this process writes now, each with the descriptor holding its lock.
_CLAIMED: dict[str, int] = {}


def _lock_dir() -> Path:
    where = Path(tempfile.gettempdir()) / f"hyst-vsc-outputs-{os.getuid()}"
    where.mkdir(mode=0o700, exist_ok=True)
    return where


def claim_output(path: str | Path) -> None:
    """Hold the lock of output ``path`` until :func:`release_outputs` or the end of the
    process; FileExistsError if another process holds it."""
    key = os.path.abspath(path)
    if key in _CLAIMED:
        return
    name = hashlib.sha256(key.encode()).hexdigest()[:32] + ".lock"
    fd = os.open(_lock_dir() / name, os.O_RDWR | os.O_CREAT, 0o600)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
        os.close(fd)
        why = (f"{path} is being written by another command of this package (pid "
               f"{holder}); wait for it or choose another output")
        raise FileExistsError(why) from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, str(os.getpid()).encode(), 0)
    _CLAIMED[key] = fd


def release_outputs() -> None:
    """Give back every output this process claimed."""
    while _CLAIMED:
        _, fd = _CLAIMED.popitem()
        os.close(fd)  # closing the last descriptor drops the flock
