"""The bag directory on disk: created or replaced safely, and the file the writer fills.

:func:`prepare_directory` creates a bag directory, replacing an old one only when it holds
nothing but bag files.  :class:`FileSink` is the MCAP file, written without user-space
buffering so that every finished chunk is in the kernel, safe from a killed process.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

#: The files besides ``*.mcap`` that a bag directory written here holds.
_BAG_FILE_NAMES = frozenset({"metadata.yaml", "metadata.yaml.tmp"})


class FileSink:
    """Append-only file without user-space buffering.

    The MCAP writer hands over whole records (a finished chunk, its message indexes, a
    metadata record), so every ``write`` is one system call and the data is in the
    kernel, safe from a killed process, as soon as the chunk is full.
    """

    def __init__(self, path: Path) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._pos = 0

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data).cast("B")
        total = len(view)
        while view:
            written = os.write(self._fd, view)
            view = view[written:]
        self._pos += total
        return total

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        """Nothing is buffered here; kept because the MCAP writer calls it."""

    def close(self) -> None:
        try:
            os.fsync(self._fd)
        finally:
            os.close(self._fd)


def prepare_directory(path: Path, *, overwrite: bool) -> None:
    """Create the bag directory ``path``; with ``overwrite``, replace an old bag there.

    Raises
    ------
    FileExistsError
        ``path`` exists and ``overwrite`` is false, or it is not a directory of bag files.
    """
    if check_replaceable(path, overwrite=overwrite):
        shutil.rmtree(path)
    path.mkdir(parents=True)


def check_replaceable(path: Path, *, overwrite: bool) -> bool:
    """Whether :func:`prepare_directory` will replace an old bag at ``path`` (False:
    nothing there); raises as it does, without touching anything."""
    if not (path.exists() or path.is_symlink()):
        return False
    if not overwrite:
        raise FileExistsError(
            f"bag path {path} already exists; choose another name or pass overwrite=True"
        )
    if not path.is_dir() or path.is_symlink():
        raise FileExistsError(
            f"bag path {path} exists and is not a bag directory; refusing to replace it"
        )
    foreign = [p.name for p in path.iterdir() if not _is_bag_file(p)]
    if foreign:
        raise FileExistsError(
            f"bag path {path} holds more than a bag ({', '.join(sorted(foreign)[:5])}); "
            "refusing to delete it even with overwrite=True"
        )
    return True


def _is_bag_file(path: Path) -> bool:
    """A file a BagWriter creates: ``*.mcap``, ``metadata.yaml`` or its temporary."""
    return path.is_file() and (path.suffix == ".mcap" or path.name in _BAG_FILE_NAMES)
