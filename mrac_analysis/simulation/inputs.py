"""The kernel's numeric inputs: one run (:class:`KernelInputs`), a stacked batch
(:class:`BatchInputs`), packing them from a design (:func:`kernel_inputs`) and the one check
between Python and compiled code (:func:`check_inputs`).

Every list of arguments here derives from :data:`~.signature.KERNEL_ARGS`, the list the
generated kernel's signatures are printed from: the fields of both dataclasses are checked
against it at import, ``arguments()`` follows its order, a batch stacks its per-run entries and
shares the others, and every argument is checked by its name and shape rule.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass, replace
from types import ModuleType
from typing import Any

import numpy as np
import numpy.typing as npt

from .._typing import Float1D, Float2D
from ..design import Design
from ..exceptions import ScenarioError
from .codegen import KernelStructure, command_has_jumps
from .kernels import kernel_lyapunov_matrix
from .signature import BATCH_ARGS, KERNEL_ARGS, METHODS, SATURATION, KernelArg, check_fields
from .support import check_several_inputs

__all__ = [
    "BatchInputs",
    "KernelInputs",
    "check_inputs",
    "check_structure",
    "kernel_inputs",
    "own_array",
]

Float3D = npt.NDArray[np.float64]

_MAX_INT64 = 2**63 - 1


@dataclass(frozen=True)
class KernelInputs:
    """The numeric arguments of the kernel's ``run`` for one design (all float64/int64), one
    field per entry of :data:`~.signature.KERNEL_ARGS`.

    ``law`` names the adaptive law the kernel must be bound to (it is not an argument of
    ``run``: the law is compiled in, see :mod:`~mrac_analysis.simulation.codegen`); ``ideal``
    is the estimate's ideal value the metrics compare with (``theta`` itself for a known input
    gain; the direct form's ``[Theta*; kx*; kr*]``, which ``theta``, the plant's parameters,
    determines).
    """

    dt: float
    n_steps: int
    record_every: int
    method: int
    sample_ratio: int
    z0: Float1D
    theta: Float1D
    kx: Float1D
    kr: float
    Am: Float2D
    bm: Float1D
    b: Float1D
    Pb: Float1D
    gamma: Float2D
    law_params: Float1D
    law_state0: Float1D
    limit: float
    saturation: int
    noise: Float2D
    has_noise: bool
    jump_steps: Float1D
    jump_shift: float
    actuator_dynamics: bool
    delay_steps: int
    bandwidth: float
    input_gain: float
    discrete_ref: bool
    Ad: Float2D
    Bd: Float1D
    Bh: Float1D
    law: str
    ideal: Float1D

    def arguments(self) -> tuple[Any, ...]:
        """Positional arguments of ``run`` before the output buffers, in the order of
        :data:`~.signature.KERNEL_ARGS` (the order the signature is printed in)."""
        return tuple(getattr(self, arg.name) for arg in KERNEL_ARGS)


@dataclass(frozen=True)
class BatchInputs:
    """Kernel inputs of several runs of one kernel, stacked: row ``j`` of each per-run array
    (``per_run`` in :data:`~.signature.KERNEL_ARGS`) is run j; the others are shared.

    Build with :meth:`stack`; :meth:`group_key` tells which inputs may share a batch.
    """

    dt: float
    n_steps: int
    method: int
    sample_ratio: int
    z0: Float2D
    theta: Float2D
    kx: Float2D
    kr: Float1D
    Am: Float3D
    bm: Float2D
    b: Float1D
    Pb: Float2D
    gamma: Float3D
    law_params: Float2D
    law_state0: Float2D
    limit: Float1D
    saturation: int
    noise: Float2D
    has_noise: bool
    jump_steps: Float1D
    jump_shift: float
    actuator_dynamics: bool
    delay_steps: int
    bandwidth: float
    input_gain: float
    discrete_ref: bool
    Ad: Float3D
    Bd: Float2D
    Bh: Float2D
    law: str
    ideal: Float2D

    @staticmethod
    def group_key(inputs: KernelInputs) -> tuple[Any, ...]:
        """Inputs with equal keys can share a batch if their noise is also equal (same shared
        values and per-run shapes; the noise content is compared by :meth:`stack`)."""
        key: list[Any] = [inputs.law]
        for arg in BATCH_ARGS:
            value = getattr(inputs, arg.name)
            if arg.per_run:
                key.append(np.shape(value))
            elif arg.kind == "array":
                key.append(value.shape if arg.name == "noise" else value.tobytes())
            else:
                key.append(value)
        return tuple(key)

    @classmethod
    def stack(cls, inputs: Sequence[KernelInputs]) -> BatchInputs:
        """Stack runs that share a :meth:`group_key` and the same noise."""
        if not inputs:
            raise ValueError("BatchInputs.stack: no runs")
        first = inputs[0]
        key = cls.group_key(first)
        for j, item in enumerate(inputs):
            same_noise = item.noise is first.noise or np.array_equal(item.noise, first.noise)
            if cls.group_key(item) != key or not same_noise:
                raise ValueError(
                    f"BatchInputs.stack: run {j} differs from run 0 in a shared setting, a "
                    "shape or the noise"
                )
        values: dict[str, Any] = {
            "law": first.law,
            "ideal": np.ascontiguousarray(np.stack([item.ideal for item in inputs])),
        }
        for arg in BATCH_ARGS:
            if arg.per_run:
                values[arg.name] = np.ascontiguousarray(
                    np.stack([np.asarray(getattr(item, arg.name), np.float64) for item in inputs])
                )
            else:
                values[arg.name] = getattr(first, arg.name)
        return cls(**values)

    def __len__(self) -> int:
        return int(self.z0.shape[0])

    def rows(self, start: int, stop: int) -> BatchInputs:
        """Runs ``start:stop`` (for chunks)."""
        rows: dict[str, Any] = {
            arg.name: np.ascontiguousarray(getattr(self, arg.name)[start:stop])
            for arg in BATCH_ARGS
            if arg.per_run
        }
        rows["ideal"] = np.ascontiguousarray(self.ideal[start:stop])
        return replace(self, **rows)

    def arguments(self) -> tuple[Any, ...]:
        """Positional arguments of ``run_batch`` / ``run_many`` before the output buffers, in
        the order of :data:`~.signature.BATCH_ARGS`."""
        return tuple(getattr(self, arg.name) for arg in BATCH_ARGS)


check_fields(KernelInputs, KERNEL_ARGS, extra=("law", "ideal"))
check_fields(BatchInputs, BATCH_ARGS, extra=("law", "ideal"))


def _inputs_structure(inputs: KernelInputs | BatchInputs) -> KernelStructure:
    return KernelStructure(
        sampled=inputs.method == METHODS["sampled"],
        saturation=int(inputs.saturation),
        has_noise=bool(inputs.has_noise),
        actuator=bool(inputs.actuator_dynamics),
        discrete_ref=bool(inputs.discrete_ref),
    )


def check_structure(kernel: ModuleType, inputs: KernelInputs | BatchInputs) -> None:
    """Raise ValueError unless ``inputs`` have the structure compiled into ``kernel``."""
    compiled = KernelStructure(
        sampled=kernel.K_SAMPLED,
        saturation=kernel.K_SAT_MODE,
        has_noise=kernel.K_HAS_NOISE,
        actuator=kernel.K_ACTUATOR,
        discrete_ref=kernel.K_DISCRETE_REF,
    )
    given = _inputs_structure(inputs)
    if given != compiled:
        raise ValueError(f"inputs have {given}, the kernel was compiled for {compiled}")


def _check_array(name: str, value: Any, shape: tuple[int, ...], *, limit: bool = False) -> None:
    """The compiled kernel indexes without bounds checks: an argument must be exactly this."""
    if not isinstance(value, np.ndarray):
        raise ScenarioError(
            f"kernel input {name}: expected a float64 array of shape {shape}, got "
            f"{type(value).__name__}"
        )
    if value.shape != shape:
        raise ScenarioError(f"kernel input {name}: expected shape {shape}, got shape {value.shape}")
    if value.dtype != np.float64:
        raise ScenarioError(
            f"kernel input {name}: expected dtype float64, got {value.dtype} (shape {shape})"
        )
    if not value.flags.c_contiguous:
        raise ScenarioError(f"kernel input {name}: must be C-contiguous (shape {shape})")
    # An actuator limit may be inf (none) but must be > 0; everything else is finite. A finite
    # sum has only finite entries (one reduction, a third of the mask's cost on these small
    # arrays); an infinite one (a bad entry, or an overflow) is looked at entry by entry.
    if not limit and math.isfinite(value.sum()):
        return
    bad = (np.isnan(value) | (value <= 0)) if limit else ~np.isfinite(value)
    if np.any(bad):
        first = tuple(int(i) for i in np.argwhere(bad)[0])
        what = "NaN or <= 0" if limit else "non-finite"
        raise ScenarioError(f"kernel input {name}: {what} entry at index {first}")


def _check_whole(name: str, value: Any, lowest: int) -> None:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ScenarioError(f"kernel input {name}: expected a whole number, got {value!r}")
    if not lowest <= int(value) <= _MAX_INT64:
        raise ScenarioError(f"kernel input {name}: expected {lowest} <= {name}, got {value!r}")


def _check_real(name: str, value: Any, *, positive: bool = False, infinite: bool = False) -> None:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (float, int, np.number)):
        raise ScenarioError(f"kernel input {name}: expected a number, got {value!r}")
    number = float(value)
    if np.isnan(number) or (np.isinf(number) and not infinite):
        raise ScenarioError(f"kernel input {name}: expected a finite number, got {value!r}")
    if positive and number <= 0:
        raise ScenarioError(f"kernel input {name}: must be > 0, got {value!r}")


def _check_one(
    arg: KernelArg, value: Any, lead: tuple[int, ...], sizes: dict[str, tuple[int, ...]]
) -> None:
    if arg.kind in ("code", "flag"):
        return  # the structure, checked against the compiled one
    if arg.kind == "whole":
        _check_whole(arg.name, value, arg.lowest)
    elif arg.kind == "real" and not lead:
        _check_real(arg.name, value, positive=arg.positive, infinite=arg.infinite)
    else:
        shape = lead + tuple(size for dim in arg.shape for size in sizes[dim])
        _check_array(arg.name, value, shape, limit=arg.positive and arg.infinite)


def check_inputs(
    kernel: ModuleType,
    inputs: KernelInputs | BatchInputs,
    *,
    law_params_size: int | None = None,
    law_state_size: int | None = None,
) -> None:
    """The one check between Python and the compiled kernel, for single runs and batches.

    The kernel reads its arrays without bounds checks (numba), so an array of the wrong shape
    reads or writes past its end and corrupts memory. Every argument of
    :data:`~.signature.KERNEL_ARGS` is checked by name against its shape rule with the kernel's
    ``N_STATES`` and ``N_PARAMS``: shape, dtype float64, C order, finite entries; the scalars
    for type and range; the structure for what was compiled in (:func:`check_structure`).
    ``law_params_size`` (the design's packed law options, where the caller knows the design)
    fixes the length of ``law_params``, ``law_state_size`` (the law's
    :meth:`~mrac_analysis.laws.AdaptiveLaw.state_size`) that of ``law_state0``.

    Raises
    ------
    ScenarioError
        Naming the argument, the expected and the received shape or value.
    ValueError
        For a structure other than the kernel's.
    """
    check_structure(kernel, inputs)
    n, p = int(kernel.N_STATES), int(kernel.N_PARAMS)
    batch = isinstance(inputs, BatchInputs)
    lead: tuple[int, ...] = ()
    if batch:
        lead = (int(np.shape(inputs.z0)[0]) if np.ndim(inputs.z0) else -1,)
    params = np.shape(inputs.law_params)[-1:] if law_params_size is None else (law_params_size,)
    state = np.shape(inputs.law_state0)[-1:] if law_state_size is None else (law_state_size,)
    rows = int(inputs.n_steps) + 1 if inputs.has_noise else int(np.shape(inputs.noise)[0] or 1)
    q = int(getattr(kernel, "N_PLANT_PARAMS", p))
    filters = int(getattr(kernel, "N_FILTER", 0))
    inputs_ = int(getattr(kernel, "N_INPUTS", 1))
    sizes: dict[str, tuple[int, ...]] = {"n": (n,), "p": (p,), "q": (q,), "nu": (n * inputs_,)}
    sizes["m"] = (2 * n + p * inputs_ + filters,)
    sizes["params"] = tuple(params)
    sizes["jumps"] = tuple(np.shape(inputs.jump_steps)[-1:])
    sizes.update(state=tuple(state), rows=(rows,))
    for arg in BATCH_ARGS if batch else KERNEL_ARGS:
        _check_one(arg, getattr(inputs, arg.name), lead if arg.per_run else (), sizes)


def _noise(design: Design) -> tuple[Float2D, bool]:
    n = design.plant.n_states
    spec = design.uncertainty.noise
    if spec is None:
        return np.zeros((1, n)), False
    rng = np.random.default_rng(spec.seed)
    noise = rng.standard_normal((design.simulation.n_steps + 1, n)) * spec.std
    return np.ascontiguousarray(noise, dtype=np.float64), True


_GRID_JUMPS: weakref.WeakKeyDictionary[Design, tuple[Float1D, float]] = weakref.WeakKeyDictionary()


def grid_jumps(design: Design) -> tuple[Float1D, float]:
    """The grid steps ``k`` at which the command jumps (``k dt`` within a few ulps of a jump,
    as floats) and the shift at which the kernel reads the command beside them: ``1e-7 dt``,
    or ``1024`` ulps of ``t_final`` if that is larger (the jump time's rounding).

    Located once per design (a design is immutable; sweeps pack one design many times); the
    steps returned are the caller's own writable copy."""
    found = _GRID_JUMPS.get(design)
    if found is None:
        found = _locate_grid_jumps(design)
        _GRID_JUMPS[design] = found
    return found[0].copy(), found[1]


def _locate_grid_jumps(design: Design) -> tuple[Float1D, float]:
    settings = design.simulation
    shift = max(1e-7 * settings.dt, 1024 * np.spacing(max(settings.t_final, 1.0)))
    if not command_has_jumps(design.reference):
        return np.zeros(0), float(shift)
    from ..command_jumps import command_jumps, off_grid

    # (0, t_final + dt/2): a jump at t_final ends the last step too
    horizon = settings.t_final + 0.5 * settings.dt
    times, _, _ = command_jumps(design.reference, horizon, design.time_symbol)
    off = set(off_grid(times, settings.dt))
    steps = sorted({round(tj / settings.dt) for tj in times if tj not in off})
    return np.array(steps, dtype=np.float64), float(shift)


def own_array(value: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """A writable C-ordered float64 copy: a design's arrays are read-only, which numba compiles
    as a type of its own (a second kernel signature), and the kernel must never hold them."""
    return np.array(value, dtype=np.float64, order="C", copy=True)


def kernel_inputs(design: Design, *, theta: Float1D | None = None) -> KernelInputs:
    """Pack a design's numbers for the kernel (``theta`` overrides the true parameters of a
    known-gain design).

    The arrays are the kernel's own writable copies (see :func:`check_inputs`). In the direct
    form the controller's fixed gains are zero (``kx``, ``kr`` are blocks of the estimate) and
    ``sigma = e^T P B sgn(Lambda)``."""
    plant = design.plant
    check_several_inputs(design)
    n, p = plant.n_states, plant.n_parameters
    # The law's width: one input's estimate (with several inputs the kernel runs it per input,
    # with the same Gamma; B, Bm and P B are passed row-major, one entry per state and input).
    w = plant.channel_width
    if theta is not None and plant.is_direct:
        raise ValueError("kernel_inputs: theta= overrides a known-gain design's parameters only")
    settings = design.simulation
    noise, has_noise = _noise(design)
    parts = [design.initial_state, design.reference.initial_state, design.initial_estimate]
    if design.law.filters:
        parts.append(np.zeros(p))  # the law's filters start at rest
    z0 = np.concatenate(parts).astype(np.float64)
    P = kernel_lyapunov_matrix(design)
    jumps, shift = grid_jumps(design)
    actuator = design.actuator
    discrete = settings.reference_model == "discrete"
    if discrete:
        Ad, Bd, Bh = design.discrete_reference
    else:
        Ad, Bd, Bh = np.zeros((n, n)), np.zeros(plant.b.size), np.zeros(plant.b.size)
    return KernelInputs(
        dt=float(settings.dt),
        n_steps=int(settings.n_steps),
        record_every=int(settings.record_every),
        method=METHODS[settings.method],
        sample_ratio=int(settings.sample_ratio),
        z0=z0,
        theta=np.array(
            plant.parameter_values if theta is None else theta, dtype=np.float64
        ).reshape(len(plant.plant_parameters)),
        kx=np.zeros(n) if plant.is_direct else own_array(design.gains.kx),
        kr=0.0 if plant.is_direct else float(design.gains.kr),
        Am=own_array(design.reference.Am),
        bm=own_array(design.reference.bm).reshape(-1),
        b=own_array(plant.b).reshape(-1),
        Pb=np.ascontiguousarray((P @ plant.sigma_direction).reshape(-1), dtype=np.float64),
        gamma=own_array(design.gamma[:w, :w]),
        law_params=np.ascontiguousarray(design.law.pack(w), dtype=np.float64),
        law_state0=own_array(design.law.initial_state(n, w)),
        limit=float(np.inf if design.actuator.limit is None else design.actuator.limit),
        saturation=SATURATION[design.actuator.mode],
        noise=noise,
        has_noise=has_noise,
        jump_steps=jumps,
        jump_shift=shift,
        actuator_dynamics=actuator.dynamics,
        delay_steps=actuator.delay_steps(settings.dt),
        bandwidth=float(np.inf if actuator.bandwidth is None else actuator.bandwidth),
        input_gain=float(actuator.gain),
        discrete_ref=discrete,
        Ad=own_array(Ad),
        Bd=own_array(Bd).reshape(-1),
        Bh=own_array(Bh).reshape(-1),
        law=design.law.name,
        ideal=own_array(plant.theta if theta is None else theta),
    )
