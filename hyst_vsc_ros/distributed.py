"""Where the tasks of a sweep run: this process, a local process pool, or a Dask cluster.

:func:`run_chunks` maps a picklable ``fn`` over chunks (each chunk one task, e.g. one
batch of closed-loop runs) and returns the results in chunk order, whatever the order
of completion, so the outcome does not depend on where or how the chunks ran:

* ``scheduler=None``, ``workers=1``: in this process, one chunk after the other;
* ``scheduler=None``, ``workers>1``: a ``multiprocessing`` pool on this machine
  ("fork" start method where available; ``warm_up()`` runs here first, so that the
  forked workers inherit what it loaded, e.g. compiled kernels, instead of each loading
  it again); a worker that ends before its task is done (killed, e.g. out of memory)
  ends the run with ``ChildProcessError`` (``multiprocessing.Pool`` alone would wait
  for its result for ever), which the commands report in one line with exit code 1;
* ``scheduler="tcp://HOST:PORT"`` (or a ``distributed.Client``): the chunks are
  submitted to that Dask scheduler.  Dask is optional (``pip install
  'hyst_vsc_ros[dask]'``); the workers need this package installed (same version).

``progress(done_chunks, total_chunks)`` is called as chunks complete.  Finer progress
from inside the tasks: a task calls :func:`work_done` (units of its choosing, e.g.
run-samples); ``units_progress(total_units_so_far)`` then reports them, in this
process and from a local pool (a shared counter, polled every 0.25 s).  Tasks on a
Dask cluster report by chunk only.
"""

from __future__ import annotations

import asyncio
import multiprocessing as mp
import signal
import socket
from collections.abc import Callable, Sequence
from typing import Any

__all__ = ["ChunkMapper", "check_scheduler", "run_chunks", "work_done"]

Progress = Callable[[int, int], None]

#: Where :func:`work_done` reports: set in this process by :func:`run_chunks`, and in
#: local pool workers by their initializer.
_SINK: dict[str, Any] = {}


def work_done(units: int) -> None:
    """Report ``units`` of work done by the current task (no-op outside run_chunks)."""
    sink = _SINK.get("sink")
    if sink is not None:
        sink(int(units))


class _Counter:
    """Shared counter of a local pool (a ``multiprocessing.Value``)."""

    def __init__(self, value: Any) -> None:
        self.value = value

    def __call__(self, units: int) -> None:
        with self.value.get_lock():
            self.value.value += units


def _init_pool(value: Any) -> None:
    # Ctrl-C reaches the whole process group: the parent stops the pool (and says so
    # once); a worker interrupted in a task would only add a traceback of its own
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _SINK["sink"] = _Counter(value)


def _indexed(job: tuple[Callable[[Any], Any], int, Any]) -> tuple[int, Any]:
    fn, i, chunk = job
    return i, fn(chunk)


def _check_workers(ours: dict[int, Any], others: set[int]) -> None:
    """Raise ChildProcessError if a worker of the pool has ended before the pool: its
    task is lost, and ``multiprocessing.Pool`` would wait for its result for ever (it
    starts a new worker and says nothing).  ``ours`` collects the workers seen so far."""
    for p in mp.active_children():
        if p.pid not in others:
            ours.setdefault(p.pid, p)
    for p in ours.values():
        if p.exitcode is not None:
            code = p.exitcode
            how = (f"killed by signal {-code}" + (" (SIGKILL: e.g. out of memory)"
                                                  if -code == signal.SIGKILL else "")
                   if code < 0 else f"exit code {code}")
            raise ChildProcessError(f"a worker of the local pool (pid {p.pid}) ended before "
                                    f"its task was done ({how}); nothing of the run is kept")


def _run_pool(fn: Callable[[Any], Any], chunks: Sequence[Any], workers: int,
              progress: Progress | None, units_progress: Callable[[int], None] | None,
              warm_up: Callable[[], Any] | None = None) -> list[Any]:
    methods = mp.get_all_start_methods()
    ctx = mp.get_context("fork" if "fork" in methods else None)
    if warm_up is not None and ctx.get_start_method() == "fork":
        warm_up()
    out: list[Any] = [None] * len(chunks)
    done = 0
    counter = ctx.Value("q", 0)
    others = {p.pid for p in mp.active_children()}
    ours: dict[int, Any] = {}  # the pool's workers, also those that have ended
    with ctx.Pool(min(workers, len(chunks)), initializer=_init_pool,
                  initargs=(counter,)) as pool:
        _check_workers(ours, others)  # every worker, before any task can end one
        jobs = [(fn, i, c) for i, c in enumerate(chunks)]
        results = pool.imap_unordered(_indexed, jobs, chunksize=1)
        while done < len(chunks):
            try:
                i, res = results.next(timeout=0.25)
            except mp.TimeoutError:
                _check_workers(ours, others)
                if units_progress:
                    units_progress(counter.value)
                continue
            out[i] = res
            done += 1
            if progress:
                progress(done, len(chunks))
    return out


#: Seconds to wait for a Dask scheduler to answer.
CONNECT_TIMEOUT = 10.0


def _dask() -> Any:
    """The ``distributed`` module, or a one-line ImportError saying how to install it."""
    try:
        import distributed
    except ImportError as err:
        raise ImportError("--scheduler needs Dask: pip install 'dask[distributed]' "
                          f"({err})") from None
    return distributed


def _client(scheduler: Any) -> tuple[Any, bool]:
    """(client, whether we own it) for an address or an existing Client."""
    Client = _dask().Client
    if isinstance(scheduler, Client):
        return scheduler, False
    try:
        return Client(scheduler, timeout=f"{CONNECT_TIMEOUT}s"), True
    except (OSError, ValueError) as err:
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise OSError(f"cannot reach the Dask scheduler {scheduler}: {first}") from None


def check_scheduler(scheduler: Any, timeout: float = CONNECT_TIMEOUT) -> None:
    """Raise ImportError / OSError (one line) unless a Dask scheduler answers at
    ``scheduler`` within ``timeout`` seconds.

    The address is probed before any client is made: a TCP connection (refused or
    unreachable: "cannot reach"), then Dask's own ``identity`` request; a peer that
    accepts but does not answer it as a scheduler (a web server, a silent listener)
    is "not a Dask scheduler".  A ``distributed.Client`` is taken as it is.
    """
    distributed = _dask()
    if isinstance(scheduler, distributed.Client):
        return
    address = str(scheduler)
    host, port = _host_port(address)
    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except OSError as err:
        raise OSError(f"cannot reach the Dask scheduler {address}: "
                      f"{err.strerror or type(err).__name__}") from None
    try:
        reply = asyncio.run(asyncio.wait_for(_identity(address, timeout), timeout))
    except Exception as err:  # a timeout, a protocol error, a closed connection
        why = (f"no Dask answer within {timeout:g} s"
               if isinstance(err, (asyncio.TimeoutError, TimeoutError))
               else f"its answer is not Dask's protocol: {type(err).__name__}")
        raise OSError(f"{address} answers but is not a Dask scheduler ({why})") from None
    if not (isinstance(reply, dict) and reply.get("type") == "Scheduler"):
        kind = reply.get("type") if isinstance(reply, dict) else type(reply).__name__
        raise OSError(f"{address} answers but is not a Dask scheduler (it is a {kind})")


def _host_port(address: str) -> tuple[str, int]:
    """``tcp://HOST:PORT`` → (HOST, PORT); ValueError naming the expected form."""
    rest = address.split("://", 1)[1] if "://" in address else address
    if address.count("://") > 1 or ("://" in address and not address.startswith(
            ("tcp://", "tls://"))):
        raise ValueError(f"--scheduler must be tcp://HOST:PORT, got {address!r}")
    host, sep, port = rest.rpartition(":")
    if not (sep and host and port.isdigit() and 0 < int(port) < 65536):
        raise ValueError(f"--scheduler must be tcp://HOST:PORT, got {address!r}")
    return host.strip("[]"), int(port)


async def _identity(address: str, timeout: float) -> Any:
    """Dask's ``identity`` request: a scheduler answers ``{"type": "Scheduler", ...}``."""
    comm = await _dask().comm.connect(address, timeout=timeout)
    try:
        await comm.write({"op": "identity", "reply": True})
        return await comm.read()
    finally:
        comm.abort()


def _run_dask(fn: Callable[[Any], Any], chunks: Sequence[Any], scheduler: Any,
              progress: Progress | None) -> list[Any]:
    client, own = _client(scheduler)
    as_completed = _dask().as_completed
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
               progress: Progress | None = None, workers: int = 1,
               units_progress: Callable[[int], None] | None = None,
               warm_up: Callable[[], Any] | None = None) -> list[Any]:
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
    units_progress : callable(units), optional
        Work reported by the tasks with :func:`work_done` (module docstring).
    warm_up : callable(), optional
        Run in this process before a local pool forks (module docstring).
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if not chunks:
        return []
    if scheduler is not None:
        return _run_dask(fn, chunks, scheduler, progress)
    if workers == 1 or len(chunks) == 1:
        total = [0]

        def sink(units: int) -> None:
            total[0] += units
            if units_progress:
                units_progress(total[0])

        out = []
        _SINK["sink"] = sink
        try:
            for c in chunks:
                out.append(fn(c))
                if progress:
                    progress(len(out), len(chunks))
        finally:
            _SINK.pop("sink", None)
        return out
    return _run_pool(fn, chunks, workers, progress, units_progress, warm_up)


class ChunkMapper:
    """``map_chunks(fn, chunks, progress)`` for :func:`~hyst_vsc_ros.studies.montecarlo.
    monte_carlo_chunks`, bound to a scheduler and a number of local workers."""

    def __init__(self, scheduler: Any = None, workers: int = 1,
                 units_progress: Callable[[int], None] | None = None,
                 warm_up: Callable[[], Any] | None = None) -> None:
        self.scheduler, self.workers = scheduler, int(workers)
        self.units_progress, self.warm_up = units_progress, warm_up

    def __call__(self, fn: Callable[[Any], Any], chunks: Sequence[Any],
                 progress: Progress | None) -> list[Any]:
        return run_chunks(chunks, fn, self.scheduler, progress, self.workers,
                          self.units_progress, self.warm_up)
