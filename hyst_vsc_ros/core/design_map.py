"""Design map: how λ (the surface s = x2 + λ (x1 - x_ref)) and ε (the boundary layer)
trade accuracy against chattering for one law.

For every (λ, ε) of a grid the closed loop of a parameter file is run for each TRUE
parameter set given (the file's own draw, or several draws from its boxes; the worst
value over the draws is kept) and four metrics are recorded:

* final error |x1(T) - x_ref|;
* settling time into |x1 - x_ref| <= ``band`` (absolute, rad; inf if never);
* chattering: the total variation of the actuator output, sum_k |u_{k+1} - u_k|;
* control effort: the integral of |u| over the run (ZOH).

The Pareto front of accuracy against chattering is the set of grid points not
dominated in (final error, chattering): no other point is at least as good in both and
better in one.  A designer picks ε (and λ) on that front.  The runs are simulated by
``engine``, a callable with the signature of
:func:`hyst_vsc_ros.core.batch_sim.simulate_batch`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import experiment
from ..offline import Run
from .metrics import control_effort, final_error, settling_time, total_variation

__all__ = ["MAP_METRICS", "DesignMap", "design_map", "grid", "pareto_front"]

#: The four maps, in drawing order (all "smaller is better").
MAP_METRICS: tuple[str, ...] = ("final_error", "settling_time", "chattering", "control_effort")


def grid(spec: str) -> np.ndarray:
    """``"START:STOP:NUM"`` -> ``numpy.linspace(START, STOP, NUM)``; or one number."""
    parts = spec.split(":")
    try:
        if len(parts) == 1:
            return np.array([float(parts[0])])
        if len(parts) != 3:
            raise ValueError
        start, stop, num = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise ValueError(f"expected START:STOP:NUM (e.g. 2:12:11) or a number, got {spec!r}"
                         ) from None
    if num < 1 or not (math.isfinite(start) and math.isfinite(stop)):
        raise ValueError(f"grid {spec!r}: need finite bounds and NUM >= 1")
    return np.linspace(start, stop, num)


def pareto_front(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Mask of the points not dominated when minimising both ``a`` and ``b`` (any shape).

    Non-finite points are never on the front.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    fa, fb = a.ravel(), b.ravel()
    ok = np.isfinite(fa) & np.isfinite(fb)
    front = np.zeros(fa.shape, dtype=bool)
    for i in np.flatnonzero(ok):
        dominated = ok & (fa <= fa[i]) & (fb <= fb[i]) & ((fa < fa[i]) | (fb < fb[i]))
        front[i] = not dominated.any()
    return front.reshape(a.shape)


@dataclass
class DesignMap:
    """Metrics on the (ε, λ) grid: ``values[name]`` has shape (len(epsilons), len(lambdas))."""

    law: str
    lambdas: np.ndarray
    epsilons: np.ndarray
    values: dict[str, np.ndarray]
    n_draws: int
    duration: float
    band: float
    wall_time: float
    diverged: np.ndarray  # (n_eps, n_lam): some draw diverged

    @property
    def pareto(self) -> np.ndarray:
        """Mask of the Pareto front of final error against chattering."""
        return pareto_front(self.values["final_error"], self.values["chattering"])

    def front_points(self) -> list[dict[str, float]]:
        """The front as (λ, ε, final error, chattering), by increasing chattering."""
        pts = [{"lambda": float(self.lambdas[j]), "epsilon": float(self.epsilons[i]),
                "final_error": float(self.values["final_error"][i, j]),
                "chattering": float(self.values["chattering"][i, j])}
               for i, j in zip(*np.nonzero(self.pareto), strict=True)]
        return sorted(pts, key=lambda p: p["chattering"])

    def as_dict(self) -> dict[str, Any]:
        return {"law": self.law, "lambda": self.lambdas.tolist(),
                "epsilon": self.epsilons.tolist(), "n_draws": self.n_draws,
                "duration": self.duration, "band": self.band, "wall_time": self.wall_time,
                "metrics": {k: v.tolist() for k, v in self.values.items()},
                "diverged": self.diverged.tolist(), "pareto_front": self.front_points(),
                "layout": "metrics[name][i][j]: epsilon[i], lambda[j]"}


def design_map(run: Run, law: str, lambdas: Sequence[float], epsilons: Sequence[float],
               engine: Callable[..., Any], *, duration: float = 3.0, n_draws: int = 1,
               seed: int = 0, band: float = 0.02, chunk: int = 256, max_state: float = 1e6,
               progress: Callable[[int, int], None] | None = None) -> DesignMap:
    """Run the grid (module docstring).  ``n_draws = 1``: the file's own TRUE parameters
    (its ``seed``); more: ``seed``, ``seed + 1``, ... as the file's seed, worst kept."""
    lambdas = np.asarray(lambdas, dtype=float)
    epsilons = np.asarray(epsilons, dtype=float)
    if np.any(lambdas <= 0) or np.any(epsilons < 0):
        raise ValueError("need lambda > 0 and epsilon >= 0 on the whole grid")
    if n_draws < 1:
        raise ValueError(f"n_draws must be >= 1, got {n_draws}")
    start = time.perf_counter()
    file_seed = int(run.value("actuator", "seed"))
    seeds = [file_seed] if n_draws == 1 else [seed + k for k in range(n_draws)]
    x_ref = float(run.value("controller", "x_ref"))
    jobs = [(i, j, s) for i in range(len(epsilons)) for j in range(len(lambdas))
            for s in seeds]
    shape = (len(epsilons), len(lambdas))
    values = {k: np.full(shape, -math.inf) for k in MAP_METRICS}
    diverged = np.zeros(shape, dtype=bool)
    n_samples = round(duration / run.control_period) + 1
    total = len(jobs) * n_samples
    for c0 in range(0, len(jobs), chunk):
        part = jobs[c0:c0 + chunk]
        plants, acts, laws, x0 = [], [], [], []
        for i, j, s in part:
            p = {n: {**run.params[n], "seed": s} for n in run.params}
            ctrl = {**p["controller"], "law": law, "lambda": float(lambdas[j]),
                    "epsilon": float(epsilons[i])}
            plants.append(experiment.true_plant(p["plant"]))
            acts.append(experiment.make_actuator(p["actuator"]))
            laws.append(experiment.make_law(ctrl))
            x0.append(experiment.initial_state(p["plant"]))

        def chunk_progress(done: int, tot: int, c0: int = c0, n: int = len(part)) -> None:
            if progress is not None:
                progress(c0 * n_samples + round(done / max(tot, 1) * n * n_samples), total)

        result = engine(plants, acts, laws, np.array(x0), duration, run.control_period,
                        run.dt, max_state=max_state, progress=chunk_progress)
        for k, (i, j, _) in enumerate(part):
            sim = result.run(k)
            e = sim.x[:, 0] - x_ref
            if sim.diverged:
                diverged[i, j] = True
                got = dict.fromkeys(MAP_METRICS, math.inf)
            else:
                got = {"final_error": final_error(e),
                       "settling_time": settling_time(sim.t, e, band, absolute=True),
                       "chattering": total_variation(sim.u),
                       "control_effort": control_effort(sim.t, sim.u)}
            for name, value in got.items():
                values[name][i, j] = max(values[name][i, j], value)
    if progress is not None:
        progress(total, total)
    return DesignMap(law, lambdas, epsilons, values, len(seeds), duration, band,
                     time.perf_counter() - start, diverged)
