"""Where the tasks of a sweep run: this process, a local process pool, or a Dask cluster.

:func:`run_chunks` maps a picklable ``fn`` over chunks (each chunk one task, e.g. one
batch of closed-loop runs) and returns the results in chunk order, whatever the order
of completion, so the outcome does not depend on where or how the chunks ran:

* ``scheduler=None``, ``workers=1``: in this process, one chunk after the other;
* ``scheduler=None``, ``workers>1``: a ``multiprocessing`` pool on this machine
  ("fork" start method where available);
* ``scheduler="tcp://HOST:PORT"`` (or a ``distributed.Client``): the chunks are
  submitted to that Dask scheduler.  Dask is optional (``pip install
  'hyst_vsc_ros[dask]'``); the workers need this package installed (same version).

``progress(done_chunks, total_chunks)`` is called as chunks complete.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Sequence
from typing import Any

__all__ = ["ChunkMapper", "run_chunks"]

Progress = Callable[[int, int], None]


def _indexed(job: tuple[Callable[[Any], Any], int, Any]) -> tuple[int, Any]:
    fn, i, chunk = job
    return i, fn(chunk)


def _run_pool(fn: Callable[[Any], Any], chunks: Sequence[Any], workers: int,
              progress: Progress | None) -> list[Any]:
    methods = mp.get_all_start_methods()
    ctx = mp.get_context("fork" if "fork" in methods else None)
    out: list[Any] = [None] * len(chunks)
    done = 0
    with ctx.Pool(min(workers, len(chunks))) as pool:
        jobs = [(fn, i, c) for i, c in enumerate(chunks)]
        for i, res in pool.imap_unordered(_indexed, jobs, chunksize=1):
            out[i] = res
            done += 1
            if progress:
                progress(done, len(chunks))
    return out


def _run_dask(fn: Callable[[Any], Any], chunks: Sequence[Any], scheduler: Any,
              progress: Progress | None) -> list[Any]:
    try:
        from distributed import Client, as_completed
    except ImportError as err:
        raise ImportError("--scheduler needs Dask: pip install 'dask[distributed]' "
                          f"({err})") from None
    own = not isinstance(scheduler, Client)
    try:
        client = Client(scheduler, timeout="30s") if own else scheduler
    except OSError as err:
        raise OSError(f"cannot reach the Dask scheduler {scheduler}: {err}") from None
    try:
        futures = client.map(fn, list(chunks), pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        out: list[Any] = [None] * len(chunks)
        done = 0
        for fut in as_completed(futures):
            out[index[fut.key]] = fut.result()
            done += 1
            if progress:
                progress(done, len(chunks))
        return out
    finally:
        if own:
            client.close()


def run_chunks(chunks: Sequence[Any], fn: Callable[[Any], Any], scheduler: Any = None,
               progress: Progress | None = None, workers: int = 1) -> list[Any]:
    """``[fn(c) for c in chunks]`` here, on a local pool or on Dask (module docstring).

    Parameters
    ----------
    chunks : sequence
        One task each (picklable).
    fn : callable
        Picklable (a module-level function or an instance of a module-level class).
    scheduler : str or distributed.Client, optional
        Dask scheduler address ``tcp://HOST:PORT``; None: this machine.
    progress : callable(done, total), optional
    workers : int
        Local processes when ``scheduler`` is None (>= 1).
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if not chunks:
        return []
    if scheduler is not None:
        return _run_dask(fn, chunks, scheduler, progress)
    if workers == 1 or len(chunks) == 1:
        out = []
        for c in chunks:
            out.append(fn(c))
            if progress:
                progress(len(out), len(chunks))
        return out
    return _run_pool(fn, chunks, workers, progress)


class ChunkMapper:
    """``map_chunks(fn, chunks, progress)`` for :func:`~hyst_vsc_ros.core.montecarlo.
    monte_carlo_chunks`, bound to a scheduler and a number of local workers."""

    def __init__(self, scheduler: Any = None, workers: int = 1) -> None:
        self.scheduler, self.workers = scheduler, int(workers)

    def __call__(self, fn: Callable[[Any], Any], chunks: Sequence[Any],
                 progress: Progress | None) -> list[Any]:
        return run_chunks(chunks, fn, self.scheduler, progress, self.workers)
