"""Monte Carlo over the uncertainty boxes of Section 5, in parallel processes.

Each run i gets a :class:`Draw`: a true plant (each parameter uniform within
±``plant_rel``·|nominal|, default 25 %), a true actuator drawn uniformly from the
hysteresis :class:`~hyst_vsc_ros.core.uncertainty.UncertaintyBox` (default: Section 5
nominal with 35 % on c_j and 15 % on m_j) and an integer seed for whatever else the run
randomises (initial state, ...).  Draws come from ``SeedSequence(seed).spawn(n)``, so
run i is the same whatever the number of workers and the completion order.

``make_run(draw)`` builds and runs one closed loop and returns a
:class:`~hyst_vsc_ros.core.simulate.SimResult` (metrics are then computed against the
TRUE actuator ``draw.hyst``), a :class:`~hyst_vsc_ros.core.metrics.Metrics`, or a flat
mapping of numbers.  An exception in a run is recorded in its ``error`` field (the run
counts as a failure) instead of stopping the batch.

Workers are processes (``multiprocessing``, "fork" start method where available, so
``make_run`` may be a closure; with "spawn" it must be picklable).  ``workers=1`` runs
in this process.  A small progress bar and the wall time go to stderr.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import sys
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, TextIO

import numpy as np

from .hysteresis import HysteresisParams
from .metrics import Metrics, compute_metrics
from .plants import OneLinkRobot, Plant
from .uncertainty import UncertaintyBox

__all__ = [
    "Draw",
    "MonteCarloResult",
    "ProgressBar",
    "default_draws",
    "default_success",
    "monte_carlo",
    "summarize",
]


@dataclass(frozen=True)
class Draw:
    """The random ingredients of one run."""

    index: int
    seed: int
    plant: Plant
    hyst: HysteresisParams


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


class ProgressBar:
    """A minimal text progress bar (``[#####-----] 50/100 (50%) 3.2 s, eta 3.2 s``).

    Redraws at most every ``min_interval`` seconds (and at the end) on ``stream``.
    """

    def __init__(self, total: int, stream: TextIO | None = None, label: str = "monte carlo",
                 width: int = 30, min_interval: float = 0.2) -> None:
        self.total, self.done = int(total), 0
        self.stream = stream if stream is not None else sys.stderr
        self.label, self.width, self.min_interval = label, int(width), float(min_interval)
        self.start = time.perf_counter()
        self._last = -math.inf
        self._shown = -1
        self._draw(force=True)

    def update(self, k: int = 1) -> None:
        self.done = min(self.total, self.done + k)
        self._draw(force=self.done == self.total)

    def _draw(self, force: bool = False) -> None:
        now = time.perf_counter()
        if not force and now - self._last < self.min_interval:
            return
        self._last = now
        self._shown = self.done
        elapsed = now - self.start
        frac = self.done / self.total if self.total else 1.0
        filled = round(frac * self.width)
        eta = elapsed / self.done * (self.total - self.done) if self.done else math.nan
        eta_txt = f"eta {eta:.1f} s" if math.isfinite(eta) else "eta ?"
        self.stream.write(f"\r{self.label} [{'#' * filled}{'-' * (self.width - filled)}] "
                          f"{self.done}/{self.total} ({100 * frac:3.0f}%) "
                          f"{elapsed:.1f} s, {eta_txt}  ")
        self.stream.flush()

    def close(self) -> None:
        if self._shown != self.done:
            self._draw(force=True)
        self.stream.write("\n")
        self.stream.flush()


# ---------------------------------------------------------------- workers
_WORKER: dict[str, Any] = {}


def _init_worker(make_run: Callable[[Draw], Any], metric_kwargs: Mapping[str, Any]) -> None:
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


def _run_one(draw: Draw) -> dict[str, Any]:
    """One run in a worker: a flat record of the draw, the metrics and any error."""
    record: dict[str, Any] = {"index": draw.index, "seed": draw.seed}
    record.update({f"plant.{k}": v for k, v in draw.plant.params().items()})
    record.update({f"hyst.{k}": v for k, v in draw.hyst.as_dict().items()})
    start = time.perf_counter()
    try:
        out = _WORKER["make_run"](draw)
        if isinstance(out, Metrics):
            values = out.as_dict()
        elif isinstance(out, Mapping):
            values = dict(out)
        elif hasattr(out, "t") and hasattr(out, "x"):
            values = compute_metrics(out, draw.hyst, **_WORKER["metric_kwargs"]).as_dict()
            for k, v in getattr(out, "meta", {}).items():
                if _scalar(v) is not None:
                    values[f"meta.{k}"] = _scalar(v)
        else:
            raise TypeError(f"make_run returned {type(out).__name__}; expected SimResult, "
                            f"Metrics or a mapping")
        record.update(values)
        record["error"] = ""
    except Exception as exc:  # a failing run is a result, not a crash of the batch
        record["error"] = f"{type(exc).__name__}: {exc}"
    record["run_wall"] = time.perf_counter() - start
    return record


# ---------------------------------------------------------------- summary
def default_success(record: Mapping[str, Any]) -> bool:
    """No error, not diverged, and a finite settling time."""
    return (not record.get("error") and not record.get("diverged", False)
            and math.isfinite(float(record.get("settling_time", math.inf))))


_NOT_METRICS = ("index", "seed", "error", "success", "run_wall")
_NOT_METRIC_PREFIX = ("plant.", "hyst.", "meta.")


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


def monte_carlo(make_run: Callable[[Draw], Any], n: int, seed: int = 0, workers: int = 2,
                progress: bool = True, *, plant_nominal: Plant | None = None,
                plant_rel: float | Mapping[str, float] = 0.25,
                box: UncertaintyBox | None = None, draws: list[Draw] | None = None,
                metric_kwargs: Mapping[str, Any] | None = None,
                success: Callable[[Mapping[str, Any]], bool] = default_success,
                stream: TextIO | None = None, chunksize: int | None = None
                ) -> MonteCarloResult:
    """Run ``make_run`` on ``n`` draws (module docstring) with ``workers`` processes.

    ``draws`` overrides the default draws (then ``n`` is ignored).  ``metric_kwargs`` go
    to :func:`~hyst_vsc_ros.core.metrics.compute_metrics` when a run returns a
    SimResult.  ``success(record)`` decides each run's ``success`` flag.  With
    ``progress`` a progress bar and the wall time are written to ``stream`` (stderr).
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if draws is None:
        draws = default_draws(n, seed, plant_nominal, plant_rel, box)
    n = len(draws)
    stream = stream if stream is not None else sys.stderr
    bar = ProgressBar(n, stream) if progress else None
    metric_kwargs = dict(metric_kwargs or {})
    start = time.perf_counter()
    records: list[dict[str, Any]] = []
    if workers == 1 or n <= 1:
        _init_worker(make_run, metric_kwargs)
        try:
            for d in draws:
                records.append(_run_one(d))
                if bar:
                    bar.update()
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
                if bar:
                    bar.update()
    wall = time.perf_counter() - start
    records.sort(key=lambda r: r["index"])
    for r in records:
        r["success"] = bool(success(r))
    rate = float(np.mean([r["success"] for r in records])) if records else math.nan
    if bar:
        bar.close()
        per_run = float(np.mean([r["run_wall"] for r in records])) if records else math.nan
        stream.write(f"monte carlo: {n} runs in {wall:.2f} s wall on {workers} worker(s), "
                     f"{per_run:.3f} s per run, success rate {100 * rate:.1f} %\n")
        stream.flush()
    return MonteCarloResult(runs=records, summary=summarize(records), success_rate=rate,
                            n=n, seed=seed, workers=workers, wall_time=wall, draws=draws)
