"""Half-created Fast DDS shared-memory segments: find them, and remove them.

Fast DDS's shared-memory transport keeps one segment per participant port in
``/dev/shm`` (``fastrtps_port<N>``, ``fastrtps_<16 hex digits>``), created with Boost's
``managed_shared_memory``: the file is created, sized, and its first 32-bit word set to
"initialized" (2) once its header is built.  A process killed (SIGKILL) between the
creation and that last step leaves a file whose word stays 0 (uninitialized) or 1
(initializing), or whose size stays 0.  The next participant that is given the same port
opens the file and waits, without a deadline, for the word to become 2: it hangs for
ever inside ``rmw_create_node`` (seen here: a test process spinning in
``boost::interprocess::spin_wait::yield`` under ``SharedMemGlobal::open_port_internal``).

Such a file belongs to no one: no process has it open (the creator keeps its descriptor
for the segment's life).  :func:`stale_segments` lists the files that are half-created,
not open in any process, and older than a few seconds; :func:`remove_stale_segments`
unlinks them.  Segments that were fully created are left alone: Fast DDS checks those
itself.  Linux only (``/proc``); elsewhere both return an empty list.
"""

from __future__ import annotations

import os
import re
import struct
import time
from pathlib import Path

__all__ = ["SHM_DIR", "stale_segments", "remove_stale_segments"]

SHM_DIR = Path("/dev/shm")
#: Boost.Interprocess's state word at offset 0 of a managed segment: 2 = initialized.
_INITIALIZED = 2
_SEGMENT = re.compile(r"fastrtps_(port\d+|[0-9a-f]{16})")


def _open_files() -> set[str]:
    """Every path that some process on this machine has open (from ``/proc/*/fd``)."""
    paths: set[str] = set()
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        fd_dir = f"/proc/{pid}/fd"
        try:
            fds = os.listdir(fd_dir)
        except OSError:
            continue
        for fd in fds:
            try:
                paths.add(os.readlink(f"{fd_dir}/{fd}"))
            except OSError:
                continue
    return paths


def _half_created(path: Path) -> bool:
    try:
        with path.open("rb") as f:
            head = f.read(4)
    except OSError:
        return False
    return len(head) < 4 or struct.unpack("=I", head)[0] != _INITIALIZED


def stale_segments(directory: Path = SHM_DIR, min_age_s: float = 5.0) -> list[Path]:
    """Half-created Fast DDS segments in ``directory`` that no process has open and that
    were last changed more than ``min_age_s`` seconds ago (module docstring)."""
    if not directory.is_dir() or not os.path.isdir("/proc"):
        return []
    now = time.time()
    candidates = []
    for path in directory.iterdir():
        if not _SEGMENT.fullmatch(path.name):
            continue
        try:
            if now - path.stat().st_mtime < min_age_s:
                continue
        except OSError:
            continue
        if _half_created(path):
            candidates.append(path)
    if not candidates:
        return []
    held = _open_files()
    return [p for p in candidates if str(p) not in held]


def remove_stale_segments(directory: Path = SHM_DIR, min_age_s: float = 5.0) -> list[Path]:
    """Unlink what :func:`stale_segments` finds; returns the paths removed."""
    removed = []
    for path in stale_segments(directory, min_age_s):
        try:
            path.unlink()
        except OSError:
            continue
        removed.append(path)
    return removed
