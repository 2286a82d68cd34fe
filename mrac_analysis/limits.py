"""Work limits: how much a command may compute, estimated before anything is computed.

Every stage whose cost grows with the scenario is estimated from the scenario alone and refused
with a :class:`~mrac_analysis.exceptions.ScenarioError` naming the key, the estimate and the limit
when it is too big, before it allocates or runs anything. The limits have documented defaults
(:class:`Limits`) and are overridden in the scenario's ``[simulation]`` table (:data:`KEYS`), so
every command and the Python API (``design_with(design, {"simulation.max_steps": 1e9})``) see
the same rule. This module sits at the bottom of the house: it imports only the exceptions and
the validators.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from .exceptions import ScenarioError
from .validation import as_number, describe

__all__ = [
    "KEYS",
    "RK4_LAG_LIMIT",
    "Limits",
    "check_actuator",
    "check_certificate_dimension",
    "check_excitation",
    "check_model_size",
    "check_run",
    "check_steps",
    "check_sweep",
    "excitation_bytes",
    "limits_from_table",
    "recorded_samples",
    "run_bytes",
    "sweep_run_bytes",
]

GIB = 1024**3

STEP_SECONDS = 0.11e-6
"""Warm cost of one RK4 step of the lesson's model (about 0.11 us); only used to say roughly how
long a refused run would take. Larger models cost more per step."""

AUX_SIGNALS = 4
"""Signals the kernel records besides the state: u, u_command, sigma, r."""

SWEEP_RUN_BYTES = 8 * 1024
"""Memory a sweep keeps per planned run besides its matrices (labels, kernel inputs, table row):
measured at about 1.5 KiB planned plus as much for the row for the lesson, doubled."""


@dataclass(frozen=True)
class Limits:
    """The limits of one scenario (defaults documented in ``docs/limits.md``).

    Attributes
    ----------
    max_steps : int
        Integration steps of one run, ``round(t_final / dt)``. Default ``1e8``: about 11 s
        warm for the lesson's model (0.11 us per step), 5,000 times the lesson's 20,000 steps.
    max_memory_gib : float
        Memory of one run's arrays (recorded samples x signals x 8 bytes and the noise of every
        step), of the excitation certificate's cumulative Gram sums and of a sweep's planned
        runs, each in GiB. Default 4: well inside a laptop's memory, with room for the copies
        the writers make.
    max_sweep_steps : int
        Integration steps of all runs of a sweep or Monte Carlo study together. Default ``1e10``:
        about 20 min on one core for the lesson's model (500,000 runs of 20,000 steps), minutes
        on a machine's cores or a cluster.
    max_certificate_dimension : int
        Largest matrix of a semidefinite certificate: the stability LMI's ``n x n`` (states) and
        the persistent-excitation cross-check's ``p x p`` (parameters). Default 32: cvxpy takes
        seconds at 20, a minute at 40, six minutes at 60.
    max_states : int
        States of the plant, checked before its structure analysis (sympy's cost grows with the
        number of equations times the terms and parameters in each; the expressions themselves
        are bounded by the parser). Default 64.
    max_parameters : int
        Unknown parameters of the plant, checked likewise. Default 128: the analysis of a
        one-state plant with 128 parameters takes about 3 s.
    """

    max_steps: int = 100_000_000
    max_memory_gib: float = 4.0
    max_sweep_steps: int = 10_000_000_000
    max_certificate_dimension: int = 32
    max_states: int = 64
    max_parameters: int = 128

    @property
    def max_memory_bytes(self) -> int:
        """:attr:`max_memory_gib` in bytes."""
        return int(self.max_memory_gib * GIB)


KEYS: tuple[str, ...] = (
    "max_steps",
    "max_memory_gib",
    "max_sweep_steps",
    "max_certificate_dimension",
    "max_states",
    "max_parameters",
)
"""The ``[simulation]`` keys that override :class:`Limits`."""


def _whole(value: Any, *, key: str) -> int:
    number = as_number(value, key=key, positive=True)
    if number != math.floor(number) or number > 2**62:
        raise ScenarioError(
            f"{key}: expected a whole number >= 1 (at most 2**62), got {describe(value)}"
        )
    return int(number)


def limits_from_table(table: Mapping[str, Any]) -> Limits:
    """The limits of a ``[simulation]`` table: defaults, overridden by the keys it sets."""
    values: dict[str, Any] = {}
    for name in KEYS:
        if name not in table:
            continue
        key = f"simulation.{name}"
        if name == "max_memory_gib":
            values[name] = as_number(table[name], key=key, positive=True)
        else:
            values[name] = _whole(table[name], key=key)
    return Limits(**values)


def check_model_size(n: int, p: int, limits: Limits) -> None:
    """Refuse a plant of more than ``max_states`` states or ``max_parameters`` parameters,
    before its structure analysis runs."""
    for count, what, name in ((n, "states", "max_states"), (p, "parameters", "max_parameters")):
        limit = getattr(limits, name)
        if count > limit:
            raise ScenarioError(
                f"plant: {count} {what}, more than simulation.{name} = {limit} (the structure "
                f"analysis grows with the model's size); raise simulation.{name} to analyse it"
            )


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.0f} h"


def check_steps(steps: float, limits: Limits) -> None:
    """Refuse a run of more than ``max_steps`` integration steps (``steps = t_final / dt``)."""
    if steps > limits.max_steps:
        raise ScenarioError(
            f"simulation: t_final/dt = {steps:.3g} integration steps (about "
            f"{_duration(steps * STEP_SECONDS)} for the lesson's model), more than "
            f"simulation.max_steps = {limits.max_steps:.3g}; lengthen dt, shorten t_final, or "
            "raise simulation.max_steps"
        )


def recorded_samples(n_steps: int, record_every: int) -> int:
    """Samples a run keeps: every ``record_every``-th of ``n_steps + 1`` and the last."""
    return n_steps // record_every + 1 + (1 if n_steps % record_every else 0)


def run_bytes(n_recorded: int, n_steps: int, *, n: int, p: int, noise: bool) -> int:
    """Bytes of one run's arrays.

    The recorded samples (time, ``x``, ``xm``, ``thetahat``, four auxiliary signals and the
    regressor ``phi``: ``2 n + 2 p + 5`` signals of 8 bytes each) and the measurement noise of
    every step when there is noise.
    """
    recorded = n_recorded * (2 * n + 2 * p + 1 + AUX_SIGNALS) * 8
    return recorded + ((n_steps + 1) * n * 8 if noise else 0)


def check_run(
    n_recorded: int, n_steps: int, *, n: int, p: int, noise: bool, limits: Limits
) -> None:
    """Refuse a run whose arrays (:func:`run_bytes`) exceed ``max_memory_gib``."""
    needed = run_bytes(n_recorded, n_steps, n=n, p=p, noise=noise)
    if needed <= limits.max_memory_bytes:
        return
    per_sample = run_bytes(1, 0, n=n, p=p, noise=False)
    noise_bytes = (n_steps + 1) * n * 8 if noise else 0
    if noise and noise_bytes >= limits.max_memory_bytes:
        # The noise is drawn for every step up front, whatever record_every is.
        hint = (
            f"the noise of every step alone needs {noise_bytes / GIB:.1f} GiB; lengthen "
            "simulation.dt or shorten simulation.t_final"
        )
    elif (limits.max_memory_bytes - noise_bytes) // per_sample < 3:
        hint = "not even three samples fit"
    else:
        fit = max(1, (limits.max_memory_bytes - noise_bytes) // per_sample)
        keep = max(1, math.ceil(n_steps / fit))
        # The first and the last sample are always kept: step up to the smallest that fits.
        while keep < n_steps and recorded_samples(n_steps, keep) > fit:
            keep += 1
        hint = (
            f"set simulation.record_every >= {keep} to keep every {keep}-th sample (metrics "
            "still use every step)"
        )
    raise ScenarioError(
        f"simulation: {n_recorded:,} recorded samples x {per_sample} bytes"
        f"{' + noise' if noise else ''} need {needed:,} bytes ({needed / GIB:.1f} GiB), more than "
        f"simulation.max_memory_gib = {limits.max_memory_gib:g}; {hint}, or raise "
        "simulation.max_memory_gib"
    )


def check_sweep(
    runs: int, steps: int | Sequence[int], limits: Limits, *, run_memory: int = 0
) -> None:
    """Refuse a sweep of ``runs`` runs beyond the sweep limits.

    ``steps`` is the steps of every run (an int when they all have the same), ``run_memory``
    the bytes each planned run keeps besides :data:`SWEEP_RUN_BYTES` (its kernel inputs'
    matrices, :func:`sweep_run_bytes`).
    """
    if isinstance(steps, int):
        total = runs * steps
        counted = f"{runs:,} runs x {steps:,} steps = {total:.3g}"
    else:
        total = sum(steps)
        counted = f"{runs:,} runs, {total:.3g} in all,"
    if total > limits.max_sweep_steps:
        raise ScenarioError(
            f"sweep: {counted} integration steps (about "
            f"{_duration(total * STEP_SECONDS)} on one core for the lesson's model), more than "
            f"simulation.max_sweep_steps = {limits.max_sweep_steps:.3g}; use fewer runs or grid "
            "values, or raise simulation.max_sweep_steps"
        )
    needed = runs * (SWEEP_RUN_BYTES + run_memory)
    if needed > limits.max_memory_bytes:
        raise ScenarioError(
            f"sweep: {runs:,} planned runs need about {needed / GIB:.1f} GiB, more than "
            f"simulation.max_memory_gib = {limits.max_memory_gib:g}; use fewer runs or grid "
            "values, or raise simulation.max_memory_gib"
        )


def excitation_bytes(n_samples: int, p: int) -> int:
    """Bytes of the excitation certificate's arrays: two cumulative sums of ``phi phi^T``
    (forward and backward, ``2 p^2`` values per sample) and the regressor itself."""
    return n_samples * (2 * p * p + p) * 8


def check_excitation(n_samples: int, p: int, limits: Limits, *, cross_check: bool = True) -> None:
    """Refuse an excitation certificate beyond the memory or the dimension limit."""
    needed = excitation_bytes(n_samples, p)
    if needed > limits.max_memory_bytes:
        raise ScenarioError(
            f"excitation certificate: {n_samples:,} samples x {p} parameters need {needed:,} "
            f"bytes ({needed / GIB:.1f} GiB) for the cumulative Gram sums ({2 * p * p} values per "
            f"sample), more than simulation.max_memory_gib = {limits.max_memory_gib:g}; record "
            "fewer samples (simulation.record_every) or raise simulation.max_memory_gib"
        )
    if cross_check:
        check_certificate_dimension(f"plant.parameters: {p} parameters", p, limits)


def sweep_run_bytes(n: int, p: int) -> int:
    """Bytes of one planned run's kernel-input arrays (``Am``, ``gamma``, vectors), twice: once
    planned and once stacked into its batch."""
    return 2 * 8 * (n * n + p * p + 6 * n + 4 * p)


def check_certificate_dimension(what: str, size: int, limits: Limits) -> None:
    """Refuse a semidefinite certificate over ``size x size`` matrices beyond the limit.

    ``what`` names the dimension, e.g. ``"plant.parameters: 60 parameters"``.
    """
    if size > limits.max_certificate_dimension:
        raise ScenarioError(
            f"{what}: the certificates solve semidefinite programs over {size} x {size} "
            f"matrices, more than simulation.max_certificate_dimension = "
            f"{limits.max_certificate_dimension} (cvxpy needs minutes from about 40); raise "
            "simulation.max_certificate_dimension to wait for it"
        )


RK4_LAG_LIMIT = 2.785
"""RK4 is stable for ``y' = -w y`` while ``w dt`` is below about 2.785 (its stability
region's reach on the negative real axis): an actuator lag faster than that is refused."""


def check_actuator(actuator: Any, dt: float, t_final: float, limits: Limits) -> None:
    """Refuse an actuator delay that is not a whole number of steps, outlasts the run or whose
    buffer (four RK4 stages per delayed step and input, 8 bytes each) exceeds
    ``max_memory_gib``; and a lag RK4 cannot integrate at ``dt``."""
    delay = float(actuator.delay)
    steps = delay / dt
    if abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
        raise ScenarioError(
            f"actuator.delay: {delay:g} s is not a multiple of simulation.dt = {dt:g} s "
            f"({steps:.6g} steps); the kernel delays by whole steps"
        )
    if delay > t_final:
        raise ScenarioError(
            f"actuator.delay: {delay:g} s is longer than simulation.t_final = {t_final:g} s"
        )
    if 32 * round(steps) > limits.max_memory_bytes:
        raise ScenarioError(
            f"actuator.delay: {round(steps):,} delayed steps need a buffer of "
            f"{32 * round(steps) / GIB:.1f} GiB per input, more than simulation.max_memory_gib "
            f"= {limits.max_memory_gib:g}"
        )
    bandwidth = actuator.bandwidth
    if bandwidth is not None and bandwidth * dt > RK4_LAG_LIMIT:
        raise ScenarioError(
            f"actuator.bandwidth: {bandwidth:g} rad/s times simulation.dt = {dt:g} s is "
            f"{bandwidth * dt:.3g}, outside RK4's stability region (at most {RK4_LAG_LIMIT}); "
            "lower dt, or leave bandwidth out for an ideal actuator"
        )
