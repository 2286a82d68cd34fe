"""Running a planned sweep: validate every run, then run the chunks and stream their rows.

Two passes over the plan. The first prepares (and so validates) every run before anything runs,
so that an invalid draw is an error naming its run, and counts their steps for the work limit;
it keeps the prepared runs only up to :data:`KEEP_RUNS` when the rows are streamed (all of them
when the table is returned). The second cuts the plan into chunks of contiguous runs, prepares
the runs not kept, runs the chunks on the executor and turns each finished chunk into rows,
written to the CSV in plan order as they come.

What a streamed sweep holds at once: the draws (8 bytes per run and drawn key), up to
``KEEP_RUNS`` prepared runs (about 1.5 KiB each for the lesson), and the chunks in flight: one
locally, at most :func:`~.executors.dask_window` on Dask, each with its inputs, results and rows.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..design import Design
from ..experiments.runs import METRIC_COLUMNS
from ..experiments.table import RunTable
from ..simulation.codegen import load_kernel
from ..simulation.run import BatchRun, batch_metrics, batch_status
from .executors import (
    MAX_LOCAL_CHUNK,
    ProgressCallback,
    client,
    dask_window,
    default_chunk_size,
    execute_dask,
    execute_local,
)
from .output import Progress, SweepOutput
from .plan import Chunk, PlannedRun, Preparer, SweepPlan, check_size

__all__ = ["KEEP_RUNS", "SweepRun", "chunk_rows", "held_runs", "run_sweep"]

KEEP_RUNS = 16_384
"""Prepared runs the first pass keeps for the second when the rows are streamed (a sweep this
size or smaller prepares each run once; a larger one prepares the rest again, chunk by chunk)."""


def held_runs(chunk_size: int | None) -> int:
    """Planned runs a streamed sweep holds at once, for the memory limit: those kept from the
    first pass and two chunks' worth in flight (more on a large Dask cluster, of small chunks)."""
    return KEEP_RUNS + 2 * (chunk_size or MAX_LOCAL_CHUNK)


@dataclass(frozen=True)
class SweepRun:
    """What :func:`run_sweep` did: the rows (when kept) and the counts of all rows."""

    rows: tuple[dict[str, Any], ...]
    total: int
    ok: int


def chunk_rows(chunk: Chunk, results: Sequence[BatchRun]) -> list[dict[str, Any]]:
    """The table rows of a finished chunk, in plan order."""
    rows: list[dict[str, Any]] = [{} for _ in chunk.runs]
    for part, result in zip(chunk.parts, results, strict=True):
        kernel = load_kernel(part.source)
        for j, member in enumerate(part.members):
            run = chunk.runs[member]
            row: dict[str, Any] = dict(run.labels)
            status = batch_status(run.design, result, j)
            if result.ok(j):
                t_final = run.design.simulation.t_final
                row.update(batch_metrics(kernel, part.batch, result, j, t_final=t_final).to_dict())
            else:
                row.update({c: float("nan") for c in METRIC_COLUMNS})
            row["status"] = status
            rows[member] = row
    return rows


def _validate(
    design: Design, sweep_plan: SweepPlan, start: int, keep: int
) -> tuple[Preparer, list[PlannedRun]]:
    """First pass: every run from ``start`` prepared (raising for the first invalid one), its
    steps counted against the limit; the first ``keep`` runs are returned for the second."""
    preparer = Preparer(design, sweep_plan.labels(0))
    kept: list[PlannedRun] = []
    steps = 0
    for i in range(start, sweep_plan.total):
        run = preparer.run(i, sweep_plan.labels(i))
        steps += run.inputs.n_steps
        if len(kept) < keep:
            kept.append(run)
    remaining = sweep_plan.total - start
    # Runs that rebuild the design (e.g. a grid over simulation.dt) may have other step counts.
    check_size(design, remaining, [steps], held=remaining if keep >= remaining else len(kept))
    return preparer, kept


def _chunks(
    sweep_plan: SweepPlan, preparer: Preparer, kept: list[PlannedRun], start: int, size: int
) -> Iterator[Chunk]:
    for first in range(start, sweep_plan.total, size):
        last = min(first + size, sweep_plan.total)
        runs = [
            kept[i - start] if i - start < len(kept) else preparer.run(i, sweep_plan.labels(i))
            for i in range(first, last)
        ]
        yield Chunk.of(first, runs)


def run_sweep(
    design: Design,
    sweep_plan: SweepPlan,
    columns: tuple[str, ...],
    *,
    threads: int,
    scheduler: str | None,
    chunk_size: int | None,
    timeout: float,
    progress: ProgressCallback | None,
    out: str | Path | None,
    identity: dict[str, Any],
    done: Progress,
    keep_rows: bool,
) -> SweepRun:
    """Validate, then run every run from ``done.rows`` on, streaming rows to ``out``."""
    total = sweep_plan.total
    start = done.rows
    preparer, kept = _validate(design, sweep_plan, start, total if keep_rows else KEEP_RUNS)
    if progress is not None:
        progress(start, total)
    finished = start
    all_rows: list[dict[str, Any]] = []
    ok = done.ok

    def count(chunk: Chunk) -> None:
        nonlocal finished
        finished += len(chunk.runs)
        if progress is not None:
            progress(finished, total)

    cluster = None if scheduler is None else client(scheduler, timeout)
    output = None
    try:
        if cluster is None:
            size = chunk_size or default_chunk_size(total, threads, None)
            results = execute_local(
                _chunks(sweep_plan, preparer, kept, start, size), threads, count
            )
        else:
            nthreads = max(1, sum(cluster.nthreads().values()))
            size = chunk_size or default_chunk_size(total, nthreads, scheduler)
            chunks = _chunks(sweep_plan, preparer, kept, start, size)
            results = execute_dask(cluster, chunks, dask_window(nthreads), count)
        header = RunTable("sweep", columns, ()).to_csv() or ""
        if out is not None:
            output = SweepOutput(out, identity, header.encode(), done if start else None)
        for chunk, result in results:
            rows = chunk_rows(chunk, result)
            good = sum(1 for row in rows if row["status"] == "ok")
            ok += good
            if keep_rows:
                all_rows.extend(rows)
            if output is not None:
                text = RunTable("sweep", columns, tuple(rows)).to_csv() or ""
                output.append(text[len(header) :].encode(), len(rows), good)
        if output is not None:
            output.finish()
            output = None
    finally:
        if output is not None:
            output.close()
        if cluster is not None:
            cluster.close()
    return SweepRun(tuple(all_rows), total, ok)
