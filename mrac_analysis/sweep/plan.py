"""Planning a sweep: the labels of every run, drawn up front, and their validated kernel inputs,
grouped into chunks of runs that share a kernel.

Keys that only change numbers the kernel takes as arguments are edits of the kernel inputs
(:func:`~mrac_analysis.simulation.run.edited_inputs`); any other key rebuilds the design with
:func:`~mrac_analysis.scenario.design_with`, once per distinct value.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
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

__all__ = ["Chunk", "PlannedRun", "chunks", "plan", "prepare"]


@dataclass
class PlannedRun:
    """One planned run: its labels (the varied values) and kernel inputs."""

    labels: dict[str, Any]
    source: KernelSource
    design: Design
    inputs: KernelInputs


def plan(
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


def prepare(design: Design, labels: list[dict[str, Any]]) -> list[PlannedRun]:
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
            edit = expand_indexed(design.document, {k: v for k, v in row.items() if k in edits})
            run_design, base = design, base_inputs
            if structural:
                token = repr(sorted(structural.items()))
                if token not in rebuilt:
                    built = design_with(design, expand_indexed(design.document, row))
                    rebuilt[token] = (built, kernel_inputs(built))
                run_design, base = rebuilt[token]
            inputs = edited_inputs(run_design, edit, base) if edit else base
            if inputs is None:
                run_design = design_with(design, expand_indexed(design.document, row))
                inputs = kernel_inputs(run_design)
        except ScenarioError as exc:
            raise ScenarioError(f"run {i} ({_describe_labels(row)}): {exc}") from None
        planned.append(PlannedRun(row, kernel_source_for(run_design), run_design, inputs))
    return planned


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
class Chunk:
    source: KernelSource
    batch: BatchInputs
    rows: tuple[int, ...]


def chunks(planned: Sequence[PlannedRun], chunk_size: int) -> list[Chunk]:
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
            chunks.append(Chunk(source, batch.rows(start, stop), tuple(members[start:stop])))
    return chunks
