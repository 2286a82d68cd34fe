"""The checks of a sweep's arguments, each error naming the argument as the caller wrote it.

:func:`~mrac_analysis.sweep.sweep` names its Python arguments (``runs: ...``, ``vary``); the
``sweep`` command calls :func:`check_arguments` with :data:`CLI_NAMES` first, so its errors name
the flags (``--runs: ...``, ``--vary``).
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..exceptions import ScenarioError
from ..io import check_output_file
from ..scenario_tables import MAX_SEED
from ..validation import quote
from .distributions import Distribution

__all__ = ["CLI_NAMES", "PYTHON_NAMES", "ArgumentNames", "check_arguments", "is_scheduler_file"]

_ADDRESS = re.compile(r"[a-z][a-z0-9+.-]*://[!-~]+")  # printable ASCII, no spaces


def is_scheduler_file(scheduler: str) -> bool:
    """Whether ``scheduler`` names a Dask scheduler file (the JSON that ``dask scheduler
    --scheduler-file PATH`` writes on a cluster) rather than an address."""
    return scheduler.endswith(".json") and os.path.isfile(scheduler)


@dataclass(frozen=True)
class ArgumentNames:
    """How a caller spells a sweep's arguments: as flags (``--chunk-size``) or as Python keyword
    arguments (``chunk_size``), and how it writes a grid and a draw."""

    flags: bool
    grid_example: str
    vary_example: str

    def __call__(self, argument: str) -> str:
        """The name of ``argument`` (a keyword of :func:`~mrac_analysis.sweep.sweep`)."""
        return "--" + argument.replace("_", "-") if self.flags else argument


PYTHON_NAMES = ArgumentNames(
    flags=False,
    grid_example="grid={KEY: [V1, V2, ...]}",
    vary_example="vary={KEY: 'uniform(a,b)'}",
)
"""The names of :func:`~mrac_analysis.sweep.sweep`'s keyword arguments."""

CLI_NAMES = ArgumentNames(
    flags=True, grid_example="--grid KEY=V1,V2,...", vary_example="--vary KEY=..."
)
"""The flags of ``mrac-analysis sweep``."""


def check_arguments(
    grid: Sequence[tuple[str, Sequence[Any]]],
    vary: Sequence[tuple[str, Distribution]],
    *,
    runs: int | None,
    seed: Any,
    jobs: int | None,
    scheduler: str | None,
    chunk_size: int | None,
    timeout: Any,
    out: str | Path | None = None,
    resume: bool = False,
    keep_rows: bool = False,
    names: ArgumentNames = PYTHON_NAMES,
) -> tuple[int, int]:
    """Check a sweep's arguments before anything is planned; ``(runs, threads)`` with defaults.

    ``runs`` defaults to 100 with draws, 1 without; ``threads`` to the machine's cores.

    Raises
    ------
    ScenarioError
        Naming the argument as ``names`` spells it, what was expected and what was received.
    """
    for key, values in grid:
        if isinstance(values, (str, bytes)) or len(values) == 0:
            raise ScenarioError(f"{names('grid')} {key}: expected a non-empty list of values")
    if not grid and not vary:
        raise ScenarioError(
            f"sweep: nothing to vary; give {names.grid_example} or {names.vary_example}"
        )
    if runs is None:
        runs = 100 if vary else 1
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ScenarioError(f"{names('runs')}: expected a whole number >= 1, got {runs!r}")
    if runs > 1 and not vary:
        raise ScenarioError(
            f"{names('runs')}: repeats random draws; without {names('vary')} every run is the same"
        )
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise ScenarioError(
            f"{names('seed')}: expected a whole number from 0 to 2**64 - 1, got {quote(seed)}"
        )
    if scheduler is not None and not (
        _ADDRESS.fullmatch(scheduler) or is_scheduler_file(scheduler)
    ):
        raise ScenarioError(
            f"{names('scheduler')}: {quote(scheduler)} is not a scheduler address such as "
            "tcp://host:8786"
        )
    threads = jobs if jobs is not None else (os.cpu_count() or 1)
    if threads < 1:
        raise ScenarioError(f"{names('jobs')}: expected a whole number >= 1, got {jobs!r}")
    if chunk_size is not None and chunk_size < 1:
        raise ScenarioError(
            f"{names('chunk_size')}: expected a whole number >= 1, got {chunk_size!r}"
        )
    if (
        isinstance(timeout, bool)
        or not isinstance(timeout, (int, float))
        or not (math.isfinite(timeout) and timeout > 0)
    ):
        raise ScenarioError(
            f"{names('timeout')}: expected a finite number of seconds > 0, got {timeout!r}"
        )
    if out is not None:
        check_output_file(out)
    if resume and out is None:
        raise ScenarioError(
            f"{names('resume')}: continues the sweep written to {names('out')}; give the file"
        )
    if resume and keep_rows:
        raise ScenarioError(
            f"{names('resume')}: the finished rows are in the file, not in memory; "
            "pass keep_rows=False"
        )
    seen: set[str] = set()
    for key in [key for key, _ in grid] + [key for key, _ in vary]:
        if key in seen:
            raise ScenarioError(
                f"{key}: varied twice (give each key once, in {names('grid')} or {names('vary')})"
            )
        seen.add(key)
    return runs, threads
