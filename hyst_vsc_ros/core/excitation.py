"""An input sequence that makes the hysteresis show every line (docs/identification.md,
"What each step does": Excitation).

Piecewise linear in time between way points, sampled at ``rate_hz``: blocks of a full
loop ``v_max -> v_min -> v_max`` (s, t, l, i, b, r all traced), reversals at random
levels inside ``[inner_min, inner_max]`` (minor loops on m_b and m_t) and an excursion
to the other extreme; each ramp at its own speed, log-uniform in ``[speed_min,
speed_max]`` (v units per second).  The same spec and seed give the same sequence,
bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .uncertainty import UncertaintyBox

__all__ = ["ExcitationError", "ExcitationSpec", "excitation", "waypoints"]


class ExcitationError(ValueError):
    """An excitation spec is invalid; the message names the rule."""


@dataclass(frozen=True)
class ExcitationSpec:
    """What the excitation sequence is made of.

    Parameters
    ----------
    duration : float
        Length of the sequence [s], > 0.
    rate_hz : float
        Sample rate [Hz] (the control rate of a run), > 0.
    v_min, v_max : float
        Extremes of the full loops; they must lie beyond v4 and v3 of the TRUE actuator
        to reach i and s (:meth:`for_box` puts them beyond every corner of a box).
    inner_min, inner_max : float
        Range of the reversal levels, inside ``[v_min, v_max]``.
    speed_min, speed_max : float
        Slowest and fastest ramp [v units / s], 0 < speed_min <= speed_max.
    reversals : int
        Reversals per block (>= 1).
    seed : int
        Seed of the levels and speeds (numpy ``default_rng``).
    v0 : float
        Where the sequence starts (the actuator's initial input).
    """

    duration: float = 20.0
    rate_hz: float = 1000.0
    v_min: float = -2.2
    v_max: float = 2.6
    inner_min: float = -1.2
    inner_max: float = 1.4
    speed_min: float = 1.0
    speed_max: float = 20.0
    reversals: int = 8
    seed: int = 0
    v0: float = 0.0

    def __post_init__(self) -> None:
        problem = self.problem()
        if problem:
            raise ExcitationError(problem)

    def problem(self) -> str:
        """The first violated rule as a sentence, or ``""``."""
        for name, value in asdict(self).items():
            if isinstance(value, bool) or not isinstance(value, int | float):
                return f"{name} must be a number, got {value!r}"
            if not math.isfinite(value):
                return f"{name} must be finite, got {value}"
        if self.duration <= 0:
            return f"duration must be > 0 s, got {self.duration}"
        if self.rate_hz <= 0:
            return f"rate_hz must be > 0, got {self.rate_hz}"
        if self.duration * self.rate_hz > 1e8:
            return (f"duration x rate_hz = {self.duration * self.rate_hz:.3g} samples; "
                    f"at most 1e8")
        if not self.v_min < self.v_max:
            return f"need v_min < v_max, got v_min={self.v_min}, v_max={self.v_max}"
        if not self.v_min <= self.inner_min < self.inner_max <= self.v_max:
            return (f"need v_min <= inner_min < inner_max <= v_max, got {self.v_min}, "
                    f"{self.inner_min}, {self.inner_max}, {self.v_max}")
        if not 0 < self.speed_min <= self.speed_max:
            return (f"need 0 < speed_min <= speed_max, got speed_min={self.speed_min}, "
                    f"speed_max={self.speed_max}")
        if int(self.reversals) != self.reversals or self.reversals < 1:
            return f"reversals must be an integer >= 1, got {self.reversals}"
        samples = max(round(self.duration * self.rate_hz), 1)
        if self.reversals > samples:  # a reversal is a way point: at most one a sample
            return (f"reversals must be <= the samples of the sequence (duration x "
                    f"rate_hz = {samples:,}), got {self.reversals:,}")
        if int(self.seed) != self.seed or self.seed < 0:
            return f"seed must be an integer >= 0, got {self.seed}"
        return ""

    @classmethod
    def for_box(cls, box: UncertaintyBox, margin: float = 0.5, **kwargs: float) -> ExcitationSpec:
        """A spec whose loops pass every corner of ``box`` by ``margin`` (v units).

        v_min = min v4 - margin, v_max = max v3 + margin over the box; the reversal
        levels span the nominal [v4, v3].  ``kwargs`` override any field.
        """
        _v3_lo, v3_hi = box.bounds("v3")
        v4_lo, _v4_hi = box.bounds("v4")
        n = box.nominal
        values: dict[str, float] = {"v_min": v4_lo - margin, "v_max": v3_hi + margin,
                                    "inner_min": n.v4, "inner_max": n.v3}
        values.update(kwargs)
        return cls(**values)

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def waypoints(spec: ExcitationSpec) -> tuple[np.ndarray, np.ndarray]:
    """Times [s] and values of the sequence's way points (module docstring), up to its end.

    Returns
    -------
    t, v : numpy.ndarray
        (W,) increasing times from 0 and the input there; linear in between.  The last
        way point is at or after ``spec.duration``.
    """
    rng = np.random.default_rng(int(spec.seed))
    log_lo, log_hi = math.log(spec.speed_min), math.log(spec.speed_max)
    t_w, v_w = [0.0], [float(spec.v0)]

    def go(level: float) -> None:
        speed = math.exp(rng.uniform(log_lo, log_hi))
        dist = abs(level - v_w[-1])
        if dist == 0.0:
            return
        t_w.append(t_w[-1] + dist / speed)
        v_w.append(float(level))

    low_side = False
    while t_w[-1] < spec.duration:
        # 1. a full loop, from the side the last block ended on
        ends = (spec.v_min, spec.v_max, spec.v_min) if low_side else (
            spec.v_max, spec.v_min, spec.v_max)
        for level in ends:
            go(level)
        # 2. reversals: alternate directions, each level past the previous one's turn
        rising = low_side
        for _ in range(int(spec.reversals)):
            here = v_w[-1]
            lo, hi = ((max(here, spec.inner_min), spec.inner_max) if rising
                      else (spec.inner_min, min(here, spec.inner_max)))
            if hi <= lo:
                lo, hi = spec.inner_min, spec.inner_max
            go(rng.uniform(lo, hi))
            rising = not rising
        # 3. the excursion to the other extreme
        low_side = not low_side
        go(spec.v_min if low_side else spec.v_max)
    return np.asarray(t_w), np.asarray(v_w)


def excitation(spec: ExcitationSpec) -> tuple[np.ndarray, np.ndarray]:
    """The sampled sequence: ``t_k = k / rate_hz`` for k = 0 .. round(duration rate_hz) - 1.

    Returns
    -------
    t, v : numpy.ndarray
        (K,) sample times [s] and inputs.
    """
    n = max(round(spec.duration * spec.rate_hz), 1)
    t = np.arange(n, dtype=float) / spec.rate_hz
    t_w, v_w = waypoints(spec)
    return t, np.interp(t, t_w, v_w)
