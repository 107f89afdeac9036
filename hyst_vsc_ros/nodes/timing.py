"""Timer-period statistics of a node (logged as JSON when the node is destroyed)."""

from __future__ import annotations

__all__ = ["PeriodStats"]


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
