"""Parameter sweeps and Monte Carlo: many runs of one scenario, one table row per run.

A sweep varies dotted scenario keys (``adaptation.gamma``, ``plant.parameters.theta1``,
``plant.initial_state``, ``plant.initial_state[0]`` for one entry of a list) over a grid
(``KEY=V1,V2,...``) and/or random draws (``KEY=uniform(a,b)`` or ``KEY=normal(m,s)``). Every
random value is drawn up front from ``numpy.random.default_rng(seed)`` in the calling process,
and each run is an independent computation of the compiled kernel, so the table is identical
whichever executor runs it (local numba threads or a Dask cluster) and however runs are split
into chunks.

Keys that only change numbers the kernel takes as arguments are applied without rebuilding the
design (:func:`~mrac_analysis.simulation.run.edited_inputs`, same validators as a scenario
file); any other key goes through :func:`~mrac_analysis.scenario.design_with`, once per distinct
value. A run that goes non-finite is a row with its status; an invalid key or draw is a
:class:`~mrac_analysis.exceptions.ScenarioError` raised before anything runs.

The package's rooms: :mod:`.grammar` (the text of ``--grid`` and ``--vary``),
:mod:`.distributions`, :mod:`.arguments` (the checks, naming the Python argument or the CLI
flag), :mod:`.plan` (draws and kernel inputs of every run) and :mod:`.executors` (local threads
or Dask).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .._version import __version__
from ..design import Design
from ..experiments.runs import METRIC_COLUMNS
from ..experiments.table import RunTable
from .arguments import CLI_NAMES, PYTHON_NAMES, ArgumentNames, check_arguments
from .distributions import Distribution, Normal, Uniform
from .executors import ProgressCallback, run_chunk
from .grammar import (
    MAX_INT_DIGITS,
    MAX_VALUE_DEPTH,
    parse_distribution,
    parse_grid,
    parse_value,
    parse_vary,
)
from .output import Progress, resumed
from .plan import plan
from .runner import held_runs, run_sweep

__all__ = [
    "CLI_NAMES",
    "MAX_INT_DIGITS",
    "MAX_VALUE_DEPTH",
    "PYTHON_NAMES",
    "ArgumentNames",
    "Distribution",
    "Normal",
    "ProgressCallback",
    "Uniform",
    "check_arguments",
    "parse_distribution",
    "parse_grid",
    "parse_value",
    "parse_vary",
    "run_chunk",
    "sweep",
]


def sweep(
    design: Design,
    *,
    grid: Sequence[tuple[str, Sequence[Any]]] | Mapping[str, Sequence[Any]] = (),
    vary: Sequence[tuple[str, Distribution | str]] | Mapping[str, Distribution | str] = (),
    runs: int | None = None,
    seed: int = 0,
    jobs: int | None = None,
    scheduler: str | None = None,
    chunk_size: int | None = None,
    timeout: float = 5.0,
    progress: ProgressCallback | None = None,
    out: str | Path | None = None,
    resume: bool = False,
    keep_rows: bool = True,
) -> RunTable:
    """Run ``design`` over a grid of key values and/or random draws; one row per run.

    Parameters
    ----------
    design : Design
        The scenario to vary.
    grid : mapping or sequence of (key, values)
        Keys and their values; runs cover the Cartesian product (first key slowest).
    vary : mapping or sequence of (key, distribution)
        Keys drawn at random per run: a :class:`Distribution` or its text (``"uniform(a,b)"``,
        ``"normal(m,s)"``).
    runs : int, optional
        Random draws per grid point (default 100 with ``vary``, 1 without; more than one needs
        ``vary``).
    seed : int
        Seed of ``numpy.random.default_rng``; all draws are made here, before any run.
    jobs : int, optional
        Local numba threads (default: the machine's cores).
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:port``): run the chunks there instead.
    chunk_size : int, optional
        Runs per kernel call / Dask task (default: a few tasks per worker thread). The results
        do not depend on it.
    timeout : float
        Seconds to wait for the scheduler before failing.
    progress : callable, optional
        ``progress(done, total)``: once when the runs are planned and validated (``done = 0``,
        or the runs a resumed sweep had finished), then after each chunk.
    out : path, optional
        Write the table as CSV, each chunk's rows as it finishes, in plan order, to
        ``out.partial``, renamed over ``out`` at the end: a failed or killed sweep leaves an
        earlier ``out`` intact, and ``out.partial`` with its journal ``out.partial.json`` to
        resume from. A device, named pipe or ``/dev/stdout`` is written in place.
    resume : bool
        Continue the sweep an earlier, interrupted call left in ``out.partial``: the finished
        chunks are not run again, the final file is byte-identical to an uninterrupted run's.
        The journal must describe this sweep (scenario, seed, grid, draws; else ScenarioError);
        without a partial file the sweep starts from the beginning. Needs ``keep_rows=False``.
    keep_rows : bool
        Return the rows (default). ``False`` keeps only their counts (``meta["runs"]``,
        ``meta["ok"]``), so that a sweep streamed to ``out`` holds a bounded number of runs
        however many it has.

    Returns
    -------
    RunTable
        Columns: the varied keys, :data:`~mrac_analysis.experiments.METRIC_COLUMNS`, ``status``
        (``"ok"`` or ``"non-finite at t=... (signal)"``; metrics are NaN for such rows); no
        rows with ``keep_rows=False``.

    Raises
    ------
    ScenarioError
        For an unknown key (with a did-you-mean), a malformed distribution, or a value that
        makes the scenario invalid (naming the run and key).
    ConnectionError
        When the scheduler cannot be reached within ``timeout`` seconds (naming its address).
    """
    grid_items = list(grid.items()) if isinstance(grid, Mapping) else list(grid)
    vary_raw = list(vary.items()) if isinstance(vary, Mapping) else list(vary)
    vary_items = [
        (key, parse_distribution(d, where=f"vary {key}") if isinstance(d, str) else d)
        for key, d in vary_raw
    ]
    runs, threads = check_arguments(
        grid_items,
        vary_items,
        runs=runs,
        seed=seed,
        jobs=jobs,
        scheduler=scheduler,
        chunk_size=chunk_size,
        timeout=timeout,
        out=out,
        resume=resume,
        keep_rows=keep_rows,
    )
    keys = [key for key, _ in grid_items] + [key for key, _ in vary_items]
    columns = (*keys, *METRIC_COLUMNS, "status")
    held = None if keep_rows else held_runs(chunk_size)
    sweep_plan = plan(design, grid_items, vary_items, runs, seed, held=held)
    meta: dict[str, Any] = {
        "scenario": design.name,
        "scenario_hash": design.scenario_hash,
        "seed": seed,
        "runs_per_point": runs,
        "grid": {key: list(values) for key, values in grid_items},
        "vary": {key: str(dist) for key, dist in vary_items},
    }
    identity = {
        **meta,
        "runs": sweep_plan.total,
        "columns": list(columns),
        "version": __version__,
    }
    done = resumed(out, identity) if resume and out is not None else Progress()
    result = run_sweep(
        design,
        sweep_plan,
        columns,
        threads=threads,
        scheduler=scheduler,
        chunk_size=chunk_size,
        timeout=timeout,
        progress=progress,
        out=out,
        identity=identity,
        done=done,
        keep_rows=keep_rows,
    )
    meta.update(runs=result.total, ok=result.ok)
    return RunTable(name="sweep", columns=columns, rows=result.rows, meta=meta)
