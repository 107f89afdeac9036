"""What a command may start: sizes bounded by the parameter table's ranges and by memory.

Each command checks its sizes here before any work (docs/user-guide.md, "Bad input"):
a duration within ``experiment.duration``'s range, counts of runs, grid points and
samples whose memory (estimated from what the simulators keep per run and per step)
fits in the memory available now.  A size that does not fit is refused with what it
would need, so the user can shorten it instead of waiting for a MemoryError.
"""

from __future__ import annotations

import math
import os
from typing import Any

from ..experiment import SPECS

__all__ = ["BATCH_BYTES_PER_STEP", "MAX_DURATION", "RUN_SUMMARY_BYTES", "SINGLE_BYTES_PER_STEP",
           "available_memory", "check_duration", "check_memory", "check_period", "format_bytes",
           "steps"]

#: The batch simulator's record per run and step: 9 float64 series, a segment code and
#: two flags (core/batch_sim.py), plus the working copies of one step.
BATCH_BYTES_PER_STEP = 9 * 8 + 3 + 8
#: One offline run (``Run.simulate``) per step: its float64 series, object arrays of
#: segment and region names, and the run log's messages written from them.
SINGLE_BYTES_PER_STEP = 400
#: What a sweep, certificate or design map keeps of each run once it is done (metrics,
#: parameters, initial state), an upper estimate.
RUN_SUMMARY_BYTES = 4096
#: The longest run of the parameter table (``experiment.duration``), seconds.
MAX_DURATION = float(SPECS["experiment.duration"].hi)


def available_memory() -> int:
    """Bytes of memory available to a new allocation now (``MemAvailable``)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 1 << 62  # unknown: do not refuse on memory


def format_bytes(n: float) -> str:
    """``3.2 GB``-style size (powers of 1024)."""
    for unit in ("B", "KB", "MB", "GB", "TB", "PB"):
        if abs(n) < 1024 or unit == "PB":
            return f"{n:.3g} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024
    return f"{n:.3g} PB"


def check_memory(what: str, need: float, hint: str = "") -> None:
    """Raise :class:`ValueError` when ``need`` bytes exceed the memory available."""
    have = available_memory()
    if not math.isfinite(need) or need > have:
        raise ValueError(f"{what} would need about {format_bytes(need)} of memory, "
                         f"{format_bytes(have)} available" + (f"; {hint}" if hint else ""))


def check_duration(value: Any, name: str = "--duration") -> float:
    """A run duration: a finite number > 0 and within ``experiment.duration``'s range."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value:g}")
    if value > MAX_DURATION:
        raise ValueError(f"{name} must be <= {MAX_DURATION:g} s (the range of "
                         f"experiment.duration), got {value:g}")
    return value


def check_period(duration: float, period: float, name: str = "--duration") -> None:
    """A run must last at least one control period: a shorter one has no control step
    after its first sample, so its metrics would describe nothing (ValueError)."""
    if duration < period:
        raise ValueError(f"{name} {duration:g} s is shorter than one control period "
                         f"({period:g} s at control_rate_hz {1 / period:g}): the run would "
                         f"have no control step")


def steps(duration: float, rate_hz: float) -> int:
    """Control steps of a run of ``duration`` seconds at ``rate_hz``, both ends."""
    return round(duration * rate_hz) + 1
