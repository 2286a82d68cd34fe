"""Run a design's compiled kernel and wrap the result as a :class:`Trajectory`.

Single runs (:func:`simulate`, :func:`run_raw`) record the trajectory; Monte Carlo batches
(:func:`~.batch.run_batch`) run many parameter sets of one kernel in parallel and keep only
metrics, final state and finiteness status. Both execute the same compiled closed loop.

The kernel's pieces live in their own modules (re-exported here, the documented home of this
API): :mod:`.signature` (its inputs and constants, described once), :mod:`.kernels` (which
kernel, ``P``), :mod:`.inputs` (packing and checking inputs), :mod:`.edits` (the sweep fast
path), :mod:`.batch` (batches).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np

from .._typing import Float1D, Float2D
from ..design import Design
from ..exceptions import (
    NonFiniteSimulationError,
    NumericalAccuracyWarning,
    UnreliableSimulationError,
)
from ..limits import recorded_samples
from ..stepsize import adaptation_messages, check_adaptation_step, check_modes
from .batch import BatchRun, batch_metrics, batch_status, run_batch
from .edits import edited_inputs
from .inputs import BatchInputs, KernelInputs, check_inputs, check_structure, kernel_inputs
from .kernels import (
    kernel_for,
    kernel_lyapunov_matrix,
    kernel_source_for,
    kernel_structure,
)
from .metrics import RunMetrics, metrics_from_kernel
from .signature import RUN_OUTPUTS
from .status import nonfinite_at, signal_names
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
    "nonfinite_at",
    "nonfinite_error",
    "run_batch",
    "run_kernel",
    "run_metrics",
    "run_raw",
    "signal_names",
    "simulate",
    "trajectory_from_raw",
]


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
    phi: Float2D | None = None  # phi(x) at the samples, when the kernel recorded it

    @property
    def ok(self) -> bool:
        """True when the run stayed finite to the end."""
        return self.failed_step < 0


def run_raw(design: Design, inputs: KernelInputs | None = None) -> RawRun:
    """Run the kernel once; never raises for a non-finite run (see :attr:`RawRun.ok`)."""
    args = kernel_inputs(design) if inputs is None else inputs
    if args.law != design.law.name:
        raise ValueError(f"inputs are for law {args.law!r}, the design uses {design.law.name!r}")
    n, w = design.plant.n_states, design.plant.channel_width
    return run_kernel(
        kernel_for(design),
        args,
        law_params_size=int(design.law.pack(w).shape[0]),
        law_state_size=int(design.law.state_size(n, w)),
    )


def run_kernel(
    kernel: ModuleType,
    args: KernelInputs,
    *,
    law_params_size: int | None = None,
    law_state_size: int | None = None,
) -> RawRun:
    """Call ``kernel.run`` with ``args`` (checked by :func:`check_inputs`) into freshly
    allocated record buffers."""
    check_inputs(kernel, args, law_params_size=law_params_size, law_state_size=law_state_size)
    n_rec = recorded_samples(args.n_steps, args.record_every)
    m = args.z0.shape[0]
    rec_t = np.empty(n_rec)
    rec_z = np.empty((n_rec, m))
    width = kernel.N_AUX * getattr(kernel, "N_INPUTS", 1)
    # A kernel that records phi (K_RECORD_PHI) writes it past the AUX_* columns: the regressor
    # it has just computed, saving the trajectory a pass over the record.
    phi_columns = int(kernel.N_PARAMS) if getattr(kernel, "K_RECORD_PHI", False) else 0
    rec_aux = np.empty((n_rec, width + phi_columns))
    metrics = np.zeros(kernel.N_METRICS)
    status = np.zeros(2, dtype=np.int64)
    buffers = {"rec_t": rec_t, "rec_z": rec_z, "rec_aux": rec_aux, "metrics": metrics}
    buffers["status"] = status
    count = kernel.run(*args.arguments(), *(buffers[name] for name in RUN_OUTPUTS))
    return RawRun(
        kernel=kernel,
        t=rec_t[:count],
        z=rec_z[:count],
        aux=rec_aux[:count, :width],
        metrics=metrics,
        failed_step=int(status[0]),
        failed_signal=int(status[1]),
        phi=np.ascontiguousarray(rec_aux[:count, width:]) if phi_columns else None,
    )


def run_metrics(design: Design, raw: RawRun, theta: Float1D | None = None) -> RunMetrics:
    """Metrics of a finished run (``theta``: the true parameters it ran with, if overridden)."""
    n, p = design.plant.n_states, design.plant.n_parameters
    final = raw.z[-1]
    return metrics_from_kernel(
        raw.kernel,
        raw.metrics,
        final_error=float(np.linalg.norm(final[:n] - final[n : 2 * n])),
        final_theta_hat=final[2 * n : 2 * n + p],
        theta=design.plant.theta if theta is None else np.asarray(theta, dtype=float),
        t_final=design.simulation.t_final,
    )


def nonfinite_error(design: Design, raw: RawRun) -> NonFiniteSimulationError:
    """The error describing a failed run: time and first non-finite signal."""
    return nonfinite_at(design, raw.failed_step, raw.failed_signal)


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
            trajectory.estimates * trajectory.estimates, axis=1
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
        design.plant.input_column,
        kernel_lyapunov_matrix(design) @ design.plant.sigma_direction,
        design.gamma[: design.plant.channel_width, : design.plant.channel_width],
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
    if design.plant.n_inputs > 1:
        return _inputs_trajectory(design, raw)
    phi = raw.phi
    if phi is None:
        x = np.ascontiguousarray(raw.z[:, :n])
        phi = np.empty((x.shape[0], p))
        r = raw.aux[:, k.AUX_R]
        k.regressor_samples(x, np.ascontiguousarray(r), np.ascontiguousarray(raw.t), phi)
    plant = design.plant
    estimate = raw.z[:, 2 * n : 2 * n + p]
    direct: dict[str, Any] = {}
    theta_hat, theta = estimate, plant.theta.copy()
    if plant.is_direct:
        _, start, stop = plant.block("theta")
        _, kx_start, kx_stop = plant.block("kx")
        kr = plant.block("kr")[1]
        theta_hat, theta = estimate[:, start:stop], plant.theta[start:stop].copy()
        direct = {
            "kx_hat": estimate[:, kx_start:kx_stop],
            "kr_hat": estimate[:, kr],
            "estimate": estimate,
            "ideal": plant.theta.copy(),
            "estimate_names": plant.parameter_names,
            "gain_scale": abs(plant.Lambda),
        }
    return Trajectory(
        t=raw.t,
        x=raw.z[:, :n],
        xm=raw.z[:, n : 2 * n],
        theta_hat=theta_hat,
        u=raw.aux[:, k.AUX_U],
        u_command=raw.aux[:, k.AUX_U_CMD],
        r=raw.aux[:, k.AUX_R],
        sigma=raw.aux[:, k.AUX_SIGMA],
        phi=phi,
        theta=theta,
        P=kernel_lyapunov_matrix(design),
        gamma=design.gamma,
        Q=design.Q,
        state_names=design.plant.state_names,
        parameter_names=plant.theta_names,
        metrics_=run_metrics(design, raw),
        scenario=design.name,
        law=design.law.describe(),
        **direct,
    )


def _inputs_trajectory(design: Design, raw: RawRun) -> Trajectory:
    """:func:`trajectory_from_raw` with several inputs: the record's ``AUX_*`` blocks of one
    column per input, the estimate of input ``c`` in block ``c`` (see :class:`Trajectory`)."""
    plant = design.plant
    n, m, w, k = plant.n_states, plant.n_inputs, plant.channel_width, plant.n_theta
    kernel = raw.kernel
    N = raw.t.shape[0]

    def aux(column: int) -> Float2D:
        return np.ascontiguousarray(raw.aux[:, column * m : (column + 1) * m])

    x = np.ascontiguousarray(raw.z[:, :n])
    r = aux(kernel.AUX_R)
    phi = np.empty((N, w))
    kernel.regressor_samples(x, r, np.ascontiguousarray(raw.t), phi)
    estimate = raw.z[:, 2 * n : 2 * n + w * m]
    blocks = estimate.reshape(N, m, w)
    _, x0, x1 = plant.block("kx")
    _, r0, r1 = plant.block("kr")
    theta_names = tuple(name for c in range(m) for name in plant.parameter_names[c * w : c * w + k])
    ideal = plant.theta.reshape(m, w)
    return Trajectory(
        t=raw.t,
        x=raw.z[:, :n],
        xm=raw.z[:, n : 2 * n],
        theta_hat=blocks[:, :, :k].reshape(N, m * k),
        u=aux(kernel.AUX_U),
        u_command=aux(kernel.AUX_U_CMD),
        r=r,
        sigma=aux(kernel.AUX_SIGMA),
        phi=phi,
        theta=ideal[:, :k].reshape(-1).copy(),
        P=kernel_lyapunov_matrix(design),
        gamma=design.gamma,
        Q=design.Q,
        state_names=plant.state_names,
        parameter_names=theta_names,
        metrics_=run_metrics(design, raw),
        scenario=design.name,
        law=design.law.describe(),
        kx_hat=np.ascontiguousarray(blocks[:, :, x0:x1].transpose(0, 2, 1)),
        kr_hat=np.ascontiguousarray(blocks[:, :, r0:r1].transpose(0, 2, 1)),
        estimate=estimate,
        ideal=plant.theta.copy(),
        estimate_names=plant.parameter_names,
        gain_scale=np.repeat(np.abs(np.asarray(plant.Lambda, dtype=np.float64)), w),
        n_inputs=m,
    )
