"""Progress output for the commands (presentation only; core code takes a callback).

:func:`stdout_gone` ends the output of a command whose reader left (``| head``);
:func:`end_open_line` ends the line of a bar that an interrupt left open.

Core functions that run for a while accept ``progress: callable(done, total) | None``
and never print.  :class:`ProgressBar` is such a callable: it draws
``label [#####-----] 50/100 (50%) 3.2 s, eta 3.2 s`` on a stream (stderr by default).
"""

from __future__ import annotations

import math
import os
import sys
import time
from typing import TextIO

__all__ = ["ProgressBar", "end_open_line", "stdout_gone"]

#: The bars drawn and not yet closed (their line has no newline yet).
_OPEN: set[ProgressBar] = set()


class ProgressBar:
    """A minimal text progress bar with the elapsed time and an ETA.

    Redraws at most every ``min_interval`` seconds (and at the end) on ``stream``.
    Use it as ``progress=bar`` (``bar(done, total)`` sets the count) or with
    :meth:`update` (adds to it).
    """

    def __init__(self, total: int, stream: TextIO | None = None, label: str = "monte carlo",
                 width: int = 30, min_interval: float = 0.2) -> None:
        self.total, self.done = int(total), 0
        self.stream = stream if stream is not None else sys.stderr
        self.label, self.width, self.min_interval = label, int(width), float(min_interval)
        self.start = time.perf_counter()
        self._last = -math.inf
        self._shown = -1
        self._draw(force=True)

    def __call__(self, done: int, total: int | None = None) -> None:
        """Progress callback: ``done`` of ``total`` (total may change, e.g. steps vs runs)."""
        if total is not None and int(total) != self.total:
            self.total, self.done = int(total), 0
        self.done = min(self.total, max(self.done, int(done)))  # sources may lag
        self._draw(force=self.done == self.total)

    def update(self, k: int = 1) -> None:
        self.done = min(self.total, self.done + k)
        self._draw(force=self.done == self.total)

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self.start

    def _draw(self, force: bool = False) -> None:
        now = time.perf_counter()
        if not force and now - self._last < self.min_interval:
            return
        if force and self._shown == self.done and self.done == self.total and self.total:
            return  # the final state is drawn once
        self._last = now
        self._shown = self.done
        _OPEN.add(self)
        elapsed = now - self.start
        frac = self.done / self.total if self.total else 1.0
        filled = round(frac * self.width)
        eta = elapsed / self.done * (self.total - self.done) if self.done else math.nan
        eta_txt = f"eta {eta:.1f} s" if math.isfinite(eta) else "eta ?"
        self.stream.write(f"\r{self.label} [{'#' * filled}{'-' * (self.width - filled)}] "
                          f"{self.done}/{self.total} ({100 * frac:3.0f}%) "
                          f"{elapsed:.1f} s, {eta_txt}  ")
        self.stream.flush()

    def close(self) -> None:
        if self._shown != self.done:
            self._draw(force=True)
        self.stream.write("\n")
        self.stream.flush()
        _OPEN.discard(self)


def end_open_line() -> None:
    """End the line of every bar still open (an interrupt stopped its command), so that
    what is said next starts on a line of its own."""
    for bar in list(_OPEN):
        bar.stream.write("\n")
        bar.stream.flush()
        _OPEN.discard(bar)


def stdout_gone() -> None:
    """Point stdout at /dev/null after its reader left (a BrokenPipeError), so that the
    interpreter's last flush raises no second one."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)
