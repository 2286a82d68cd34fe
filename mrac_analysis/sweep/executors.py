"""Running a planned sweep's chunks: on local numba threads or as tasks of a Dask cluster.

Both give the same numbers (each run is an independent computation of the compiled kernel) and
both hand the chunks back in plan order, holding a bounded number at once: the local executor
one chunk, the Dask executor at most ``window`` chunks submitted and not yet handed back
(results that finish out of order wait in that window). A task whose worker dies is run again
by Dask's scheduler (up to its ``distributed.scheduler.allowed-failures``); its chunk is handed
back once, whatever ran twice.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

from .._optional import optional_import
from ..simulation.codegen import KernelSource, load_kernel
from ..simulation.run import BatchInputs, BatchRun, run_batch
from .arguments import is_scheduler_file
from .plan import Chunk

__all__ = [
    "ProgressCallback",
    "client",
    "dask_window",
    "default_chunk_size",
    "execute_dask",
    "execute_local",
    "run_chunk",
    "run_parts",
]

ProgressCallback = Callable[[int, int], None]
"""Called as ``progress(runs_done, runs_total)`` once runs are planned and after each chunk."""

# Default Dask chunking: about this many tasks per worker thread, at most this many runs each.
_TASKS_PER_THREAD = 4
_MAX_CHUNK = 250
MAX_LOCAL_CHUNK = 8192
"""Largest default local chunk: enough runs to keep every numba thread busy, few enough that a
chunk's inputs and rows (about 3 KiB a run for the lesson) stay in tens of megabytes."""

Finished = Callable[[Chunk], None]
"""Called with each chunk as its runs finish (in completion order), before it is handed back."""


def run_chunk(source: KernelSource, batch: BatchInputs, threads: int | None = None) -> BatchRun:
    """Run one batch of runs that share a kernel.

    ``threads=None`` runs on the calling thread (``kernel.run_many``); a number uses numba's
    ``prange`` over that many threads. Both give the same numbers.
    """
    kernel = load_kernel(source)
    if threads is None:
        return run_batch(kernel, batch, parallel=False)
    return run_batch(kernel, batch, threads=threads)


def run_parts(
    parts: Sequence[tuple[KernelSource, BatchInputs]], threads: int | None = None
) -> list[BatchRun]:
    """Run every batch of a chunk (the task a Dask worker executes): one result per part."""
    return [run_chunk(source, batch, threads) for source, batch in parts]


def _parts(chunk: Chunk) -> list[tuple[KernelSource, BatchInputs]]:
    return [(part.source, part.batch) for part in chunk.parts]


def execute_local(
    chunks: Iterable[Chunk], jobs: int, finished: Finished
) -> Iterator[tuple[Chunk, list[BatchRun]]]:
    """Run the chunks one after the other on ``jobs`` numba threads."""
    for chunk in chunks:
        results = run_parts(_parts(chunk), threads=jobs)
        finished(chunk)
        yield chunk, results


def client(address: str, timeout: float) -> Any:
    distributed = optional_import(
        "distributed", feature="--scheduler", package="'mrac-analysis[distributed]'"
    )
    where = {"scheduler_file": address} if is_scheduler_file(address) else {"address": address}
    try:
        return distributed.Client(**where, timeout=f"{timeout}s", set_as_default=False)
    except Exception as exc:
        raise ConnectionError(
            f"cannot reach the Dask scheduler at {address} within {timeout:g} s: {exc}"
        ) from exc


def dask_window(threads: int) -> int:
    """Chunks a Dask sweep keeps submitted at once: two per worker thread and two more, so that
    every thread has its next task while the client prepares and writes."""
    return 2 * threads + 2


def execute_dask(
    client: Any, chunks: Iterable[Chunk], window: int, finished: Finished
) -> Iterator[tuple[Chunk, list[BatchRun]]]:
    """Submit the chunks as tasks, at most ``window`` at once, and hand them back in order."""
    from distributed import as_completed

    source = iter(chunks)
    pending = as_completed(loop=client.loop)
    submitted: deque[Chunk] = deque()  # in plan order, not yet handed back
    by_key: dict[str, Chunk] = {}
    done: dict[int, list[BatchRun]] = {}
    exhausted = False
    while True:
        while not exhausted and len(submitted) < window:
            chunk = next(source, None)
            if chunk is None:
                exhausted = True
                break
            future = client.submit(run_parts, _parts(chunk), None, pure=False)
            by_key[future.key] = chunk
            submitted.append(chunk)
            pending.add(future)
        if not submitted:
            return
        while submitted[0].start not in done:
            future = next(pending)
            chunk = by_key.pop(future.key)
            done[chunk.start] = future.result()
            finished(chunk)
        chunk = submitted.popleft()
        yield chunk, done.pop(chunk.start)


def default_chunk_size(total: int, threads: int, scheduler: str | None) -> int:
    if scheduler is None:
        # Large chunks keep every numba thread busy; a few chunks still move the progress bar.
        return max(1, min(total, MAX_LOCAL_CHUNK, max(64 * threads, math.ceil(total / 10))))
    return max(1, min(_MAX_CHUNK, math.ceil(total / (_TASKS_PER_THREAD * threads))))
