"""Robustness certificate: the closed loop over the whole uncertainty box of a file.

The factors are the parameters with a non-zero bound (Assumption 2.1: m_j, c_j;
Assumption 2.2: ``rho.<name>``), each at its two extremes.  The parameter sets are
the vertices (all 2^k if 2^k <= ``max_full``, else the fold-over of a
Sylvester-Hadamard orthogonal array: strength 3, 32 rows for Section 5's k = 13, see
:func:`covering_design`), ``n_random`` uniform draws from both boxes and the nominal
set; a vertex whose hysteresis is no loop is skipped and counted.  Every set is run
from every initial state of the grid x1 × x2 with every set point, for every law, and
for the sliding-mode laws with both working-point estimators (``bound``, ``bank``).

A run succeeds when it does not diverge, commands nothing non-finite and keeps
|x1 - x_ref| below ``tail_tol`` over the tail window (``max_error_tail``).  Per group
(law, estimator) the certificate gives the success rate and, for every metric, the
worst run with its parameters and initial state.  ``engine`` simulates the runs, with
the signature of :func:`hyst_vsc_ros.core.batch_sim.simulate_batch`.  Why strength 3
covers every single segment's bound: docs/certificate-and-design-map.md.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import experiment
from ..core.hysteresis import PARAM_NAMES, HysteresisError, HysteresisParams
from ..core.metrics import compute_metrics
from ..offline import Run
from .chunked import Mapper, run_chunked

__all__ = ["METRICS", "Case", "Certificate", "Chunk", "Group", "Plan", "certify",
           "covering_design", "plan_cases", "run_chunk"]

#: Metrics reported per group, all "larger is worse".
METRICS: tuple[str, ...] = ("max_error_tail", "final_error", "settling_time", "reaching_time",
                            "total_variation", "control_effort", "infeasible_fraction")
SLIDING = ("theorem", "lemma")


def _hadamard(m: int) -> np.ndarray:
    h = np.ones((1, 1), dtype=int)
    while len(h) < m:
        h = np.block([[h, h], [h, -h]])
    return h


def covering_design(k: int, max_full: int = 256) -> tuple[np.ndarray, str]:
    """Rows of 0/1 levels for k two-level factors, and the design's name.

    ``full``: all 2^k rows.  ``oa3``: with m the smallest power of two > k, the columns
    1..k of a Sylvester-Hadamard matrix of order m (an orthogonal array of strength 2)
    and their fold-over (all levels flipped), 2 m rows of strength 3.
    """
    if k < 0:
        raise ValueError(f"k must be >= 0, got {k}")
    if 2 ** k <= max_full:
        rows = (np.arange(2 ** k)[:, None] >> np.arange(k)[None, :]) & 1
        return rows.astype(bool), "full"
    m = 1
    while m <= k:
        m *= 2
    h = _hadamard(m)[:, 1:k + 1] > 0
    return np.vstack([h, ~h]), "oa3"


@dataclass(frozen=True)
class Case:
    """One closed-loop run of the certificate."""

    index: int
    param_index: int
    source: str  # "vertex", "random" or "nominal"
    law: str
    method: str  # "bound", "bank" or "" (baselines have no estimator)
    hysteresis: HysteresisParams
    plant: dict[str, float]
    x0: tuple[float, float]
    x_ref: float

    def describe(self) -> dict[str, Any]:
        return {"index": self.index, "param_index": self.param_index, "source": self.source,
                "law": self.law, "method": self.method, "x0": list(self.x0),
                "x_ref": self.x_ref, "hysteresis": self.hysteresis.as_dict(),
                "plant": dict(self.plant)}


@dataclass
class Plan:
    """The cases of a certificate and how the parameter sets were chosen."""

    cases: list[Case]
    design: str
    factors: list[str]
    n_vertices: int
    n_skipped_vertices: int
    n_random: int


def plan_cases(run: Run, *, n_random: int = 20, laws: Sequence[str] = ("theorem", "lemma"),
               methods: Sequence[str] = ("bound", "bank"), x1: Sequence[float] = (-1.0, 1.0),
               x2: Sequence[float] = (-1.0, 1.0), x_ref: Sequence[float] = (0.0, 0.5),
               seed: int = 0, max_full: int = 256) -> Plan:
    """All cases of the certificate of ``run`` (module docstring)."""
    ctrl = run.params["controller"]
    box = experiment.uncertainty_box(ctrl)
    nominal_plant = experiment.plant_nominal(run.params["plant"])
    rho_p = experiment.plant_bounds(run.params["plant"])
    lo, hi = box.interval
    h_factors = [n for n in PARAM_NAMES if hi[n] > lo[n]]
    p_factors = [n for n, r in rho_p.items() if r > 0]
    rows, design = covering_design(len(h_factors) + len(p_factors), max_full)
    sets: list[tuple[str, HysteresisParams, dict[str, float]]] = []
    skipped = 0
    p_nom = nominal_plant.params()
    for row in rows:
        hv = {n: getattr(box.nominal, n) for n in PARAM_NAMES}
        hv.update({n: hi[n] if b else lo[n] for n, b in zip(h_factors, row, strict=False)})
        pv = dict(p_nom)
        pv.update({n: p_nom[n] + (rho_p[n] if b else -rho_p[n])
                   for n, b in zip(p_factors, row[len(h_factors):], strict=True)})
        try:
            sets.append(("vertex", HysteresisParams(**hv), pv))
        except HysteresisError:
            skipped += 1
    n_vertices = len(sets)
    rng = np.random.default_rng(seed)
    for hp in box.sample(n_random, rng) if n_random else []:
        pv = {n: p_nom[n] + rng.uniform(-rho_p[n], rho_p[n]) for n in p_nom}
        sets.append(("random", hp, pv))
    sets.append(("nominal", box.nominal, dict(p_nom)))
    cases: list[Case] = []
    for law in laws:
        for method in (methods if law in SLIDING else ("",)):
            for k, (source, hp, pv) in enumerate(sets):
                for a in x1:
                    for b in x2:
                        for r in x_ref:
                            cases.append(Case(len(cases), k, source, law, method, hp, pv,
                                              (float(a), float(b)), float(r)))
    return Plan(cases, design, h_factors + p_factors, n_vertices, skipped, n_random)


@dataclass
class Group:
    """Results of one (law, estimator) over all its cases."""

    law: str
    method: str
    n: int = 0
    n_success: int = 0
    worst: dict[str, dict[str, Any]] = field(default_factory=dict)
    worst_runs: list[dict[str, Any]] = field(default_factory=list)
    t: np.ndarray | None = None
    envelope: np.ndarray | None = None  # max over runs of |x1 - x_ref| per sample

    @property
    def label(self) -> str:
        return f"{self.law}/{self.method}" if self.method else self.law

    @property
    def success_rate(self) -> float:
        return self.n_success / self.n if self.n else math.nan


@dataclass
class Certificate:
    """What :func:`certify` found (``as_dict`` is the JSON of the command)."""

    plan: Plan
    groups: dict[str, Group]
    rows: list[dict[str, Any]]
    duration: float
    tail_tol: float
    wall_time: float
    engine: str

    def comparison(self) -> dict[str, dict[str, float]]:
        """Per sliding law: ``bound`` minus ``bank`` on the same cases (paired)."""
        out: dict[str, dict[str, float]] = {}
        key = lambda r: (r["param_index"], tuple(r["x0"]), r["x_ref"])  # noqa: E731
        for law in SLIDING:
            bound = {key(r): r for r in self.rows if r["law"] == law and r["method"] == "bound"}
            bank = {key(r): r for r in self.rows if r["law"] == law and r["method"] == "bank"}
            common = sorted(set(bound) & set(bank))
            if not common:
                continue
            entry: dict[str, float] = {"n_pairs": float(len(common)),
                                       "success_differs": float(sum(
                                           bound[c]["success"] != bank[c]["success"]
                                           for c in common))}
            for m in ("final_error", "max_error_tail", "settling_time", "total_variation",
                      "infeasible_fraction"):
                d = np.array([bound[c][m] - bank[c][m] for c in common], dtype=float)
                d = d[np.isfinite(d)]
                entry[f"{m}.mean_diff"] = float(d.mean()) if len(d) else math.nan
                entry[f"{m}.max_abs_diff"] = float(np.abs(d).max()) if len(d) else math.nan
            gaps = np.array([bound[c]["mean_v_r_gap"] - bank[c]["mean_v_r_gap"]
                             for c in common], dtype=float)
            entry["v_r_max_minus_v.mean_diff"] = float(np.nanmean(gaps))
            out[law] = entry
        return out

    def failures(self) -> list[dict[str, Any]]:
        return [r for r in self.rows if not r["success"]]

    def as_dict(self) -> dict[str, Any]:
        groups = {}
        for label, g in self.groups.items():
            groups[label] = {"law": g.law, "method": g.method, "n": g.n,
                             "n_success": g.n_success, "success_rate": g.success_rate,
                             "worst": {k: {kk: vv for kk, vv in e.items() if kk != "_rank"}
                                       for k, e in g.worst.items()}}
        return {
            "design": {"name": self.plan.design, "factors": self.plan.factors,
                       "n_vertices": self.plan.n_vertices,
                       "n_skipped_vertices": self.plan.n_skipped_vertices,
                       "n_random": self.plan.n_random},
            "duration": self.duration, "tail_tol": self.tail_tol,
            "wall_time": self.wall_time, "engine": self.engine,
            "n_cases": len(self.rows), "groups": groups,
            "bound_vs_bank": self.comparison(), "runs": self.rows,
        }


def _objects(run: Run, case: Case) -> tuple[Any, Any, Any]:
    plant = experiment.plant_nominal(run.params["plant"]).with_params(**case.plant)
    actuator = experiment.make_actuator(run.params["actuator"], case.hysteresis)
    ctrl = {**run.params["controller"], "law": case.law, "x_ref": case.x_ref}
    if case.method:
        ctrl["working_point.method"] = case.method
    return plant, actuator, experiment.make_law(ctrl)


@dataclass
class Chunk:
    """One task of a certificate: some cases, simulated together by ``engine``
    (picklable, so a chunk can run in another process or on a Dask worker)."""

    run: Run
    cases: list[Case]
    engine: Callable[..., Any]
    duration: float
    tail_tol: float
    settle_band: float
    keep: int
    max_state: float


def run_chunk(chunk: Chunk, progress: Callable[[int, int], None] | None = None
              ) -> tuple[list[dict[str, Any]], dict[str, Group]]:
    """Simulate the cases of ``chunk``; their rows and their partial groups."""
    run, part = chunk.run, chunk.cases
    tail_window = min(1.0, chunk.duration / 2.0)
    objs = [_objects(run, c) for c in part]
    t_full = np.arange(round(chunk.duration / run.control_period) + 1) * run.control_period
    result = chunk.engine([o[0] for o in objs], [o[1] for o in objs], [o[2] for o in objs],
                          np.array([c.x0 for c in part]), chunk.duration, run.control_period,
                          run.dt, max_state=chunk.max_state, progress=progress)
    rows: list[dict[str, Any]] = []
    groups: dict[str, Group] = {}
    for i, case in enumerate(part):
        sim = result.run(i)
        m = compute_metrics(sim, case.hysteresis, target=case.x_ref, band=chunk.settle_band,
                            absolute_band=True, tail_window=tail_window).as_dict()
        ok = (not m["diverged"] and m["nonfinite_v"] == 0
              and m["max_error_tail"] <= chunk.tail_tol)
        gap = sim.v_r_max - sim.v
        row = {**case.describe(), "success": bool(ok),
               **{k: float(m[k]) for k in METRICS}, "diverged": bool(m["diverged"]),
               "mean_v_r_gap": float(np.nanmean(np.where(np.isfinite(gap), gap, np.nan)))
               if np.isfinite(gap).any() else math.nan}
        del row["hysteresis"], row["plant"]
        row["true"] = {**case.hysteresis.as_dict(), **case.plant}
        rows.append(row)
        _account(groups, case, row, sim, chunk.keep, t_full)
    return rows, groups


def certify(run: Run, plan: Plan, engine: Callable[..., Any], *, duration: float = 3.0,
            tail_tol: float = 0.02, settle_band: float = 0.02, keep: int = 3,
            chunk: int = 256, max_state: float = 1e6, mapper: Mapper | None = None,
            progress: Callable[[int, int], None] | None = None) -> Certificate:
    """Run every case of ``plan`` with ``engine`` in chunks; collect the certificate.

    Without ``mapper`` the chunks run here, one after the other, and
    ``progress(done, total)`` counts simulated run-samples; with one, ``progress``
    counts chunks.  The result does not depend on where the chunks ran.
    """
    start = time.perf_counter()
    cases = plan.cases
    chunks = [Chunk(run, cases[c0:c0 + chunk], engine, duration, tail_tol, settle_band, keep,
                    max_state) for c0 in range(0, len(cases), chunk)]
    results = run_chunked(run_chunk, chunks, [len(ch.cases) for ch in chunks],
                          round(duration / run.control_period) + 1, mapper, progress)
    rows: list[dict[str, Any]] = []
    groups: dict[str, Group] = {}
    for part_rows, part_groups in results:
        rows += part_rows
        for label, g in part_groups.items():
            _merge(groups.setdefault(label, Group(g.law, g.method)), g, keep)
    engine_name = getattr(engine, "__qualname__", type(engine).__name__)
    return Certificate(plan, groups, rows, duration, tail_tol,
                       time.perf_counter() - start, f"{engine.__module__}.{engine_name}")


def _merge(into: Group, part: Group, keep: int) -> None:
    """Fold the partial group ``part`` into ``into`` (sums, maxima, worst runs)."""
    into.n += part.n
    into.n_success += part.n_success
    for k, w in part.worst.items():
        if k not in into.worst or w["_rank"] > into.worst[k]["_rank"]:
            into.worst[k] = w
    if part.t is not None:
        into.t = part.t
        into.envelope = (part.envelope.copy() if into.envelope is None
                         else np.fmax(into.envelope, part.envelope))
    into.worst_runs = sorted(into.worst_runs + part.worst_runs, key=lambda r: -r["score"])
    del into.worst_runs[keep:]


def _account(groups: dict[str, Group], case: Case, row: dict[str, Any], sim: Any,
             keep: int, t_full: np.ndarray) -> None:
    label = f"{case.law}/{case.method}" if case.method else case.law
    g = groups.setdefault(label, Group(case.law, case.method))
    g.n += 1
    g.n_success += int(row["success"])
    for k in METRICS:
        value = row[k]
        rank = -math.inf if math.isnan(value) else value
        best = g.worst.get(k)
        if best is None or rank > best["_rank"]:
            g.worst[k] = {"value": value, "_rank": rank, "case": row["index"],
                          "source": row["source"], "x0": row["x0"], "x_ref": row["x_ref"],
                          "true": row["true"]}
    err = np.abs(sim.x[:, 0] - case.x_ref)
    if g.t is None:
        g.t = t_full
        g.envelope = np.zeros(len(t_full))
    n = min(len(err), len(g.envelope))
    g.envelope[:n] = np.fmax(g.envelope[:n], err[:n])
    g.envelope[n:] = math.inf  # a diverged run: unbounded from its end on
    score = row["max_error_tail"] if not math.isnan(row["max_error_tail"]) else math.inf
    g.worst_runs.append({"score": score, "index": row["index"], "x0": row["x0"],
                         "x_ref": row["x_ref"], "source": row["source"],
                         "t": np.asarray(sim.t), "e": sim.x[:, 0] - case.x_ref,
                         "v": np.asarray(sim.v), "u": np.asarray(sim.u)})
    g.worst_runs.sort(key=lambda r: -r["score"])
    del g.worst_runs[keep:]


