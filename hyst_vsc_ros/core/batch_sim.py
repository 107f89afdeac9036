"""N independent closed loops advanced together, one control sample at a time.

Run i has its own TRUE plant, TRUE actuator, law (kinds may differ: Theorem 3.1,
Lemma 3.1, classic SMC, PD), initial state and set point.  At every sample t_k = k T
all runs do what :func:`hyst_vsc_ros.core.simulate.simulate` does for one::

    out_k = law.compute(x_k)                  # BatchLaws, the scalar laws' arithmetic
    v_k   = out_k.v if finite else v_{k-1}    (nonfinite_v)
    u_k   = actuator.step(v_k)                # BatchHysteresis, eqs. (4)-(6)
    x_{k+1} = RK4 over the sub-steps of T with u_k held (ZOH), the plants' own formulas

with K = round(duration / T) + 1 samples; a run whose state leaves |x_i| <= max_state
(or is not finite) stops there (``diverged``; its ``last`` valid sample is the one
before) and is frozen while the others go on.  The scalar simulator stays the
reference: each run equals it, max |Δx|, |Δv|, |Δu| <= 1e-9 over the whole run (in
practice bit for bit: the same IEEE operations in the same order), tested on runs
covering ε = 0, the Lemma law, both baselines, backlash, dead zone and the
mass-spring-damper, diverging runs included.

Each part runs the scalar code's compiled kernel over N (the law's
:func:`~hyst_vsc_ros.core.laws.decide_all`, the move, each model's ``advance_kernel``);
costs in docs/benchmarks.md ("Batch simulator: cost per control sample").  The working-point
estimator is pluggable by its class: the law asks ``v_r_max()``, ``v_l_min()`` and
calls ``update(v)`` through the batch protocol.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .batch import BatchHysteresis, BatchParams
from .batch_law import BatchLaws
from .hysteresis import ExtendedHysteresis, HysteresisParams
from .laws import SEGMENT_CODES
from .metrics import Metrics, classify_array, compute_metrics
from .plants import Plant, make_zoh, plan, substeps
from .simulate import SimResult

__all__ = ["BatchResult", "simulate_batch"]

_LABELS = np.empty(max(SEGMENT_CODES.values()) + 1, dtype=object)
for _name, _code in SEGMENT_CODES.items():
    _LABELS[_code] = _name


@dataclass
class BatchResult:
    """N runs of K samples (module docstring); arrays are run-major.

    ``t`` (K,), ``x`` (N, K, n), ``v``, ``u``, ``s``, ``v_raw``, ``theta``, ``v_r_max``,
    ``v_l_min`` (N, K), ``segment`` (N, K) codes of
    :data:`~hyst_vsc_ros.core.laws.SEGMENT_CODES`, ``feasible``, ``nonfinite_v``
    (N, K) bool, ``diverged`` (N,) bool, ``last`` (N,) index of each run's last valid
    sample (entries after it are meaningless).
    """

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    u: np.ndarray
    s: np.ndarray
    v_raw: np.ndarray
    theta: np.ndarray
    v_r_max: np.ndarray
    v_l_min: np.ndarray
    segment: np.ndarray
    feasible: np.ndarray
    nonfinite_v: np.ndarray
    diverged: np.ndarray
    last: np.ndarray
    hyst: list[HysteresisParams] = field(default_factory=list, repr=False)
    state_names: list[tuple[str, ...]] = field(default_factory=list, repr=False)
    control_period: float = float("nan")
    dt: float = float("nan")
    wall_time: float = float("nan")

    def __len__(self) -> int:
        return len(self.diverged)

    def run(self, i: int) -> SimResult:
        """Run i as the :class:`~hyst_vsc_ros.core.simulate.SimResult` the scalar
        simulator returns (``reason`` is empty: the batch laws record no texts)."""
        k = int(self.last[i]) + 1
        v, u = self.v[i, :k].copy(), self.u[i, :k].copy()
        return SimResult(
            t=self.t[:k].copy(), x=self.x[i, :k].copy(), v=v, u=u, s=self.s[i, :k].copy(),
            segment=_LABELS[self.segment[i, :k]].astype(object),
            theta=self.theta[i, :k].copy(), feasible=self.feasible[i, :k].copy(),
            region=classify_array(self.hyst[i], v, u), v_raw=self.v_raw[i, :k].copy(),
            nonfinite_v=self.nonfinite_v[i, :k].copy(),
            reason=np.full(k, "", dtype=object), v_r_max=self.v_r_max[i, :k].copy(),
            v_l_min=self.v_l_min[i, :k].copy(), state_names=self.state_names[i],
            control_period=self.control_period, dt=self.dt,
            diverged=bool(self.diverged[i]), wall_time=self.wall_time / max(1, len(self)))

    def metrics(self, **kwargs: Any) -> list[Metrics]:
        """:func:`~hyst_vsc_ros.core.metrics.compute_metrics` of every run against its
        TRUE actuator (keywords as there, e.g. ``target``)."""
        return [compute_metrics(self.run(i), self.hyst[i], **kwargs) for i in range(len(self))]


def _scalar_zoh(plants: Sequence[Plant], period: float, dt: float
                ) -> Callable[[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, ...]]:
    """ZOH RK4 of plants whose model has no batch form: each run by its scalar
    integrator (:func:`~hyst_vsc_ros.core.plants.make_zoh`, the same numbers); a step
    that fails (e.g. cos(inf)) gives nan, which stops the run as diverged."""
    advance = [make_zoh(p, period, dt) for p in plants]

    def step(x1: np.ndarray, x2: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, ...]:
        n1, n2 = np.empty_like(x1), np.empty_like(x2)
        for i, fn in enumerate(advance):
            a, b, ui = float(x1[i]), float(x2[i]), float(u[i])
            try:
                n1[i], n2[i] = fn((a, b), ui)
            except (ValueError, OverflowError):
                n1[i] = n2[i] = math.nan
        return n1, n2

    return step


class _Plants:
    """TRUE plants of the batch, grouped by model, each group advanced by its model's
    compiled ``advance_kernel`` (or run by run with its scalar integrator without one)."""

    def __init__(self, plants: Sequence[Plant], period: float, dt: float) -> None:
        steps = plan(substeps(period, dt))
        groups: dict[type, list[int]] = {}
        for i, p in enumerate(plants):
            if p.n != 2:
                raise TypeError(f"the batch simulator runs 2-state plants, got "
                                f"{type(p).__name__} with {p.n}; use core.simulate.simulate")
            groups.setdefault(type(p), []).append(i)
        self.groups = []
        for cls, idx in groups.items():
            members = [plants[i] for i in idx]
            kernel = cls.advance_kernel
            fn = (_compiled_zoh(kernel, cls.kernel_table(members), steps) if kernel is not None
                  else _scalar_zoh(members, period, dt))
            self.groups.append((np.array(idx, dtype=np.intp), fn))

    def advance(self, x1: np.ndarray, x2: np.ndarray, u: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """States after one control period with u held."""
        if len(self.groups) == 1:
            return self.groups[0][1](x1, x2, u)
        n1, n2 = np.empty_like(x1), np.empty_like(x2)
        for idx, fn in self.groups:
            n1[idx], n2[idx] = fn(x1[idx], x2[idx], u[idx])
        return n1, n2


def _compiled_zoh(kernel: Any, table: np.ndarray, steps: np.ndarray
                  ) -> Callable[[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, ...]]:
    def step(x1: np.ndarray, x2: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, ...]:
        o1, o2 = np.empty_like(x1), np.empty_like(x2)
        kernel(table, np.ascontiguousarray(x1), np.ascontiguousarray(x2),
               np.ascontiguousarray(u), steps, o1, o2)
        return o1, o2

    return step


def simulate_batch(plants: Sequence[Plant], actuators: Sequence[ExtendedHysteresis],
                   laws: Sequence[Any], x0: Any, duration: float,
                   control_period: float = 1e-3, dt: float = 1e-4, *,
                   max_state: float = 1e6,
                   progress: Callable[[int, int], None] | None = None) -> BatchResult:
    """Run N closed loops together (module docstring).

    Parameters
    ----------
    plants : sequence of Plant
        TRUE plants (any registered 2-state model).
    actuators : sequence of ExtendedHysteresis
        TRUE actuators at their initial state (read, not stepped).
    laws : sequence
        Scalar laws as built by ``experiment.make_law`` (read, not modified); each is
        reset with its actuator's initial input, as ``simulate`` does.
    x0 : array (N, 2)
    duration, control_period, dt : float
        As :func:`~hyst_vsc_ros.core.simulate.simulate`.
    max_state : float
        A run stops (diverged) when any |x_i| exceeds it or is not finite.
    progress : callable(done_steps, total_steps), optional
        Called about every 1 % of the samples.
    """
    n = len(plants)
    if not (len(actuators) == len(laws) == n) or n == 0:
        raise ValueError(f"need as many plants, actuators and laws (>= 1), got {n}, "
                         f"{len(actuators)}, {len(laws)}")
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (n, 2):
        raise ValueError(f"x0 must have shape ({n}, 2), got {x0.shape}")
    if not np.all(np.isfinite(x0)):
        raise ValueError("x0 must be finite")
    if not (math.isfinite(duration) and duration >= 0):
        raise ValueError(f"duration must be finite and >= 0, got {duration}")
    if not (math.isfinite(max_state) and max_state > 0):
        raise ValueError(f"max_state must be finite and > 0, got {max_state}")
    for a in actuators:
        if not isinstance(a, ExtendedHysteresis):
            raise TypeError(f"actuators must be ExtendedHysteresis, got {type(a).__name__}")
    truth = _Plants(plants, control_period, dt)
    n_steps = round(duration / control_period)
    big = n_steps + 1
    states = np.array([a.state for a in actuators], dtype=float)
    hyst = BatchHysteresis(BatchParams([a.params for a in actuators]), states[:, 0],
                           states[:, 1])
    law = BatchLaws(laws)
    v_hold = hyst.v.copy()
    law.reset(v_hold)
    rec = {name: np.empty((big, n)) for name in
           ("x1", "x2", "v", "u", "s", "v_raw", "theta", "v_r_max", "v_l_min")}
    seg = np.empty((big, n), dtype=np.int8)
    feas = np.empty((big, n), dtype=bool)
    bad = np.empty((big, n), dtype=bool)
    last = np.full(n, n_steps, dtype=np.intp)
    active = np.ones(n, dtype=bool)
    x1, x2 = x0[:, 0].copy(), x0[:, 1].copy()
    every = max(1, n_steps // 100)
    start = time.perf_counter()
    with np.errstate(all="ignore"):
        for k in range(big):
            out = law.compute(x1, x2)
            nonfinite = ~np.isfinite(out.v)
            v = np.where(nonfinite, v_hold, out.v)
            u = hyst.step(v)
            v_hold = v
            rec["x1"][k], rec["x2"][k], rec["v"][k], rec["u"][k] = x1, x2, v, u
            rec["s"][k], rec["v_raw"][k], rec["theta"][k] = out.s, out.v, out.theta
            rec["v_r_max"][k], rec["v_l_min"][k] = out.v_r_max, out.v_l_min
            seg[k], feas[k], bad[k] = out.segment, out.feasible, nonfinite
            if k == n_steps:
                break
            n1, n2 = truth.advance(x1, x2, u)
            # nan compares False, so this also catches non-finite states
            stop = active & ~((np.abs(n1) <= max_state) & (np.abs(n2) <= max_state))
            if stop.any():
                last[stop] = k
                active &= ~stop
                n1, n2 = np.where(active, n1, x1), np.where(active, n2, x2)
            x1, x2 = n1, n2
            if progress is not None and (k + 1) % every == 0:
                progress(k + 1, n_steps)
    if progress is not None:
        progress(n_steps, n_steps)
    wall = time.perf_counter() - start
    t = np.arange(big) * control_period
    x = np.stack([rec["x1"].T, rec["x2"].T], axis=-1)
    return BatchResult(
        t=t, x=x, v=rec["v"].T.copy(), u=rec["u"].T.copy(), s=rec["s"].T.copy(),
        v_raw=rec["v_raw"].T.copy(), theta=rec["theta"].T.copy(),
        v_r_max=rec["v_r_max"].T.copy(), v_l_min=rec["v_l_min"].T.copy(),
        segment=seg.T.copy(), feasible=feas.T.copy(), nonfinite_v=bad.T.copy(),
        diverged=~active, last=last, hyst=[a.params for a in actuators],
        state_names=[tuple(p.state_names) for p in plants],
        control_period=float(control_period), dt=float(dt), wall_time=wall)
