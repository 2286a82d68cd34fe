"""Planning a sweep: the labels of every run, drawn up front, and their validated kernel inputs,
prepared chunk by chunk so that a sweep of a million runs never holds them all.

A :class:`SweepPlan` is the grid and the draws (8 bytes per run and drawn key); the labels of
run ``i`` are computed from it on demand. A :class:`Preparer` turns labels into kernel inputs:
keys that only change numbers the kernel takes as arguments are edits of the kernel inputs
(:func:`~mrac_analysis.simulation.run.edited_inputs`); any other key rebuilds the design with
:func:`~mrac_analysis.scenario.design_with`, once per distinct value. A :class:`Chunk` is a
contiguous range of runs in plan order, split into one :class:`Part` per kernel batch.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..design import Design
from ..exceptions import ScenarioError
from ..laws import LAWS
from ..limits import check_sweep, sweep_run_bytes
from ..scenario import design_with
from ..schema import expand_indexed, indexed_key, law_options, lookup
from ..simulation.codegen import KernelSource
from ..simulation.run import (
    BatchInputs,
    KernelInputs,
    edited_inputs,
    kernel_inputs,
    kernel_source_for,
)
from ..validation import printable, quote
from .distributions import Distribution

__all__ = ["Chunk", "Part", "PlannedRun", "Preparer", "SweepPlan", "plan", "prepare"]


@dataclass
class PlannedRun:
    """One planned run: its labels (the varied values) and kernel inputs."""

    labels: dict[str, Any]
    source: KernelSource
    design: Design
    inputs: KernelInputs


@dataclass(frozen=True)
class SweepPlan:
    """Every run of a sweep: the grid (first key slowest) times ``runs`` draws per point.

    Run ``i`` is draw ``i % runs`` of grid point ``i // runs``; :meth:`labels` computes its
    values, so the plan keeps only the draws (``total`` floats per drawn key).
    """

    grid: tuple[tuple[str, tuple[Any, ...]], ...]
    draws: Mapping[str, np.ndarray]
    runs: int
    total: int

    def labels(self, i: int) -> dict[str, Any]:
        """The varied values of run ``i`` (grid keys first, then the drawn keys)."""
        point, _ = divmod(i, self.runs)
        values = []
        for _, options in reversed(self.grid):
            point, k = divmod(point, len(options))
            values.append(options[k])
        row: dict[str, Any] = {
            key: value for (key, _), value in zip(self.grid, reversed(values), strict=True)
        }
        for key, draws in self.draws.items():
            row[key] = float(draws[i])
        return row


def plan(
    design: Design,
    grid: Sequence[tuple[str, Sequence[Any]]],
    vary: Sequence[tuple[str, Distribution]],
    runs: int,
    seed: int,
    *,
    held: int | None = None,
) -> SweepPlan:
    """The sweep's plan, after checking its size against the design's limits.

    The size is checked before anything is drawn or built (``--runs 1e9`` allocates nothing):
    the number of runs times the design's steps, and the memory of the planned runs held at
    once (``held``, default all of them; a streamed sweep holds a few chunks).
    """
    total = math.prod(len(values) for _, values in grid) * runs
    check_size(
        design,
        total,
        design.simulation.n_steps,
        held=total if held is None else min(total, held),
    )
    rng = np.random.default_rng(seed)
    draws = {key: dist.sample(rng, total) for key, dist in vary}
    return SweepPlan(
        grid=tuple((key, tuple(values)) for key, values in grid),
        draws=draws,
        runs=runs,
        total=total,
    )


def check_size(design: Design, total: int, steps: int | Sequence[int], *, held: int) -> None:
    """Refuse a sweep beyond the limits: the steps of all ``total`` runs, and the memory of the
    ``held`` planned runs kept at once (all of them when the table is returned)."""
    limits = design.simulation.limits
    if held == total:
        plant = design.plant
        check_sweep(
            total, steps, limits, run_memory=sweep_run_bytes(plant.n_states, plant.n_parameters)
        )
        return
    check_sweep(total, steps, replace(limits, max_memory_gib=float(sys.maxsize)))  # steps only
    plant = design.plant
    check_sweep(held, 0, limits, run_memory=sweep_run_bytes(plant.n_states, plant.n_parameters))


def _describe_labels(labels: Mapping[str, Any]) -> str:
    return ", ".join(f"{printable(k, limit=80)} = {quote(v)}" for k, v in labels.items())


class Preparer:
    """Kernel inputs of planned runs, validated, one run at a time.

    Keys the kernel takes as arguments (and law options) are edits of the inputs, decided once
    from the first run's labels; the other, structural keys rebuild the design once per
    distinct combination of their values (kept for the whole sweep).
    """

    def __init__(self, design: Design, first: Mapping[str, Any]) -> None:
        self.design = design
        self.base_inputs = kernel_inputs(design)
        self.edits = {key for key in first if _is_edit(design, key, first, self.base_inputs)}
        self._rebuilt: dict[str, tuple[Design, KernelInputs]] = {}

    def run(self, i: int, row: dict[str, Any]) -> PlannedRun:
        """Run ``i`` with labels ``row``; a ScenarioError names the run and its values."""
        design = self.design
        try:
            structural = {k: v for k, v in row.items() if k not in self.edits}
            edit = expand_indexed(
                design.document, {k: v for k, v in row.items() if k in self.edits}
            )
            run_design, base = design, self.base_inputs
            if structural:
                token = repr(sorted(structural.items()))
                if token not in self._rebuilt:
                    built = design_with(design, expand_indexed(design.document, row))
                    self._rebuilt[token] = (built, kernel_inputs(built))
                run_design, base = self._rebuilt[token]
            inputs = edited_inputs(run_design, edit, base) if edit else base
            if inputs is None:
                run_design = design_with(design, expand_indexed(design.document, row))
                inputs = kernel_inputs(run_design)
        except ScenarioError as exc:
            raise ScenarioError(f"run {i} ({_describe_labels(row)}): {exc}") from None
        return PlannedRun(row, kernel_source_for(run_design), run_design, inputs)

    def chunk(self, sweep_plan: SweepPlan, start: int, stop: int) -> Chunk:
        """Runs ``start:stop`` of the plan, prepared and grouped into kernel batches."""
        return Chunk.of(start, [self.run(i, sweep_plan.labels(i)) for i in range(start, stop)])


def prepare(design: Design, labels: list[dict[str, Any]]) -> list[PlannedRun]:
    """Kernel inputs of every run of ``labels``, validated before anything runs."""
    if not labels:
        return []
    preparer = Preparer(design, labels[0])
    return [preparer.run(i, row) for i, row in enumerate(labels)]


def _is_edit(design: Design, key: str, row: Mapping[str, Any], base: KernelInputs) -> bool:
    """Whether ``key`` edits kernel inputs (see ``edited_inputs``) rather than the structure.

    Law options count as edits even when the scenario's own law lacks them: a sweep that also
    varies ``adaptation.law`` rebuilds with the law and then edits its options run by run.
    """
    base_key, _ = indexed_key(key)
    table, _, leaf = base_key.partition(".")
    if table == "adaptation" and leaf in law_options(LAWS):
        return True
    current = lookup(design.document, base_key)
    probe = expand_indexed(
        design.document, {key: row[key]} if current is None else {base_key: current}
    )
    try:
        return edited_inputs(design, probe, base) is not None
    except ScenarioError:
        return True  # an edit with a bad first value: reported, naming its run, by prepare


@dataclass(frozen=True)
class Part:
    """Runs of a chunk that share a kernel: ``members`` are their positions in the chunk."""

    source: KernelSource
    batch: BatchInputs
    members: tuple[int, ...]


@dataclass(frozen=True)
class Chunk:
    """Runs ``start .. start + len(runs) - 1`` of the plan, in plan order, and their batches."""

    start: int
    runs: tuple[PlannedRun, ...]
    parts: tuple[Part, ...]

    @classmethod
    def of(cls, start: int, runs: Sequence[PlannedRun]) -> Chunk:
        groups: dict[tuple[Any, ...], list[int]] = {}
        noise_keys: dict[int, bytes] = {}
        for j, run in enumerate(runs):
            noise = run.inputs.noise
            if run.inputs.has_noise and id(noise) not in noise_keys:
                noise_keys[id(noise)] = noise.tobytes()
            key = (
                run.source.digest,
                BatchInputs.group_key(run.inputs),
                noise_keys.get(id(noise), b"") if run.inputs.has_noise else b"",
            )
            groups.setdefault(key, []).append(j)
        parts = tuple(
            Part(
                runs[members[0]].source,
                BatchInputs.stack([runs[j].inputs for j in members]),
                tuple(members),
            )
            for members in groups.values()
        )
        return cls(start, tuple(runs), parts)

    @property
    def stop(self) -> int:
        return self.start + len(self.runs)

    @property
    def steps(self) -> int:
        return sum(run.inputs.n_steps for run in self.runs)
