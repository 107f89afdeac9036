"""Running batches of closed loops ("chunks") here or through a mapper, with progress.

Used by the certificate (:mod:`.certify`) and the design map (:mod:`.design_map`): both
cut their runs into picklable chunks and simulate each with ``fn(chunk, progress)``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, TypeVar

__all__ = ["Mapper", "run_chunked"]

C = TypeVar("C")
Progress = Callable[[int, int], None]
#: ``mapper(fn, chunks, progress) -> [fn(chunk) for chunk in chunks]`` in chunk order,
#: wherever it runs them (a process pool, a Dask cluster: ``distributed.ChunkMapper``).
Mapper = Callable[[Callable[[Any], Any], list[Any], Progress | None], list[Any]]


def run_chunked(fn: Callable[..., Any], chunks: Sequence[C], sizes: Sequence[int],
                n_samples: int, mapper: Mapper | None = None,
                progress: Progress | None = None) -> list[Any]:
    """``[fn(chunk, progress) for chunk in chunks]``, here or through ``mapper``.

    Here, ``progress(done, total)`` counts simulated run-samples (``sizes[k]`` runs of
    ``n_samples`` samples in chunk k) and ends at (total, total); with a mapper it counts
    chunks, as the mapper reports them.
    """
    if mapper is not None:
        return mapper(fn, list(chunks), progress)
    total = sum(sizes) * n_samples
    results = []
    done0 = 0
    for ch, n in zip(chunks, sizes, strict=True):
        def chunk_progress(done: int, tot: int, done0: int = done0, n: int = n) -> None:
            if progress is not None:
                progress(done0 + round(done / max(tot, 1) * n * n_samples), total)

        results.append(fn(ch, chunk_progress))
        done0 += n * n_samples
    if progress is not None:
        progress(total, total)
    return results
