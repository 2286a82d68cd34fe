"""Running a planned sweep's chunks: on local numba threads or as tasks of a Dask cluster.

Both give the same numbers: each run is an independent computation of the compiled kernel.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

from .._optional import optional_import
from ..simulation.codegen import KernelSource, load_kernel
from ..simulation.run import BatchInputs, BatchRun, run_batch
from .plan import Chunk

__all__ = [
    "ProgressCallback",
    "client",
    "default_chunk_size",
    "execute_dask",
    "execute_local",
    "run_chunk",
]

ProgressCallback = Callable[[int, int], None]
"""Called as ``progress(runs_done, runs_total)`` once runs are planned and after each chunk."""

# Default Dask chunking: about this many tasks per worker thread, at most this many runs each.
_TASKS_PER_THREAD = 4
_MAX_CHUNK = 250


def run_chunk(source: KernelSource, batch: BatchInputs, threads: int | None = None) -> BatchRun:
    """Run one chunk of a sweep (the task a Dask worker executes).

    ``threads=None`` runs on the calling thread (``kernel.run_many``); a number uses numba's
    ``prange`` over that many threads. Both give the same numbers.
    """
    kernel = load_kernel(source)
    if threads is None:
        return run_batch(kernel, batch, parallel=False)
    return run_batch(kernel, batch, threads=threads)


def execute_local(
    chunks: Sequence[Chunk], jobs: int, total: int, progress: ProgressCallback | None
) -> list[BatchRun]:
    results = []
    done = 0
    for chunk in chunks:
        results.append(run_chunk(chunk.source, chunk.batch, threads=jobs))
        done += len(chunk.rows)
        if progress is not None:
            progress(done, total)
    return results


def client(address: str, timeout: float) -> Any:
    distributed = optional_import(
        "distributed", feature="--scheduler", package="'mrac-analysis[distributed]'"
    )
    try:
        return distributed.Client(address, timeout=f"{timeout}s", set_as_default=False)
    except Exception as exc:
        raise ConnectionError(
            f"cannot reach the Dask scheduler at {address} within {timeout:g} s: {exc}"
        ) from exc


def execute_dask(
    client: Any, chunks: Sequence[Chunk], total: int, progress: ProgressCallback | None
) -> list[BatchRun]:
    from distributed import as_completed

    futures = [
        client.submit(run_chunk, chunk.source, chunk.batch, None, pure=False) for chunk in chunks
    ]
    index = {future.key: i for i, future in enumerate(futures)}
    results: list[BatchRun | None] = [None] * len(chunks)
    done = 0
    for future in as_completed(futures, loop=client.loop):
        i = index[future.key]
        results[i] = future.result()
        done += len(chunks[i].rows)
        if progress is not None:
            progress(done, total)
    return [result for result in results if result is not None]


def default_chunk_size(total: int, threads: int, scheduler: str | None) -> int:
    if scheduler is None:
        # Large chunks keep every numba thread busy; a few chunks still move the progress bar.
        return max(1, min(total, max(64 * threads, math.ceil(total / 10))))
    return max(1, min(_MAX_CHUNK, math.ceil(total / (_TASKS_PER_THREAD * threads))))
