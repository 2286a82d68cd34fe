"""Run a design's compiled kernel and wrap the result as a :class:`Trajectory`.

Single runs (:func:`simulate`, :func:`run_raw`) record the trajectory; Monte Carlo batches
(:func:`run_batch`) run many parameter sets of one kernel in parallel and keep only metrics,
final state and finiteness status. Both execute the same compiled closed loop.
"""

from __future__ import annotations

import threading
import warnings
import weakref
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from types import ModuleType
from typing import Any

import numpy as np
import numpy.typing as npt

from .._typing import Float1D, Float2D
from ..design import Design
from ..exceptions import (
    NonFiniteSimulationError,
    NumericalAccuracyWarning,
    ScenarioError,
    UnreliableSimulationError,
)
from ..laws import law_from_options
from ..limits import recorded_samples
from ..stepsize import adaptation_messages, check_adaptation_step, check_modes
from ..validation import as_number, as_positive_definite, as_vector
from .codegen import KernelSource, KernelStructure, kernel_module_source, load_kernel
from .metrics import RunMetrics, metrics_from_kernel
from .trajectory import Trajectory

__all__ = [
    "BatchInputs",
    "BatchRun",
    "KernelInputs",
    "RawRun",
    "batch_metrics",
    "batch_status",
    "check_inputs",
    "check_run_step",
    "check_structure",
    "edited_inputs",
    "kernel_for",
    "kernel_inputs",
    "kernel_lyapunov_matrix",
    "kernel_source_for",
    "kernel_structure",
    "nonfinite_error",
    "run_batch",
    "run_kernel",
    "run_metrics",
    "run_raw",
    "signal_names",
    "simulate",
    "trajectory_from_raw",
]

Float3D = npt.NDArray[np.float64]
Int2D = npt.NDArray[np.int64]

_SATURATION = {"clip": 0, "freeze": 1, "hedge": 2}
_MAX_INT64 = 2**63 - 1
_METHOD = {"rk4": 0, "sampled": 1}
_P_CACHE: weakref.WeakKeyDictionary[Design, Float2D] = weakref.WeakKeyDictionary()
_SOURCES: dict[tuple[str, str, KernelStructure], KernelSource] = {}
_LOCK = threading.Lock()


def kernel_lyapunov_matrix(design: Design) -> Float2D:
    """``P`` of ``Am^T P + P Am = -Q`` for the kernel's ``sigma = e^T P b``, without ``control``.

    ``control.lyap`` (which the Lyapunov certificate, :attr:`Design.lyapunov`, keeps using) takes
    about a second to import, more than a whole simulation. Without slycot it is
    ``scipy.linalg.solve_continuous_lyapunov(Am^T, -Q)``; this calls that directly and
    symmetrises as the certificate does, so the matrices are bit-identical (with slycot
    installed they may differ at rounding level). The certificate still verifies ``P``.
    """
    with _LOCK:
        cached = _P_CACHE.get(design)
    if cached is not None:
        return cached
    from scipy.linalg import solve_continuous_lyapunov

    Am = np.asarray(design.reference.Am, dtype=float)
    Q = np.asarray(design.Q, dtype=float)
    P = np.asarray(solve_continuous_lyapunov(np.array(Am.T, ndmin=2), -Q), dtype=float)
    P = 0.5 * (P + P.T)
    P.setflags(write=False)
    with _LOCK:
        _P_CACHE[design] = P
    return P


def kernel_structure(design: Design) -> KernelStructure:
    """The structural switches of ``design`` its kernel is compiled with."""
    return KernelStructure(
        sampled=design.simulation.method == "sampled",
        saturation=_SATURATION[design.actuator.mode],
        has_noise=design.uncertainty.noise is not None,
    )


def _inputs_structure(inputs: KernelInputs | BatchInputs) -> KernelStructure:
    return KernelStructure(
        sampled=inputs.method == _METHOD["sampled"],
        saturation=int(inputs.saturation),
        has_noise=bool(inputs.has_noise),
    )


def check_structure(kernel: ModuleType, inputs: KernelInputs | BatchInputs) -> None:
    """Raise ValueError unless ``inputs`` have the structure compiled into ``kernel``."""
    compiled = KernelStructure(
        sampled=kernel.K_SAMPLED, saturation=kernel.K_SAT_MODE, has_noise=kernel.K_HAS_NOISE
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
    # An actuator limit may be inf (none) but must be > 0; everything else is finite.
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


def check_inputs(
    kernel: ModuleType, inputs: KernelInputs | BatchInputs, *, law_params_size: int | None = None
) -> None:
    """The one check between Python and the compiled kernel, for single runs and batches.

    The kernel reads its arrays without bounds checks (numba), so an array of the wrong shape
    reads or writes past its end and corrupts memory. Every argument is checked against the
    kernel's ``N_STATES`` and ``N_PARAMS``: shape, dtype float64, C order, finite entries; the
    scalars for type and range; the structure for what was compiled in (:func:`check_structure`).
    ``law_params_size`` (the design's packed law options, where the caller knows the design)
    fixes the length of ``law_params``.

    Raises
    ------
    ScenarioError
        Naming the argument, the expected and the received shape or value.
    ValueError
        For a structure other than the kernel's.
    """
    check_structure(kernel, inputs)
    n, p = int(kernel.N_STATES), int(kernel.N_PARAMS)
    m = 2 * n + p
    _check_real("dt", inputs.dt, positive=True)
    _check_whole("n_steps", inputs.n_steps, 0)
    _check_whole("sample_ratio", inputs.sample_ratio, 1)
    if isinstance(inputs, KernelInputs):
        _check_whole("record_every", inputs.record_every, 1)
        lead: tuple[int, ...] = ()
        _check_real("kr", inputs.kr)
        _check_real("limit", inputs.limit, positive=True, infinite=True)
    else:
        lead = (int(np.shape(inputs.z0)[0]) if np.ndim(inputs.z0) else -1,)
        _check_array("kr", inputs.kr, lead)
        _check_array("limit", inputs.limit, lead, limit=True)
    size = np.shape(inputs.law_params)[-1:] if law_params_size is None else (law_params_size,)
    shapes: dict[str, tuple[int, ...]] = {
        "z0": (m,),
        "theta": (p,),
        "kx": (n,),
        "Am": (n, n),
        "bm": (n,),
        "Pb": (n,),
        "gamma": (p, p),
        "law_params": tuple(size),
    }
    for name, shape in shapes.items():
        _check_array(name, getattr(inputs, name), lead + shape)
    _check_array("b", inputs.b, (n,))
    rows = int(inputs.n_steps) + 1 if inputs.has_noise else int(np.shape(inputs.noise)[0] or 1)
    _check_array("noise", inputs.noise, (rows, n))


def kernel_source_for(design: Design) -> KernelSource:
    """The complete kernel module source of ``design`` (its model functions, its law and its
    structure: integrator, actuator mode, noise)."""
    model = design.kernel_source
    structure = kernel_structure(design)
    key = (model.digest, design.law.name, structure)
    with _LOCK:
        source = _SOURCES.get(key)
    if source is None:
        source = kernel_module_source(model, design.law.name, structure)
        with _LOCK:
            _SOURCES[key] = source
    return source


def kernel_for(design: Design) -> ModuleType:
    """The loaded (compiled or cache-loaded) kernel module of ``design``."""
    return load_kernel(kernel_source_for(design))


@dataclass(frozen=True)
class KernelInputs:
    """The numeric arguments of the kernel's ``run`` for one design (all float64/int64).

    ``law`` names the adaptive law the kernel must be bound to (it is not an argument of
    ``run``: the law is compiled in, see :mod:`~mrac_analysis.simulation.codegen`).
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
    limit: float
    saturation: int
    noise: Float2D
    has_noise: bool
    law: str

    def arguments(self) -> tuple[Any, ...]:
        """Positional arguments of ``run`` before the output buffers."""
        return (
            self.dt,
            self.n_steps,
            self.record_every,
            self.method,
            self.sample_ratio,
            self.z0,
            self.theta,
            self.kx,
            self.kr,
            self.Am,
            self.bm,
            self.b,
            self.Pb,
            self.gamma,
            self.law_params,
            self.limit,
            self.saturation,
            self.noise,
            self.has_noise,
        )


def _noise(design: Design) -> tuple[Float2D, bool]:
    n = design.plant.n_states
    spec = design.uncertainty.noise
    if spec is None:
        return np.zeros((1, n)), False
    rng = np.random.default_rng(spec.seed)
    noise = rng.standard_normal((design.simulation.n_steps + 1, n)) * spec.std
    return np.ascontiguousarray(noise, dtype=np.float64), True


def _own(value: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """A writable C-ordered float64 copy: a design's arrays are read-only, which numba compiles
    as a type of its own (a second kernel signature), and the kernel must never hold them."""
    return np.array(value, dtype=np.float64, order="C", copy=True)


def kernel_inputs(design: Design, *, theta: Float1D | None = None) -> KernelInputs:
    """Pack a design's numbers for the kernel (``theta`` overrides the true parameters).

    The arrays are the kernel's own writable copies (see :func:`check_inputs`)."""
    plant = design.plant
    p = plant.n_parameters
    settings = design.simulation
    noise, has_noise = _noise(design)
    z0 = np.concatenate(
        [design.initial_state, design.reference.initial_state, design.initial_estimate]
    ).astype(np.float64)
    P = kernel_lyapunov_matrix(design)
    return KernelInputs(
        dt=float(settings.dt),
        n_steps=int(settings.n_steps),
        record_every=int(settings.record_every),
        method=_METHOD[settings.method],
        sample_ratio=int(settings.sample_ratio),
        z0=z0,
        theta=np.array(plant.theta if theta is None else theta, dtype=np.float64).reshape(p),
        kx=_own(design.gains.kx),
        kr=float(design.gains.kr),
        Am=_own(design.reference.Am),
        bm=_own(design.reference.bm),
        b=_own(plant.b),
        Pb=np.ascontiguousarray(P @ plant.b, dtype=np.float64),
        gamma=_own(design.gamma),
        law_params=np.ascontiguousarray(design.law.pack(p), dtype=np.float64),
        limit=float(np.inf if design.actuator.limit is None else design.actuator.limit),
        saturation=_SATURATION[design.actuator.mode],
        noise=noise,
        has_noise=has_noise,
        law=design.law.name,
    )


def edited_inputs(
    design: Design, changes: Mapping[str, Any], base: KernelInputs | None = None
) -> KernelInputs | None:
    """Kernel inputs of ``design_with(design, changes)`` without rebuilding the design.

    The fast path of sweeps: keys that only change numbers the kernel takes as arguments —
    ``plant.parameters.<name>``, ``plant.initial_state``, ``reference_model.initial_state``,
    ``adaptation.gamma``, ``adaptation.initial_estimate``, the law's numeric options
    (``adaptation.sigma``, ``adaptation.bound``, ...) and ``actuator.limit`` — are validated
    with the same validators and messages as a scenario file and written into a copy of
    ``base`` (default :func:`kernel_inputs` of ``design``). The structure analysis, code
    generation and Lyapunov solve are skipped.

    Returns
    -------
    KernelInputs or None
        None when a key needs the full rebuild (any other key): use
        :func:`mrac_analysis.scenario.design_with`.

    Raises
    ------
    ScenarioError
        For an invalid value, naming the key.
    """
    plant = design.plant
    n, p = plant.n_states, plant.n_parameters
    inputs = kernel_inputs(design) if base is None else base
    theta = inputs.theta.copy()
    z0 = inputs.z0.copy()
    gamma = inputs.gamma
    limit = inputs.limit
    law_options = dict(design.law.settings())
    law_changed = False
    option_names = set(type(design.law).options)
    for key, value in changes.items():
        table, _, leaf = key.rpartition(".")
        if table == "plant.parameters" and leaf in plant.parameter_names:
            theta[plant.parameter_names.index(leaf)] = as_number(value, key=key)
        elif key == "plant.initial_state":
            z0[:n] = as_vector(value, key=key, length=n)
        elif key == "reference_model.initial_state":
            z0[n : 2 * n] = as_vector(value, key=key, length=n)
        elif key == "adaptation.initial_estimate":
            z0[2 * n :] = as_vector(value, key=key, length=p)
        elif key == "adaptation.gamma":
            gamma, _ = as_positive_definite(value, key=key, size=p)
        elif table == "adaptation" and leaf in option_names:
            law_options[leaf] = value
            law_changed = True
        elif key == "actuator.limit":
            limit = as_number(value, key=key, positive=True)
        else:
            return None
    law = law_from_options(design.law.name, law_options) if law_changed else design.law
    check_initial = getattr(law, "check_initial", None)
    if check_initial is not None:
        check_initial(z0[2 * n :])
    return replace(
        inputs,
        z0=z0,
        theta=theta,
        gamma=_own(gamma),
        law_params=np.ascontiguousarray(law.pack(p), dtype=np.float64),
        limit=float(limit),
    )


def signal_names(design: Design) -> list[str]:
    """Names of the augmented state's components: states, ``xm_i``, ``theta_hat_j``."""
    plant = design.plant
    return (
        list(plant.state_names)
        + [f"xm{i + 1}" for i in range(plant.n_states)]
        + [f"theta_hat{j + 1}" for j in range(plant.n_parameters)]
    )


@dataclass(frozen=True)
class RawRun:
    """Kernel output before wrapping: buffers, metrics and status."""

    kernel: ModuleType
    t: Float1D
    z: Float2D
    aux: Float2D
    metrics: Float1D
    failed_step: int
    failed_signal: int

    @property
    def ok(self) -> bool:
        """True when the run stayed finite to the end."""
        return self.failed_step < 0


def run_raw(design: Design, inputs: KernelInputs | None = None) -> RawRun:
    """Run the kernel once; never raises for a non-finite run (see :attr:`RawRun.ok`)."""
    args = kernel_inputs(design) if inputs is None else inputs
    if args.law != design.law.name:
        raise ValueError(f"inputs are for law {args.law!r}, the design uses {design.law.name!r}")
    size = int(design.law.pack(design.plant.n_parameters).shape[0])
    return run_kernel(kernel_for(design), args, law_params_size=size)


def run_kernel(
    kernel: ModuleType, args: KernelInputs, *, law_params_size: int | None = None
) -> RawRun:
    """Call ``kernel.run`` with ``args`` (checked by :func:`check_inputs`) into freshly
    allocated record buffers."""
    check_inputs(kernel, args, law_params_size=law_params_size)
    n_rec = recorded_samples(args.n_steps, args.record_every)
    m = args.z0.shape[0]
    rec_t = np.empty(n_rec)
    rec_z = np.empty((n_rec, m))
    rec_aux = np.empty((n_rec, kernel.N_AUX))
    metrics = np.zeros(kernel.N_METRICS)
    status = np.zeros(2, dtype=np.int64)
    count = kernel.run(*args.arguments(), rec_t, rec_z, rec_aux, metrics, status)
    return RawRun(
        kernel=kernel,
        t=rec_t[:count],
        z=rec_z[:count],
        aux=rec_aux[:count],
        metrics=metrics,
        failed_step=int(status[0]),
        failed_signal=int(status[1]),
    )


def run_metrics(design: Design, raw: RawRun, theta: Float1D | None = None) -> RunMetrics:
    """Metrics of a finished run (``theta``: the true parameters it ran with, if overridden)."""
    n = design.plant.n_states
    final = raw.z[-1]
    return metrics_from_kernel(
        raw.kernel,
        raw.metrics,
        final_error=float(np.linalg.norm(final[:n] - final[n : 2 * n])),
        final_theta_hat=final[2 * n :],
        theta=design.plant.theta if theta is None else np.asarray(theta, dtype=float),
        t_final=design.simulation.t_final,
    )


def nonfinite_error(design: Design, raw: RawRun) -> NonFiniteSimulationError:
    """The error describing a failed run: time and first non-finite signal."""
    return _nonfinite(design, raw.failed_step, raw.failed_signal)


def _nonfinite(design: Design, step: int, signal_index: int) -> NonFiniteSimulationError:
    time = step * design.simulation.dt
    signal = signal_names(design)[signal_index]
    return NonFiniteSimulationError(
        f"{design.name}: the simulation became non-finite at t = {time:.6g} s (signal {signal}); "
        "reduce dt or the adaptation gain, or use a robust adaptive law",
        time=time,
        signal=signal,
    )


def simulate(design: Design) -> Trajectory:
    """Simulate the closed loop of ``design`` (lesson sections 7-8).

    Returns
    -------
    Trajectory

    Raises
    ------
    NonFiniteSimulationError
        Naming the time and the first signal that became non-finite.
    """
    raw = run_raw(design)
    if not raw.ok:
        raise nonfinite_error(design, raw)
    with np.errstate(over="ignore", invalid="ignore"):  # reported just below, by name
        trajectory = trajectory_from_raw(design, raw)
    check_run_step(design, trajectory)
    _check_range(design, trajectory)
    return trajectory


def _check_range(design: Design, trajectory: Trajectory) -> None:
    """A finite state whose squares overflow (|e| beyond ~1e154) has diverged as surely as an
    infinite one: its metrics and V are inf. Reported as such, with the time it happened."""
    metrics = trajectory.metrics()
    if all(np.isfinite(value) for value in metrics.to_dict().values()):
        return
    with np.errstate(over="ignore", invalid="ignore"):
        squares = np.sum(trajectory.e * trajectory.e, axis=1) + np.sum(
            trajectory.theta_hat * trajectory.theta_hat, axis=1
        )
    bad = np.nonzero(~np.isfinite(squares))[0]
    time = float(trajectory.t[bad[0]] if bad.size else trajectory.t[-1])
    raise NonFiniteSimulationError(
        f"{design.name}: the simulation left the float range at t = {time:.6g} s: the state is "
        "finite but its squares (|e|^2, |thetahat|^2 in V and the metrics) overflow; the loop "
        "diverged. Reduce dt or the adaptation gain, or use a robust adaptive law",
        time=time,
        signal="|e|^2",
    )


def check_run_step(design: Design, trajectory: Trajectory) -> None:
    """RK4's step against the adaptation loop along a finished run (:mod:`~mrac_analysis.stepsize`).

    Raises
    ------
    UnreliableSimulationError
        When ``simulation.dt`` was outside RK4's stability region for the loop linearised at
        the largest ``phi^T Gamma phi`` of the run: its numbers are not a solution.

    Warns
    -----
    NumericalAccuracyWarning
        When it was stable but inaccurate.
    """
    if design.simulation.method != "rk4":
        return  # the sampled estimator is the modelled discrete controller (stepsize docstring)
    settings = design.simulation
    step = check_adaptation_step(
        design.reference.Am,
        design.plant.b,
        kernel_lyapunov_matrix(design) @ design.plant.b,
        design.gamma,
        trajectory.t,
        trajectory.phi,
        settings.dt,
        settings.t_final,
    )
    if step is None:
        return
    # Am's own modes are in the loop matrix too; they were judged when the design was built.
    reference = check_modes(np.linalg.eigvals(design.reference.Am), settings.dt, settings.t_final)
    if step.check.stable and step.check.error <= 2.0 * max(c.error for c in reference):
        return
    refusal, warning = adaptation_messages(step, settings.dt)
    if refusal is not None:
        raise UnreliableSimulationError(
            f"{design.name}: the run is not a solution: {refusal}",
            time=step.time,
            signal="adaptation loop",
        )
    if warning is not None:
        warnings.warn(f"{design.name}: {warning}", NumericalAccuracyWarning, stacklevel=3)


def trajectory_from_raw(design: Design, raw: RawRun) -> Trajectory:
    """Wrap a finished (finite) kernel run as a :class:`Trajectory`."""
    n, p = design.plant.n_states, design.plant.n_parameters
    k = raw.kernel
    x = np.ascontiguousarray(raw.z[:, :n])
    phi = np.empty((x.shape[0], p))
    k.regressor_samples(x, phi)
    return Trajectory(
        t=raw.t,
        x=raw.z[:, :n],
        xm=raw.z[:, n : 2 * n],
        theta_hat=raw.z[:, 2 * n : 2 * n + p],
        u=raw.aux[:, k.AUX_U],
        u_command=raw.aux[:, k.AUX_U_CMD],
        r=raw.aux[:, k.AUX_R],
        sigma=raw.aux[:, k.AUX_SIGMA],
        phi=phi,
        theta=design.plant.theta.copy(),
        P=kernel_lyapunov_matrix(design),
        gamma=design.gamma,
        Q=design.Q,
        state_names=design.plant.state_names,
        parameter_names=design.plant.parameter_names,
        metrics_=run_metrics(design, raw),
        scenario=design.name,
        law=design.law.describe(),
    )


# Fields every run of a batch shares (one kernel call) and fields stacked one row per run.
_SHARED = ("dt", "n_steps", "method", "sample_ratio", "saturation", "has_noise", "law")
_PER_RUN = ("z0", "theta", "kx", "kr", "Am", "bm", "Pb", "gamma", "law_params", "limit")


@dataclass(frozen=True)
class BatchInputs:
    """Kernel inputs of several runs of one kernel, stacked: row ``j`` of each array is run j.

    Build with :meth:`stack`; :meth:`group_key` tells which inputs may share a batch.
    """

    dt: float
    n_steps: int
    method: int
    sample_ratio: int
    saturation: int
    has_noise: bool
    law: str
    b: Float1D
    noise: Float2D
    z0: Float2D
    theta: Float2D
    kx: Float2D
    kr: Float1D
    Am: Float3D
    bm: Float2D
    Pb: Float2D
    gamma: Float3D
    law_params: Float2D
    limit: Float1D

    @staticmethod
    def group_key(inputs: KernelInputs) -> tuple[Any, ...]:
        """Inputs with equal keys can share a batch if their noise is also equal (same shared
        values and per-run shapes; the noise content is compared by :meth:`stack`)."""
        return (
            *(getattr(inputs, name) for name in _SHARED),
            inputs.b.tobytes(),
            inputs.noise.shape,
            *(np.shape(getattr(inputs, name)) for name in _PER_RUN),
        )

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
        per_run: dict[str, Any] = {
            name: np.ascontiguousarray(
                np.stack([np.asarray(getattr(item, name), dtype=np.float64) for item in inputs])
            )
            for name in _PER_RUN
        }
        return cls(
            **{name: getattr(first, name) for name in _SHARED},
            b=first.b,
            noise=first.noise,
            **per_run,
        )

    def __len__(self) -> int:
        return int(self.z0.shape[0])

    def rows(self, start: int, stop: int) -> BatchInputs:
        """Runs ``start:stop`` (for chunks)."""
        rows: dict[str, Any] = {
            name: np.ascontiguousarray(getattr(self, name)[start:stop]) for name in _PER_RUN
        }
        return replace(self, **rows)

    def arguments(self) -> tuple[Any, ...]:
        """Positional arguments of the kernel's ``run_batch`` before the output buffers."""
        return (
            self.dt,
            self.n_steps,
            self.method,
            self.sample_ratio,
            self.z0,
            self.theta,
            self.kx,
            self.kr,
            self.Am,
            self.bm,
            self.b,
            self.Pb,
            self.gamma,
            self.law_params,
            self.limit,
            self.saturation,
            self.noise,
            self.has_noise,
        )


@dataclass(frozen=True)
class BatchRun:
    """Output of :func:`run_batch`: one row per run.

    Attributes
    ----------
    final : ndarray, shape (R, 2n + p)
        Final ``[x, xm, thetahat]`` (NaN for a run that went non-finite).
    metrics : ndarray, shape (R, N_METRICS)
        The kernel's accumulated metric vectors.
    status : ndarray of int64, shape (R, 2)
        ``[-1, -1]`` for a run that stayed finite, else ``[step, signal index]``.
    """

    final: Float2D
    metrics: Float2D
    status: Int2D

    def __len__(self) -> int:
        return int(self.final.shape[0])

    def ok(self, j: int) -> bool:
        """Whether run ``j`` stayed finite to the end."""
        return bool(self.status[j, 0] < 0)


def run_batch(
    kernel: ModuleType,
    batch: BatchInputs,
    *,
    threads: int | None = None,
    parallel: bool = True,
) -> BatchRun:
    """Run every row of ``batch``: numba ``prange`` over runs (``kernel.run_batch``).

    Parameters
    ----------
    kernel : module
        From :func:`kernel_for` (or :func:`~mrac_analysis.simulation.codegen.load_kernel`),
        bound to ``batch.law``.
    batch : BatchInputs
    threads : int, optional
        numba threads for this call (default: numba's current setting; capped at
        ``NUMBA_NUM_THREADS``).
    parallel : bool
        False runs on the calling thread without numba's threading layer
        (``kernel.run_many``), for callers that are parallel themselves (Dask worker threads).

    Results do not depend on ``threads`` or ``parallel``. ``batch`` is checked by
    :func:`check_inputs`.
    """
    check_inputs(kernel, batch)
    count, m = batch.z0.shape
    final = np.empty((count, m))
    metrics = np.zeros((count, kernel.N_METRICS))
    status = np.zeros((count, 2), dtype=np.int64)
    if not parallel:
        kernel.run_many(*batch.arguments(), final, metrics, status)
        return BatchRun(final=final, metrics=metrics, status=status)
    import numba

    previous = numba.get_num_threads()
    if threads is not None:
        most = int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]
        numba.set_num_threads(max(1, min(int(threads), most)))
    try:
        kernel.run_batch(*batch.arguments(), final, metrics, status)
    finally:
        numba.set_num_threads(previous)
    return BatchRun(final=final, metrics=metrics, status=status)


def batch_metrics(
    kernel: ModuleType, batch: BatchInputs, result: BatchRun, j: int, *, t_final: float
) -> RunMetrics:
    """:class:`RunMetrics` of run ``j`` of a finished batch (equal to a single run's)."""
    n = batch.kx.shape[1]
    final = result.final[j]
    return metrics_from_kernel(
        kernel,
        result.metrics[j],
        final_error=float(np.linalg.norm(final[:n] - final[n : 2 * n])),
        final_theta_hat=final[2 * n :],
        theta=batch.theta[j],
        t_final=t_final,
    )


def batch_status(design: Design, result: BatchRun, j: int) -> str:
    """``"ok"`` or ``"non-finite at t=... (signal)"`` for run ``j`` (the text of run rows)."""
    if result.ok(j):
        return "ok"
    error = _nonfinite(design, int(result.status[j, 0]), int(result.status[j, 1]))
    return f"non-finite at t={error.time:.6g} ({error.signal})"
