"""The player's schedule (hyst_vsc_ros.io.playback.paced) against a simulated clock.

The clock only moves when the schedule sleeps or when the test says so (a stall: the
process was not scheduled, a publish took long), so every due time is checked exactly:
message k must go out at ``wall_0 + (log_k - origin) / rate``, never earlier, and a late
message must not shift the ones after it.
"""

from __future__ import annotations

import itertools

import pytest

from hyst_vsc_ros.io.playback import paced


class SimClock:
    """A monotonic clock in ns that a sleep advances by exactly the time asked for."""

    def __init__(self, t0: int = 5_000_000_000) -> None:
        self.t = t0
        self.sleeps: list[float] = []

    def __call__(self) -> int:
        return self.t

    def sleep(self, seconds: float) -> None:
        assert seconds > 0
        self.sleeps.append(seconds)
        self.t += round(seconds * 1e9)


T0 = 5_000_000_000  # the simulated clock at the start: wall_0 of every playback here


def sent_times(log: list[int], origin: int, rate: float, clock: SimClock,
               stalls: dict[int, int] | None = None, **kw) -> list[int]:
    """The clock at each yield; ``stalls[k]``: ns lost right after message k went out."""
    times = []
    for k, _ in enumerate(paced(log, lambda x: x, origin, rate, clock=clock,
                                sleep=clock.sleep, **kw)):
        times.append(clock.t)
        clock.t += (stalls or {}).get(k, 0)
    return times


# log times: 2 ms period with a 50 ms pause after message 9 (as the recorded test bag)
LOG = [1_000_000_000 + 2_000_000 * k + (50_000_000 if k >= 10 else 0) for k in range(20)]


@pytest.mark.parametrize("rate", [1.0, 2.0, 0.5, 3.0])
def test_each_message_goes_out_exactly_when_due(rate):
    clock = SimClock()
    times = sent_times(LOG, LOG[0], rate, clock)
    assert times == [T0 + round((t - LOG[0]) / rate) for t in LOG]


def test_a_late_message_does_not_shift_the_schedule():
    # 30 ms lost after message 3: messages due in that time go out at once (no sleep),
    # in order; from the first one due after it, the schedule is the recorded one again
    clock = SimClock()
    times = sent_times(LOG, LOG[0], 1.0, clock, stalls={3: 30_000_000})
    due = [T0 + (t - LOG[0]) for t in LOG]
    stall_end = due[3] + 30_000_000
    for k, (got, want) in enumerate(zip(times, due, strict=True)):
        assert got == max(want, stall_end if k > 3 else want), k
    assert times[4:10] == [stall_end] * 6  # the six messages due during the stall
    assert times[10:] == due[10:]  # after the recorded pause: on time, no drift
    assert all(b >= a for a, b in itertools.pairwise(times))  # order kept


def test_the_start_offset_delays_a_first_message_after_the_origin():
    # origin 1 ms before the first kept message: it is due 1 ms / rate after wall_0
    clock = SimClock()
    origin = LOG[0] - 1_000_000
    times = sent_times(LOG, origin, 2.0, clock)
    assert clock.sleeps[0] == pytest.approx(0.5e-3)
    assert times == [T0 + round((t - origin) / 2.0) for t in LOG]


def test_fast_ignores_the_timing_and_pauses_between_batches():
    clock = SimClock()
    log = list(range(0, 10_000_000_000, 50_000_000))  # 200 messages over 10 s
    times = sent_times(log, log[0], 1.0, clock, fast=True, batch=64, pause_s=0.001)
    assert clock.sleeps == [0.001] * 3  # after messages 64, 128 and 192
    assert times[63] == times[0] and times[64] == times[0] + 1_000_000
    assert times[-1] == times[0] + 3_000_000


def test_the_first_reading_of_the_clock_follows_the_first_item():
    # opening a log and its first chunk takes time; wall_0 is read after it
    clock = SimClock()

    def slow_items():
        clock.t += 7_000_000  # 7 ms to open the file
        yield from LOG

    got = [clock.t for _ in paced(slow_items(), lambda x: x, LOG[0], 1.0, clock=clock,
                                  sleep=clock.sleep)]
    assert got == [T0 + 7_000_000 + (t - LOG[0]) for t in LOG]


def test_nothing_to_play_and_bad_arguments():
    clock = SimClock()
    assert list(paced([], lambda x: x, 0, 1.0, clock=clock, sleep=clock.sleep)) == []
    for rate in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="rate must be a positive finite number"):
            list(paced(LOG, lambda x: x, 0, rate))
    with pytest.raises(ValueError, match="batch must be >= 1"):
        list(paced(LOG, lambda x: x, 0, 1.0, batch=0))
