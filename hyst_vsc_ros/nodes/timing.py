"""Timer-period statistics of a node (logged as JSON when it is destroyed), and when a
run is degraded (issue "the loop against honest floors": a wall run with more than 1 %
missed periods, a sim run more than 10 % slower than its real-time factor)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["MAX_MISSED_FRACTION", "MAX_SLOWDOWN", "PeriodStats", "degraded"]

#: A wall run with more missed periods than this fraction is degraded.
MAX_MISSED_FRACTION = 0.01
#: A sim run whose wall time exceeds (1 + this) x sim time / real_time_factor is degraded.
MAX_SLOWDOWN = 0.10


def degraded(status: Mapping[str, Any]) -> list[str]:
    """Sentences saying how a run was degraded ([] if it was not), from the plant's
    status (``topics.PLANT_STATUS``)."""
    out = []
    if status.get("clock") == "wall":
        ticks, missed = int(status.get("ticks", 0)), int(status.get("missed_periods", 0))
        if ticks + missed > 0 and missed / (ticks + missed) > MAX_MISSED_FRACTION:
            out.append(f"wall mode: {100 * missed / (ticks + missed):.1f} % missed periods "
                       f"({missed} of {ticks + missed}; > {100 * MAX_MISSED_FRACTION:g} %)")
    elif status.get("clock") == "sim":
        rtf = float(status.get("real_time_factor", 0.0))
        sim_s, wall_s = float(status.get("sim_s", 0.0)), float(status.get("wall_s", 0.0))
        if rtf > 0 and sim_s > 0 and wall_s > (1 + MAX_SLOWDOWN) * sim_s / rtf:
            out.append(f"sim mode: {sim_s:g} simulated s took {wall_s:.2f} wall s at "
                       f"real_time_factor {rtf:g}, {100 * (wall_s * rtf / sim_s - 1):.0f} % "
                       f"slower than asked (> {100 * MAX_SLOWDOWN:g} %); lockstep: the results "
                       f"are those of any pace")
    return out


class PeriodStats:
    """Periods of a timer callback: a histogram (``bin_s`` bins up to ``max_s``), no lists.

    ``tick(t_ns)`` at every call; :meth:`summary` gives the rate, p50 / p99 / max period
    and the missed periods (a gap of more than 1.5 nominal periods counts
    round(gap / period) - 1).  The nodes log it as JSON when they are destroyed.
    """

    def __init__(self, period_s: float, bin_s: float = 2e-5, max_s: float = 0.1) -> None:
        self.period = float(period_s)
        self.bin = float(bin_s)
        self.counts = [0] * (int(max_s / bin_s) + 1)
        self.n = 0
        self.missed = 0
        self.max = 0.0
        self._first: int | None = None
        self._last: int | None = None

    def tick(self, t_ns: int) -> None:
        if self._last is None:
            self._first = self._last = t_ns
            return
        gap = (t_ns - self._last) * 1e-9
        self._last = t_ns
        self.n += 1
        self.counts[min(int(gap / self.bin), len(self.counts) - 1)] += 1
        if gap > self.max:
            self.max = gap
        if gap > 1.5 * self.period:
            self.missed += round(gap / self.period) - 1

    def _quantile(self, q: float) -> float:
        target, acc = q * self.n, 0
        for i, c in enumerate(self.counts):
            acc += c
            if acc >= target:
                return (i + 0.5) * self.bin
        return self.max

    def summary(self) -> dict[str, float]:
        span = ((self._last or 0) - (self._first or 0)) * 1e-9
        return {"steps": self.n, "seconds": round(span, 3),
                "rate_hz": round(self.n / span, 1) if span > 0 else 0.0,
                "period_ms_p50": round(1e3 * self._quantile(0.5), 3) if self.n else 0.0,
                "period_ms_p99": round(1e3 * self._quantile(0.99), 3) if self.n else 0.0,
                "period_ms_max": round(1e3 * self.max, 3), "missed_periods": self.missed}
