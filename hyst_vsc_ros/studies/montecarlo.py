"""Monte Carlo over uncertainty boxes: one draw, one run, one record of what was run.

Each run i gets a :class:`Draw`: its TRUE plant, its TRUE actuator parameters, its
initial state (x0, v0, u0; ``None`` where the run's own code decides) and a ``seed``.
:func:`default_draws` makes Section 5 draws from ``SeedSequence(seed).spawn(n)``, so
run i is the same whatever the number of workers; callers with their own rule
(``hyst-vsc sweep``: the file with ``seed = SEED + i``) pass ``draws=``.  The record of
run i holds ``index``, ``seed``, every TRUE parameter simulated (``plant.<name>``,
``hyst.<name>``, ``initial.*``), the metrics and ``error``, so that it can be
re-simulated from the row alone.

* :func:`monte_carlo`: ``make_run(draw)`` runs ONE closed loop (a ``SimResult``, a
  ``Metrics`` or a flat mapping); in ``multiprocessing`` processes, or here with
  ``workers=1``.
* :func:`monte_carlo_chunks`: ``make_batch(draws)`` runs a chunk at once (e.g.
  :func:`~hyst_vsc_ros.core.batch_sim.simulate_batch`); ``map_chunks(fn, chunks,
  progress)`` decides where chunks run (here, a process pool or a Dask cluster).

An exception in a run (or a chunk) is recorded in ``error`` instead of stopping the
batch.  Nothing here prints: ``progress(done, total)`` is called as runs complete.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import signal
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core.hysteresis import HysteresisParams
from ..core.metrics import Metrics, compute_metrics
from ..core.plants import OneLinkRobot, Plant
from ..core.uncertainty import UncertaintyBox

__all__ = [
    "Draw",
    "MonteCarloResult",
    "Progress",
    "default_draws",
    "default_success",
    "draw_record",
    "evaluate_chunk",
    "monte_carlo",
    "monte_carlo_chunks",
    "split",
    "summarize",
]

#: Progress callback: ``progress(done, total)``.
Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class Draw:
    """The random ingredients of one run (module docstring).

    ``x0`` (plant initial state), ``v0``, ``u0`` (actuator initial input and output)
    are recorded when given; ``None`` leaves them to ``make_run``.
    """

    index: int
    seed: int
    plant: Plant
    hyst: HysteresisParams
    x0: tuple[float, ...] | None = None
    v0: float | None = None
    u0: float | None = None


def draw_record(draw: Draw) -> dict[str, Any]:
    """The part of a record that says what was simulated (module docstring)."""
    record: dict[str, Any] = {"index": int(draw.index), "seed": int(draw.seed),
                              "plant.model": type(draw.plant).__name__}
    record.update({f"plant.{k}": v for k, v in draw.plant.params().items()})
    record.update({f"hyst.{k}": v for k, v in draw.hyst.as_dict().items()})
    if draw.x0 is not None:
        record.update({f"initial.x{i + 1}": float(a) for i, a in enumerate(draw.x0)})
    if draw.v0 is not None:
        record["initial.v"] = float(draw.v0)
    if draw.u0 is not None:
        record["initial.u"] = float(draw.u0)
    return record


def default_draws(n: int, seed: int = 0, plant_nominal: Plant | None = None,
                  plant_rel: float | Mapping[str, float] = 0.25,
                  box: UncertaintyBox | None = None) -> list[Draw]:
    """``n`` reproducible draws (module docstring); defaults are those of Section 5."""
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    plant_nominal = plant_nominal if plant_nominal is not None else OneLinkRobot.section5()
    box = box if box is not None else UncertaintyBox.relative(
        HysteresisParams.section5(), rel_m=0.15, rel_c=0.35)
    draws = []
    for i, child in enumerate(np.random.SeedSequence(seed).spawn(n)):
        rng = np.random.default_rng(child)
        plant = plant_nominal.perturbed(rng, plant_rel)
        hyst = box.sample(1, rng)[0]
        run_seed = int(rng.integers(0, 2**63 - 1))
        draws.append(Draw(index=i, seed=run_seed, plant=plant, hyst=hyst))
    return draws


# ---------------------------------------------------------------- workers
_WORKER: dict[str, Any] = {}


def _init_worker(make_run: Callable[[Draw], Any], metric_kwargs: Mapping[str, Any]) -> None:
    # Ctrl-C reaches the whole process group: the parent stops the pool (and says so
    # once); a worker interrupted in a run would only add a traceback of its own
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _WORKER["make_run"] = make_run
    _WORKER["metric_kwargs"] = dict(metric_kwargs)


def _scalar(value: Any) -> Any:
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value)
    return None


def _values(out: Any, draw: Draw, metric_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """Metrics of one run's output (SimResult, Metrics or mapping) as a flat dict."""
    if isinstance(out, Metrics):
        return out.as_dict()
    if isinstance(out, Mapping):
        return dict(out)
    if hasattr(out, "t") and hasattr(out, "x"):
        values = compute_metrics(out, draw.hyst, **metric_kwargs).as_dict()
        for k, v in getattr(out, "meta", {}).items():
            if _scalar(v) is not None:
                values[f"meta.{k}"] = _scalar(v)
        return values
    raise TypeError(f"a run returned {type(out).__name__}; expected SimResult, Metrics "
                    f"or a mapping")


def _run_one(draw: Draw) -> dict[str, Any]:
    """One run in a worker: a flat record of the draw, the metrics and any error."""
    record = draw_record(draw)
    start = time.perf_counter()
    try:
        record.update(_values(_WORKER["make_run"](draw), draw, _WORKER["metric_kwargs"]))
        record["error"] = ""
    except Exception as exc:  # a failing run is a result, not a crash of the batch
        record["error"] = f"{type(exc).__name__}: {exc}"
    record["run_wall"] = time.perf_counter() - start
    return record


def evaluate_chunk(make_batch: Callable[[Sequence[Draw]], Sequence[Any]],
                   draws: Sequence[Draw],
                   metric_kwargs: Mapping[str, Any] | None = None) -> list[dict[str, Any]]:
    """Records of a chunk of draws run together by ``make_batch`` (one task of a pool).

    ``make_batch(draws)`` returns one SimResult / Metrics / mapping per draw, in order.
    ``run_wall`` is the chunk's wall time divided evenly.  If ``make_batch`` raises,
    every run of the chunk records the error.
    """
    metric_kwargs = dict(metric_kwargs or {})
    records = [draw_record(d) for d in draws]
    start = time.perf_counter()
    try:
        outs = list(make_batch(draws))
        if len(outs) != len(draws):
            raise ValueError(f"make_batch returned {len(outs)} results for {len(draws)} draws")
        for rec, d, out in zip(records, draws, outs, strict=True):
            try:
                rec.update(_values(out, d, metric_kwargs))
                rec["error"] = ""
            except Exception as exc:
                rec["error"] = f"{type(exc).__name__}: {exc}"
    except Exception as exc:
        for rec in records:
            rec["error"] = f"{type(exc).__name__}: {exc}"
    per_run = (time.perf_counter() - start) / max(1, len(draws))
    for rec in records:
        rec["run_wall"] = per_run
    return records


# ---------------------------------------------------------------- summary
def default_success(record: Mapping[str, Any]) -> bool:
    """No error, not diverged, and a finite settling time."""
    return (not record.get("error") and not record.get("diverged", False)
            and math.isfinite(float(record.get("settling_time", math.inf))))


_NOT_METRICS = ("index", "seed", "error", "success", "run_wall")
_NOT_METRIC_PREFIX = ("plant.", "hyst.", "meta.", "initial.")


def summarize(runs: Iterable[Mapping[str, Any]]) -> dict[str, dict[str, float]]:
    """Per numeric metric: mean, std, min, p5, p50, p95, max over the finite values,
    ``worst`` (the largest value, inf included: every metric here is better smaller),
    ``worst_index`` (its run), ``n_finite`` and ``n``.  ``seg_count.*``/``seg_frac.*``
    missing from a run count as 0; other missing values as nan.  Failed runs (error)
    are left out."""
    runs = [r for r in runs if not r.get("error")]
    keys: list[str] = []
    for r in runs:
        for k, v in r.items():
            if (k not in keys and k not in _NOT_METRICS and not k.startswith(_NOT_METRIC_PREFIX)
                    and _scalar(v) is not None):
                keys.append(k)
    out: dict[str, dict[str, float]] = {}
    for k in keys:
        fill = 0.0 if k.startswith(("seg_count.", "seg_frac.")) else math.nan
        vals = np.array([float(r.get(k, fill)) for r in runs])
        idx = np.array([int(r["index"]) for r in runs])
        fin = vals[np.isfinite(vals)]
        stats = {"n": float(len(vals)), "n_finite": float(len(fin))}
        if len(fin):
            p5, p50, p95 = np.percentile(fin, [5, 50, 95])
            stats.update(mean=float(fin.mean()), std=float(fin.std()), min=float(fin.min()),
                         p5=float(p5), p50=float(p50), p95=float(p95), max=float(fin.max()))
        else:
            stats.update({s: math.nan for s in ("mean", "std", "min", "p5", "p50", "p95",
                                                "max")})
        ranked = np.where(np.isnan(vals), -math.inf, vals)
        if len(vals) and np.any(~np.isnan(vals)):
            j = int(np.argmax(ranked))
            stats.update(worst=float(vals[j]), worst_index=float(idx[j]))
        else:
            stats.update(worst=math.nan, worst_index=math.nan)
        out[k] = stats
    return out


@dataclass
class MonteCarloResult:
    """Per-run records (sorted by index), their summary, the success rate and timings."""

    runs: list[dict[str, Any]]
    summary: dict[str, dict[str, float]]
    success_rate: float
    n: int
    seed: int
    workers: int
    wall_time: float
    draws: list[Draw] = field(default_factory=list, repr=False)

    def column(self, name: str) -> np.ndarray:
        """One field over the runs as a float array (nan where missing or not a number)."""
        out = []
        for r in self.runs:
            v = _scalar(r.get(name))
            out.append(math.nan if v is None else float(v))
        return np.array(out)

    def failures(self) -> list[dict[str, Any]]:
        """Records of the runs that did not succeed."""
        return [r for r in self.runs if not r["success"]]

    def as_dict(self) -> dict[str, Any]:
        return {"n": self.n, "seed": self.seed, "workers": self.workers,
                "wall_time": self.wall_time, "success_rate": self.success_rate,
                "summary": self.summary, "runs": self.runs}


def _finish(records: list[dict[str, Any]], draws: list[Draw], seed: int, workers: int,
            wall: float, success: Callable[[Mapping[str, Any]], bool]) -> MonteCarloResult:
    records.sort(key=lambda r: r["index"])
    for r in records:
        r["success"] = bool(success(r))
    rate = float(np.mean([r["success"] for r in records])) if records else math.nan
    return MonteCarloResult(runs=records, summary=summarize(records), success_rate=rate,
                            n=len(records), seed=seed, workers=workers, wall_time=wall,
                            draws=draws)


def monte_carlo(make_run: Callable[[Draw], Any], n: int, seed: int = 0, workers: int = 2,
                progress: Progress | None = None, *, plant_nominal: Plant | None = None,
                plant_rel: float | Mapping[str, float] = 0.25,
                box: UncertaintyBox | None = None, draws: list[Draw] | None = None,
                metric_kwargs: Mapping[str, Any] | None = None,
                success: Callable[[Mapping[str, Any]], bool] = default_success,
                chunksize: int | None = None) -> MonteCarloResult:
    """Run ``make_run`` on ``n`` draws (module docstring) with ``workers`` processes.

    ``draws`` overrides the default draws (then ``n`` is ignored).  ``metric_kwargs`` go
    to :func:`~hyst_vsc_ros.core.metrics.compute_metrics` when a run returns a
    SimResult.  ``success(record)`` decides each run's ``success`` flag.
    ``progress(done, n)`` is called after each run.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if draws is None:
        draws = default_draws(n, seed, plant_nominal, plant_rel, box)
    n = len(draws)
    metric_kwargs = dict(metric_kwargs or {})
    start = time.perf_counter()
    records: list[dict[str, Any]] = []
    if progress:
        progress(0, n)
    if workers == 1 or n <= 1:
        _init_worker(make_run, metric_kwargs)
        try:
            for d in draws:
                records.append(_run_one(d))
                if progress:
                    progress(len(records), n)
        finally:
            _WORKER.clear()
    else:
        methods = mp.get_all_start_methods()
        ctx = mp.get_context("fork" if "fork" in methods else None)
        if chunksize is None:  # runs take ~0.1-1 s: per-task IPC is negligible, and 1
            chunksize = 1      # keeps the progress bar and the load balance fine-grained
        with ctx.Pool(workers, initializer=_init_worker,
                      initargs=(make_run, metric_kwargs)) as pool:
            for rec in pool.imap_unordered(_run_one, draws, chunksize=chunksize):
                records.append(rec)
                if progress:
                    progress(len(records), n)
    return _finish(records, draws, seed, workers, time.perf_counter() - start, success)


#: ``map_chunks(fn, chunks, progress) -> [fn(chunk) for chunk in chunks]`` (any order of
#: execution, results in chunk order); ``progress(done_chunks, total_chunks)`` or None.
MapChunks = Callable[[Callable[[Any], Any], Sequence[Any], Progress | None], list[Any]]


def _map_here(fn: Callable[[Any], Any], chunks: Sequence[Any],
              progress: Progress | None) -> list[Any]:
    out = []
    for chunk in chunks:
        out.append(fn(chunk))
        if progress:
            progress(len(out), len(chunks))
    return out


class _ChunkTask:
    """Picklable ``fn(chunk)`` for a pool or a cluster: :func:`evaluate_chunk`."""

    def __init__(self, make_batch: Callable[[Sequence[Draw]], Sequence[Any]],
                 metric_kwargs: Mapping[str, Any]) -> None:
        self.make_batch, self.metric_kwargs = make_batch, dict(metric_kwargs)

    def __call__(self, draws: Sequence[Draw]) -> list[dict[str, Any]]:
        return evaluate_chunk(self.make_batch, draws, self.metric_kwargs)


def split(items: Sequence[Any], size: int) -> list[list[Any]]:
    """Consecutive chunks of at most ``size`` items (size >= 1)."""
    if size < 1:
        raise ValueError(f"chunk size must be >= 1, got {size}")
    return [list(items[i:i + size]) for i in range(0, len(items), size)]


def monte_carlo_chunks(make_batch: Callable[[Sequence[Draw]], Sequence[Any]],
                       draws: list[Draw], chunk_size: int = 100, *,
                       map_chunks: MapChunks | None = None, workers: int = 1,
                       seed: int = 0, progress: Progress | None = None,
                       metric_kwargs: Mapping[str, Any] | None = None,
                       success: Callable[[Mapping[str, Any]], bool] = default_success
                       ) -> MonteCarloResult:
    """Run the draws in chunks of ``chunk_size``, each chunk one ``make_batch`` call.

    ``map_chunks`` (see :data:`MapChunks`) runs the chunks, in this process by default;
    ``workers`` is only recorded.  ``progress(done_runs, total_runs)`` is called as
    chunks complete.  The records do not depend on the chunking or on where chunks
    ran (each run's arithmetic is independent of the others in its batch).
    """
    chunks = split(draws, chunk_size) if draws else []
    sizes = [len(c) for c in chunks]
    n = len(draws)

    def chunk_progress(done: int, total: int) -> None:
        if progress:
            progress(sum(sizes[:done]) if done < total else n, n)

    if progress:
        progress(0, n)
    start = time.perf_counter()
    mapper = map_chunks if map_chunks is not None else _map_here
    task = _ChunkTask(make_batch, metric_kwargs or {})
    results = mapper(task, chunks, chunk_progress if progress else None)
    records = [rec for chunk in results for rec in chunk]
    return _finish(records, draws, seed, workers, time.perf_counter() - start, success)
