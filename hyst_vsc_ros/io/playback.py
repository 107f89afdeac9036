"""When a replayed message goes out: the player's schedule, without ROS.

Message k is due at ``wall_0 + (log_time_k - origin) / rate``, where ``wall_0`` is the
clock reading taken once the first message is in hand (opening the file and its first
chunk takes a few ms, which must not shift the schedule).  :func:`paced` yields each item
when it is due.  The schedule is absolute: a message that is late (the process was not
scheduled, the publish call was slow) does not move the ones after it, which go out at
once until the playback is back on time.  ``fast`` ignores the timing and yields batches
of ``batch`` items with a pause of ``pause_s`` after each (the receiving transport needs
it, see :mod:`hyst_vsc_ros.nodes.player_node`).

The clock and the sleep are parameters so that the schedule can be checked exactly with
a simulated clock; the player uses :func:`time.perf_counter_ns` and :func:`time.sleep`.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Iterable, Iterator
from typing import TypeVar

__all__ = ["paced"]

T = TypeVar("T")


def paced(
    items: Iterable[T],
    log_time_ns: Callable[[T], int],
    origin_ns: int,
    rate: float,
    *,
    fast: bool = False,
    batch: int = 64,
    pause_s: float = 0.001,
    clock: Callable[[], int] = time.perf_counter_ns,
    sleep: Callable[[float], object] = time.sleep,
) -> Iterator[T]:
    """Yield ``items`` each at its due time (module docstring).

    Parameters
    ----------
    items : iterable
        The messages in log-time order.
    log_time_ns : callable
        The log time of an item [ns].
    origin_ns : int
        The log time that maps to ``wall_0`` [ns] (the first log time + start offset).
    rate : float
        Playback speed, > 0 (2 = twice as fast as recorded).
    fast : bool
        Ignore the timing; yield ``batch`` items, then pause ``pause_s`` seconds.
    clock, sleep : callable
        Monotonic clock [ns] and sleep [s].

    Raises
    ------
    ValueError
        ``rate`` is not a positive finite number, or ``batch`` < 1.
    """
    if not (rate > 0 and rate != float("inf")):
        raise ValueError(f"rate must be a positive finite number, got {rate!r}")
    if batch < 1:
        raise ValueError(f"batch must be >= 1, got {batch!r}")
    it = iter(items)
    done = object()
    first = next(it, done)
    if first is done:
        return
    wall0 = clock()
    count = 0
    for item in itertools.chain((first,), it):
        if fast:
            if count and count % batch == 0:
                sleep(pause_s)
        else:
            delay_ns = wall0 + (log_time_ns(item) - origin_ns) / rate - clock()
            if delay_ns > 0:
                sleep(delay_ns * 1e-9)
        yield item
        count += 1
