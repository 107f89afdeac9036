"""N independent closed loops run together: the compiled loop over N runs.

Run i has its own TRUE plant, TRUE actuator, law (kinds may differ: Theorem 3.1,
Lemma 3.1, classic SMC, PD), initial state and set point, and is what
:func:`hyst_vsc_ros.core.simulate.simulate` makes of it (its law reset with its
actuator's initial input, ControlStep's default limits): bit for bit, as both run the
same compiled loop (:mod:`.closed_loop`), the runs of one plant model in one call, run
after run.  A run the compiled loop cannot take (a custom law, plant or actuator,
:func:`~.closed_loop.supported`) runs in :func:`~.simulate.simulate`'s Python loop on
copies of its objects.  K = round(duration / T) + 1 samples; a run whose state leaves
|x_i| <= max_state (or is not finite) stops there (``diverged``; ``last`` is its last
recorded sample).  Costs in docs/benchmarks.md ("Batch simulation").
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import closed_loop
from .control_step import STATUS_CODES
from .hysteresis import ExtendedHysteresis, HysteresisParams
from .laws import SEGMENT_CODES
from .metrics import Metrics, classify_array, compute_metrics
from .plants import Plant
from .simulate import LABELS, SimResult, simulate

__all__ = ["BatchResult", "simulate_batch"]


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
            segment=LABELS[self.segment[i, :k]],
            theta=self.theta[i, :k].copy(), feasible=self.feasible[i, :k].copy(),
            region=classify_array(self.hyst[i], v, u), v_raw=self.v_raw[i, :k].copy(),
            nonfinite_v=self.nonfinite_v[i, :k].copy(),
            reason=np.full(k, "", dtype=object), v_r_max=self.v_r_max[i, :k].copy(),
            v_l_min=self.v_l_min[i, :k].copy(), state_names=self.state_names[i],
            control_period=self.control_period, dt=self.dt,
            diverged=bool(self.diverged[i]), wall_time=self.wall_time / max(1, len(self)),
            segment_code=self.segment[i, :k])

    def metrics(self, **kwargs: Any) -> list[Metrics]:
        """:func:`~hyst_vsc_ros.core.metrics.compute_metrics` of every run against its
        TRUE actuator (keywords as there, e.g. ``target``)."""
        return [compute_metrics(self.run(i), self.hyst[i], **kwargs) for i in range(len(self))]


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
    for p in plants:
        if p.n != 2:
            raise TypeError(f"the batch simulator runs 2-state plants, got "
                            f"{type(p).__name__} with {p.n}; use core.simulate.simulate")
    n_steps = round(duration / control_period)
    big = n_steps + 1
    groups: dict[type, list[int]] = {}
    python = []
    for i, (plant, act, law) in enumerate(zip(plants, actuators, laws, strict=True)):
        if closed_loop.supported(plant, act, law):
            python.append(i)
        else:
            groups.setdefault(type(plant), []).append(i)
    every = max(1, n_steps // 100)
    start = time.perf_counter()
    loops = []
    for idx in groups.values():
        loops.append((idx, closed_loop.prepare(
            [plants[i] for i in idx], [actuators[i] for i in idx], [laws[i] for i in idx],
            x0[idx], duration, control_period, dt, max_state=max_state)))
    for k0 in range(0, big, every if progress is not None else big):
        k1 = min(big, k0 + every) if progress is not None else big
        for _, (kernel, setup, state, rec) in loops:
            kernel(setup, state, rec, k0, k1)
        if progress is not None and k1 <= n_steps:
            progress(k1, n_steps)
    if not python and len(loops) == 1:  # one plant model: its record is the result
        out = _arrays(loops[0][1][3])
    else:
        out = {name: np.full((n, big), math.nan) for name in _FLOATS}
        out.update(segment=np.zeros((n, big), np.int8), feasible=np.zeros((n, big), bool),
                   nonfinite_v=np.zeros((n, big), bool), last=np.zeros(n, np.intp),
                   diverged=np.zeros(n, bool), x=np.full((n, big, 2), math.nan))
        for idx, (_, _, _, rec) in loops:
            for name, arr in _arrays(rec).items():
                out[name][idx] = arr
    for i in python:  # on copies: the batch reads its objects, it does not change them
        res = simulate(plants[i], copy.deepcopy(actuators[i]), copy.deepcopy(laws[i]), x0[i],
                       duration, control_period, dt, max_state=max_state, compiled=False)
        _fill_run(out, i, res)
    if progress is not None:
        progress(n_steps, n_steps)
    wall = time.perf_counter() - start
    return BatchResult(
        t=np.arange(big) * control_period, **out, hyst=[a.params for a in actuators],
        state_names=[tuple(p.state_names) for p in plants],
        control_period=float(control_period), dt=float(dt), wall_time=wall)


_FLOATS = closed_loop.RECORDED
_OK = STATUS_CODES["ok"]


def _arrays(rec: closed_loop.Record) -> dict[str, np.ndarray]:
    """The compiled loop's record as the batch's arrays."""
    out = {name: getattr(rec, name) for name in _FLOATS}
    out.update(x=rec.x, segment=rec.segment,
               feasible=rec.feasible, nonfinite_v=rec.status != _OK,
               last=rec.last.astype(np.intp), diverged=rec.diverged)
    return out


def _fill_run(out: dict[str, np.ndarray], i: int, res: SimResult) -> None:
    """A run of the Python loop into row i of the batch's arrays."""
    k = len(res)
    for name in _FLOATS:
        out[name][i, :k] = getattr(res, name)
    out["x"][i, :k] = res.x
    out["segment"][i, :k] = [SEGMENT_CODES.get(str(g), SEGMENT_CODES["hold"]) for g in res.segment]
    out["feasible"][i, :k], out["nonfinite_v"][i, :k] = res.feasible, res.nonfinite_v
    out["last"][i], out["diverged"][i] = k - 1, res.diverged
