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
"""

from __future__ import annotations

import copy
import itertools
import math
import os
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._optional import optional_import
from ._typing import Float1D
from .design import Design
from .exceptions import ScenarioError
from .experiments.runs import METRIC_COLUMNS
from .experiments.table import RunTable
from .io import check_output_file
from .laws import LAWS
from .limits import check_sweep, sweep_run_bytes
from .scenario import MAX_SEED, design_with
from .schema import lookup
from .simulation.codegen import KernelSource, load_kernel
from .simulation.run import (
    BatchInputs,
    BatchRun,
    KernelInputs,
    batch_metrics,
    batch_status,
    edited_inputs,
    kernel_inputs,
    kernel_source_for,
    run_batch,
)
from .validation import printable, quote

__all__ = [
    "Distribution",
    "Normal",
    "Uniform",
    "parse_grid",
    "parse_value",
    "parse_vary",
    "run_chunk",
    "sweep",
]

ProgressCallback = Callable[[int, int], None]
"""Called as ``progress(runs_done, runs_total)`` once runs are planned and after each chunk."""

_KEY = re.compile(r"[A-Za-z_][\w-]*(\.[A-Za-z_][\w-]*)*(\[\d+\])?")
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")
_INTEGER = re.compile(r"[+-]?\d+")
_DISTRIBUTION = re.compile(r"\s*([a-z]+)\s*\((.*)\)\s*")
_ADDRESS = re.compile(r"[a-z][a-z0-9+.-]*://[!-~]+")  # printable ASCII, no spaces
MAX_VALUE_DEPTH = 8
"""Deepest nesting of lists in a ``--grid`` value (a matrix needs two levels)."""
MAX_INT_DIGITS = 30
"""Most digits of an integer in a ``--grid`` value (Python refuses to convert > 4300)."""
# Default Dask chunking: about this many tasks per worker thread, at most this many runs each.
_TASKS_PER_THREAD = 4
_MAX_CHUNK = 250


@dataclass(frozen=True)
class Distribution:
    """A distribution of one varied key; subclasses draw with :meth:`sample`."""

    def sample(self, rng: np.random.Generator, size: int) -> Float1D:
        """``size`` independent draws."""
        raise NotImplementedError


@dataclass(frozen=True)
class Uniform(Distribution):
    """Uniform on ``[low, high)``."""

    low: float
    high: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.low < self.high):
            raise ScenarioError(
                f"uniform({self.low!r}, {self.high!r}): needs finite bounds with low < high"
            )

    def sample(self, rng: np.random.Generator, size: int) -> Float1D:
        return rng.uniform(self.low, self.high, size)

    def __str__(self) -> str:
        return f"uniform({self.low!r}, {self.high!r})"


@dataclass(frozen=True)
class Normal(Distribution):
    """Normal with ``mean`` and standard deviation ``std > 0``."""

    mean: float
    std: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mean) and math.isfinite(self.std) and self.std > 0):
            raise ScenarioError(
                f"normal({self.mean!r}, {self.std!r}): needs a finite mean and a standard "
                "deviation > 0"
            )

    def sample(self, rng: np.random.Generator, size: int) -> Float1D:
        return rng.normal(self.mean, self.std, size)

    def __str__(self) -> str:
        return f"normal({self.mean!r}, {self.std!r})"


_DISTRIBUTIONS: dict[str, type[Distribution]] = {"uniform": Uniform, "normal": Normal}


def _split_top_level(text: str, where: str) -> list[str]:
    """Split on commas outside brackets, parentheses and quotes."""
    parts: list[str] = []
    depth = 0
    quote = ""
    start = 0
    for i, char in enumerate(text):
        if quote:
            if char == quote:
                quote = ""
        elif char in "\"'":
            quote = char
        elif char in "[(":
            depth += 1
        elif char in "])":
            depth -= 1
            if depth < 0:
                raise ScenarioError(f"{where}: unbalanced {char!r} at column {i + 1}")
        elif char == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    if quote or depth:
        raise ScenarioError(f"{where}: unclosed {'quote' if quote else 'bracket'}")
    parts.append(text[start:])
    return parts


def parse_value(text: str, *, where: str = "value") -> Any:
    """One grid value: a number, ``true``/``false``, a ``[list, ...]``, or a string.

    Strings may be quoted (``"0.5*sin(t)"``); unquoted text that is not a number is a string
    too (``gradient``). Lists nest at most :data:`MAX_VALUE_DEPTH` deep. Nothing is evaluated.
    """
    return _parse_value(text, where, depth=0)


def _parse_value(text: str, where: str, *, depth: int) -> Any:
    token = text.strip()
    if not token:
        raise ScenarioError(f"{where}: empty value")
    if token.startswith("["):
        if depth >= MAX_VALUE_DEPTH:
            raise ScenarioError(
                f"{where}: lists nest more than {MAX_VALUE_DEPTH} deep; scenario values are "
                "numbers, lists of numbers or matrices such as [[8,0],[0,8]]"
            )
        if not token.endswith("]"):
            raise ScenarioError(f"{where}: list {quote(token)} does not end with ']'")
        inner = token[1:-1].strip()
        if not inner:
            return []
        return [
            _parse_value(item, where, depth=depth + 1) for item in _split_top_level(inner, where)
        ]
    if token in ("true", "false"):
        return token == "true"
    if _INTEGER.fullmatch(token):
        if len(token.lstrip("+-")) > MAX_INT_DIGITS:
            raise ScenarioError(
                f"{where}: the integer {quote(token)} has more than {MAX_INT_DIGITS} digits; "
                "write large numbers as floats such as 1.5e20"
            )
        return int(token)
    if _NUMBER.fullmatch(token):
        return float(token)
    if len(token) >= 2 and token[0] == token[-1] and token[0] in "\"'":
        return token[1:-1]
    return token


def _split_assignment(text: str, option: str) -> tuple[str, str]:
    key, equals, rest = text.partition("=")
    key = key.strip()
    if not equals or not rest.strip():
        raise ScenarioError(f"{option} {quote(text)}: expected KEY=VALUES")
    if not _KEY.fullmatch(key):
        raise ScenarioError(
            f"{option} {quote(text)}: {quote(key)} is not a dotted scenario key such as "
            "adaptation.gamma"
        )
    return key, rest


def parse_grid(text: str) -> tuple[str, list[Any]]:
    """``"KEY=V1,V2,..."`` → ``(KEY, [V1, V2, ...])`` (values by :func:`parse_value`)."""
    key, rest = _split_assignment(text, "--grid")
    where = f"--grid {key}"
    values = [parse_value(item, where=where) for item in _split_top_level(rest, where)]
    return key, values


def _number(text: str, where: str) -> float:
    token = text.strip()
    if not _NUMBER.fullmatch(token):
        raise ScenarioError(f"{where}: {quote(token)} is not a number")
    return float(token)


def parse_distribution(text: str, *, where: str = "distribution") -> Distribution:
    """``"uniform(a,b)"`` or ``"normal(m,s)"`` → a :class:`Distribution`."""
    match = _DISTRIBUTION.fullmatch(text)
    if match is None or match.group(1) not in _DISTRIBUTIONS:
        raise ScenarioError(
            f"{where}: {quote(text.strip())} is not a distribution; use uniform(a,b) or normal(m,s)"
        )
    name, inner = match.groups()
    args = [_number(item, where) for item in _split_top_level(inner, where)]
    if len(args) != 2:
        raise ScenarioError(f"{where}: {name}() takes 2 numbers, got {len(args)}")
    try:
        return _DISTRIBUTIONS[name](*args)
    except ScenarioError as exc:
        raise ScenarioError(f"{where}: {exc}") from None


def parse_vary(text: str) -> tuple[str, Distribution]:
    """``"KEY=uniform(a,b)"`` or ``"KEY=normal(m,s)"`` → ``(KEY, distribution)``."""
    key, rest = _split_assignment(text, "--vary")
    return key, parse_distribution(rest, where=f"--vary {key}")


def _base_key(key: str) -> tuple[str, int | None]:
    if key.endswith("]"):
        head, _, index = key[:-1].partition("[")
        return head, int(index)
    return key, None


def _resolve(document: Mapping[str, Any], values: Mapping[str, Any]) -> dict[str, Any]:
    """Turn ``KEY[i]`` entries into whole-list values of ``KEY`` (other entries pass through)."""
    changes: dict[str, Any] = {}
    for key, value in values.items():
        base, index = _base_key(key)
        if index is None:
            changes[base] = value
            continue
        current = changes.get(base, lookup(document, base))
        if not isinstance(current, list):
            raise ScenarioError(f"{key}: {base} is not a list in the scenario; cannot index it")
        if index >= len(current):
            raise ScenarioError(f"{key}: {base} has {len(current)} entries")
        updated = copy.deepcopy(current)
        updated[index] = value
        changes[base] = updated
    return changes


def _check_keys(keys: Sequence[str]) -> None:
    """Each key once. (Unknown keys fail in :func:`_prepare` with the scenario's did-you-mean,
    naming the first run that uses them.)"""
    seen: set[str] = set()
    for key in keys:
        if key in seen:
            raise ScenarioError(f"{key}: varied twice (give each key once, in --grid or --vary)")
        seen.add(key)


@dataclass
class _Run:
    """One planned run: its labels (the varied values) and kernel inputs."""

    labels: dict[str, Any]
    source: KernelSource
    design: Design
    inputs: KernelInputs


def _plan(
    design: Design,
    grid: Sequence[tuple[str, Sequence[Any]]],
    vary: Sequence[tuple[str, Distribution]],
    runs: int,
    seed: int,
) -> list[dict[str, Any]]:
    """The labels of every run, after checking the sweep's size against the design's limits.

    The size is checked before anything is drawn or built (``--runs 1e9`` allocates nothing):
    the number of runs times the design's steps, and the memory the planned runs keep.
    """
    total = math.prod(len(values) for _, values in grid) * runs
    plant = design.plant
    check_sweep(
        total,
        design.simulation.n_steps,
        design.simulation.limits,
        run_memory=sweep_run_bytes(plant.n_states, plant.n_parameters),
    )
    points = list(itertools.product(*(values for _, values in grid))) or [()]
    rng = np.random.default_rng(seed)
    draws = {key: dist.sample(rng, total) for key, dist in vary}
    labels = []
    for g, point in enumerate(points):
        for j in range(runs):
            row: dict[str, Any] = {key: value for (key, _), value in zip(grid, point, strict=True)}
            for key, _ in vary:
                row[key] = float(draws[key][g * runs + j])
            labels.append(row)
    return labels


def _describe_labels(labels: Mapping[str, Any]) -> str:
    return ", ".join(f"{printable(k, limit=80)} = {quote(v)}" for k, v in labels.items())


def _prepare(design: Design, labels: list[dict[str, Any]]) -> list[_Run]:
    """Kernel inputs of every run, validated before anything runs.

    Keys the kernel takes as arguments (and law options) are edits of the inputs; the other,
    structural keys rebuild the design once per distinct combination of their values.
    """
    base_inputs = kernel_inputs(design)
    keys = list(labels[0]) if labels else []
    edits = {key for key in keys if _is_edit(design, key, labels[0], base_inputs)}
    rebuilt: dict[str, tuple[Design, KernelInputs]] = {}
    planned = []
    for i, row in enumerate(labels):
        try:
            structural = {k: v for k, v in row.items() if k not in edits}
            edit = _resolve(design.document, {k: v for k, v in row.items() if k in edits})
            run_design, base = design, base_inputs
            if structural:
                token = repr(sorted(structural.items()))
                if token not in rebuilt:
                    built = design_with(design, _resolve(design.document, row))
                    rebuilt[token] = (built, kernel_inputs(built))
                run_design, base = rebuilt[token]
            inputs = edited_inputs(run_design, edit, base) if edit else base
            if inputs is None:
                run_design = design_with(design, _resolve(design.document, row))
                inputs = kernel_inputs(run_design)
        except ScenarioError as exc:
            raise ScenarioError(f"run {i} ({_describe_labels(row)}): {exc}") from None
        planned.append(_Run(row, kernel_source_for(run_design), run_design, inputs))
    return planned


def _is_edit(design: Design, key: str, row: Mapping[str, Any], base: KernelInputs) -> bool:
    """Whether ``key`` edits kernel inputs (see ``edited_inputs``) rather than the structure.

    Law options count as edits even when the scenario's own law lacks them: a sweep that also
    varies ``adaptation.law`` rebuilds with the law and then edits its options run by run.
    """
    base_key, _ = _base_key(key)
    table, _, leaf = base_key.partition(".")
    if table == "adaptation" and leaf in {o for cls in LAWS.values() for o in cls.options}:
        return True
    current = lookup(design.document, base_key)
    probe = _resolve(design.document, {key: row[key]} if current is None else {base_key: current})
    try:
        return edited_inputs(design, probe, base) is not None
    except ScenarioError:
        return True  # an edit with a bad first value: reported, naming its run, by _prepare


@dataclass(frozen=True)
class _Chunk:
    source: KernelSource
    batch: BatchInputs
    rows: tuple[int, ...]


def _chunks(planned: Sequence[_Run], chunk_size: int) -> list[_Chunk]:
    groups: dict[tuple[Any, ...], list[int]] = {}
    noise_keys: dict[int, bytes] = {}
    for i, run in enumerate(planned):
        noise = run.inputs.noise
        if run.inputs.has_noise and id(noise) not in noise_keys:
            noise_keys[id(noise)] = noise.tobytes()
        key = (
            run.source.digest,
            BatchInputs.group_key(run.inputs),
            noise_keys.get(id(noise), b"") if run.inputs.has_noise else b"",
        )
        groups.setdefault(key, []).append(i)
    chunks = []
    for members in groups.values():
        batch = BatchInputs.stack([planned[i].inputs for i in members])
        source = planned[members[0]].source
        for start in range(0, len(members), chunk_size):
            stop = min(start + chunk_size, len(members))
            chunks.append(_Chunk(source, batch.rows(start, stop), tuple(members[start:stop])))
    return chunks


def run_chunk(source: KernelSource, batch: BatchInputs, threads: int | None = None) -> BatchRun:
    """Run one chunk of a sweep (the task a Dask worker executes).

    ``threads=None`` runs on the calling thread (``kernel.run_many``); a number uses numba's
    ``prange`` over that many threads. Both give the same numbers.
    """
    kernel = load_kernel(source)
    if threads is None:
        return run_batch(kernel, batch, parallel=False)
    return run_batch(kernel, batch, threads=threads)


def _execute_local(
    chunks: Sequence[_Chunk], jobs: int, total: int, progress: ProgressCallback | None
) -> list[BatchRun]:
    results = []
    done = 0
    for chunk in chunks:
        results.append(run_chunk(chunk.source, chunk.batch, threads=jobs))
        done += len(chunk.rows)
        if progress is not None:
            progress(done, total)
    return results


def _client(address: str, timeout: float) -> Any:
    distributed = optional_import(
        "distributed", feature="--scheduler", package="'mrac-analysis[distributed]'"
    )
    try:
        return distributed.Client(address, timeout=f"{timeout}s", set_as_default=False)
    except Exception as exc:
        raise ConnectionError(
            f"cannot reach the Dask scheduler at {address} within {timeout:g} s: {exc}"
        ) from exc


def _execute_dask(
    client: Any, chunks: Sequence[_Chunk], total: int, progress: ProgressCallback | None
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


def _default_chunk_size(total: int, threads: int, scheduler: str | None) -> int:
    if scheduler is None:
        # Large chunks keep every numba thread busy; a few chunks still move the progress bar.
        return max(1, min(total, max(64 * threads, math.ceil(total / 10))))
    return max(1, min(_MAX_CHUNK, math.ceil(total / (_TASKS_PER_THREAD * threads))))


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
        ``progress(done, total)``: once with ``done = 0`` when the runs are planned, then after
        each chunk.
    out : path, optional
        Write the table as CSV (atomically: an interrupted sweep leaves no partial file).

    Returns
    -------
    RunTable
        Columns: the varied keys, :data:`~mrac_analysis.experiments.METRIC_COLUMNS`, ``status``
        (``"ok"`` or ``"non-finite at t=... (signal)"``; metrics are NaN for such rows).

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
    for key, values in grid_items:
        if isinstance(values, (str, bytes)) or len(values) == 0:
            raise ScenarioError(f"grid {key}: expected a non-empty list of values")
    if not grid_items and not vary_items:
        raise ScenarioError("sweep: nothing to vary; give --grid KEY=V1,V2,... or --vary KEY=...")
    if runs is None:
        runs = 100 if vary_items else 1
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ScenarioError(f"--runs: expected a whole number >= 1, got {runs!r}")
    if runs > 1 and not vary_items:
        raise ScenarioError("--runs: repeats random draws; without --vary every run is the same")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise ScenarioError(
            f"--seed: expected a whole number from 0 to 2**64 - 1, got {quote(seed)}"
        )
    if scheduler is not None and not _ADDRESS.fullmatch(scheduler):
        raise ScenarioError(
            f"--scheduler: {quote(scheduler)} is not a scheduler address such as tcp://host:8786"
        )
    threads = jobs if jobs is not None else (os.cpu_count() or 1)
    if threads < 1:
        raise ScenarioError(f"--jobs: expected a whole number >= 1, got {jobs!r}")
    if chunk_size is not None and chunk_size < 1:
        raise ScenarioError(f"--chunk-size: expected a whole number >= 1, got {chunk_size!r}")
    if (
        isinstance(timeout, bool)
        or not isinstance(timeout, (int, float))
        or not (math.isfinite(timeout) and timeout > 0)
    ):
        raise ScenarioError(f"--timeout: expected a finite number of seconds > 0, got {timeout!r}")
    if out is not None:
        check_output_file(out)

    keys = [key for key, _ in grid_items] + [key for key, _ in vary_items]
    _check_keys(keys)
    labels = _plan(design, grid_items, vary_items, runs, seed)
    planned = _prepare(design, labels)
    total = len(planned)
    # Runs that rebuild the design (e.g. a grid over simulation.dt) may have other step counts.
    check_sweep(total, [run.inputs.n_steps for run in planned], design.simulation.limits)
    if progress is not None:
        progress(0, total)
    if scheduler is not None:
        client = _client(scheduler, timeout)
        try:
            nthreads = max(1, sum(client.nthreads().values()))
            chunks = _chunks(planned, chunk_size or _default_chunk_size(total, nthreads, scheduler))
            results = _execute_dask(client, chunks, total, progress)
        finally:
            client.close()
    else:
        chunks = _chunks(planned, chunk_size or _default_chunk_size(total, threads, None))
        results = _execute_local(chunks, threads, total, progress)

    rows: list[dict[str, Any] | None] = [None] * total
    for chunk, result in zip(chunks, results, strict=True):
        kernel = load_kernel(chunk.source)
        for j, i in enumerate(chunk.rows):
            run = planned[i]
            row: dict[str, Any] = dict(run.labels)
            status = batch_status(run.design, result, j)
            if result.ok(j):
                t_final = run.design.simulation.t_final
                row.update(batch_metrics(kernel, chunk.batch, result, j, t_final=t_final).to_dict())
            else:
                row.update({c: float("nan") for c in METRIC_COLUMNS})
            row["status"] = status
            rows[i] = row
    table = RunTable(
        name="sweep",
        columns=(*keys, *METRIC_COLUMNS, "status"),
        rows=tuple(row for row in rows if row is not None),
        meta={
            "scenario": design.name,
            "scenario_hash": design.scenario_hash,
            "seed": seed,
            "runs_per_point": runs,
            "grid": {key: list(values) for key, values in grid_items},
            "vary": {key: str(dist) for key, dist in vary_items},
        },
    )
    if out is not None:
        table.to_csv(out)
    return table
