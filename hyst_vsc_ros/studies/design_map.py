"""Design map: how λ (the surface s = x2 + λ (x1 - x_ref)) and ε (the boundary layer)
trade accuracy against chattering for one law (docs/certificate-and-design-map.md,
"Design map").

For every (λ, ε) of a grid the closed loop of a parameter file is run for each TRUE
parameter set given (the file's own draw, or several draws from its boxes; the worst
value over the draws is kept): final error, settling time into ``band``, chattering
(total variation of u) and control effort (∫|u| dt).  The Pareto front is the set of
grid points not dominated in (final error, chattering).  ``engine`` simulates the runs,
with the signature of :func:`hyst_vsc_ros.core.batch_sim.simulate_batch`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import experiment
from ..core.metrics import control_effort, final_error, settling_time, total_variation
from ..offline import Run
from .chunked import Mapper, run_chunked

__all__ = ["MAP_METRICS", "DesignMap", "MapChunk", "design_map", "grid", "pareto_front",
           "run_map_chunk"]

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


@dataclass
class MapChunk:
    """One task of a design map: some (ε index, λ index, seed) jobs, simulated together
    by ``engine`` (picklable, so it can run in another process or on a Dask worker)."""

    run: Run
    law: str
    lambdas: np.ndarray
    epsilons: np.ndarray
    jobs: list[tuple[int, int, int]]
    engine: Callable[..., Any]
    duration: float
    band: float
    max_state: float


def run_map_chunk(chunk: MapChunk, progress: Callable[[int, int], None] | None = None
                  ) -> list[tuple[int, int, bool, dict[str, float]]]:
    """Simulate the jobs of ``chunk``: (i, j, diverged, metrics) per job, in order."""
    run = chunk.run
    x_ref = float(run.value("controller", "x_ref"))
    plants, acts, laws, x0 = [], [], [], []
    for i, j, s in chunk.jobs:
        p = {n: {**run.params[n], "seed": s} for n in run.params}
        ctrl = {**p["controller"], "law": chunk.law, "lambda": float(chunk.lambdas[j]),
                "epsilon": float(chunk.epsilons[i])}
        plants.append(experiment.true_plant(p["plant"]))
        acts.append(experiment.make_actuator(p["actuator"]))
        laws.append(experiment.make_law(ctrl))
        x0.append(experiment.initial_state(p["plant"]))
    result = chunk.engine(plants, acts, laws, np.array(x0), chunk.duration,
                          run.control_period, run.dt, max_state=chunk.max_state,
                          progress=progress)
    out = []
    for k, (i, j, _) in enumerate(chunk.jobs):
        sim = result.run(k)
        e = sim.x[:, 0] - x_ref
        if sim.diverged:
            got = dict.fromkeys(MAP_METRICS, math.inf)
        else:
            got = {"final_error": final_error(e),
                   "settling_time": settling_time(sim.t, e, chunk.band, absolute=True),
                   "chattering": total_variation(sim.u),
                   "control_effort": control_effort(sim.t, sim.u)}
        out.append((i, j, bool(sim.diverged), got))
    return out


def design_map(run: Run, law: str, lambdas: Sequence[float], epsilons: Sequence[float],
               engine: Callable[..., Any], *, duration: float = 3.0, n_draws: int = 1,
               seed: int = 0, band: float = 0.02, chunk: int = 256, max_state: float = 1e6,
               mapper: Mapper | None = None,
               progress: Callable[[int, int], None] | None = None) -> DesignMap:
    """Run the grid (module docstring).  ``n_draws = 1``: the file's own TRUE parameters
    (its ``seed``); more: ``seed``, ``seed + 1``, ... as the file's seed, worst kept.

    Without ``mapper`` the chunks of ``chunk`` jobs run here, one after the other, and
    ``progress(done, total)`` counts simulated run-samples; with one, ``progress`` counts
    chunks.  The map does not depend on where the chunks ran.
    """
    lambdas = np.asarray(lambdas, dtype=float)
    epsilons = np.asarray(epsilons, dtype=float)
    if np.any(lambdas <= 0) or np.any(epsilons < 0):
        raise ValueError("need lambda > 0 and epsilon >= 0 on the whole grid")
    if n_draws < 1:
        raise ValueError(f"n_draws must be >= 1, got {n_draws}")
    if chunk < 1:
        raise ValueError(f"chunk must be >= 1, got {chunk}")
    start = time.perf_counter()
    file_seed = int(run.value("actuator", "seed"))
    seeds = [file_seed] if n_draws == 1 else [seed + k for k in range(n_draws)]
    jobs = [(i, j, s) for i in range(len(epsilons)) for j in range(len(lambdas))
            for s in seeds]
    chunks = [MapChunk(run, law, lambdas, epsilons, jobs[c0:c0 + chunk], engine, duration,
                       band, max_state) for c0 in range(0, len(jobs), chunk)]
    results = run_chunked(run_map_chunk, chunks, [len(ch.jobs) for ch in chunks],
                          round(duration / run.control_period) + 1, mapper, progress)
    shape = (len(epsilons), len(lambdas))
    values = {k: np.full(shape, -math.inf) for k in MAP_METRICS}
    diverged = np.zeros(shape, dtype=bool)
    for part in results:
        for i, j, div, got in part:
            diverged[i, j] |= div
            for name, value in got.items():
                values[name][i, j] = max(values[name][i, j], value)
    return DesignMap(law, lambdas, epsilons, values, len(seeds), duration, band,
                     time.perf_counter() - start, diverged)
