"""What the concurrent-learning law kept, and when: its history stack replayed from the record.

The kernel keeps the law's state to itself (only ``[x, xm, thetahat]`` and the ``AUX_*`` signals
are recorded). The stack depends only on the samples the law's ``post_step`` saw (the measured
``x``, the applied ``u``, ``phi(x)``), never on the estimate, so running the same ``post_step``
(plain Python, the code the kernel compiles) over those samples rebuilds the state step by step:
the stack, ``lambda_min(S)`` and every event. The samples are rebuilt from a record of every step
(``record_every = 1``, re-simulated when the run was decimated) and the kernel's own noise
array; with the sampled estimator the control the law saw (computed before the sample's update)
is ``u_cmd`` plus the update's change ``(thetahat_k - thetahat_{k-1})^T phi_k``, saturated.
``tests/test_concurrent_learning.py`` checks the replay against the recorded estimate (the rate
it implies matches the recorded ``thetahat`` differences).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .._typing import Float1D, Float2D

if TYPE_CHECKING:
    from ..design import Design
    from ..laws.concurrent_state import StackView
    from ..simulation import Trajectory

__all__ = ["StackEvent", "StackHistory", "stack_history"]


@dataclass(frozen=True)
class StackEvent:
    """One change of the stack: at time ``t`` the point sampled at ``sampled`` entered
    ``slot`` (replacing the point sampled at ``replaced``, NaN while the stack filled)."""

    t: float
    sampled: float
    slot: int
    phi: Float1D
    delta: float
    replaced: float
    lambda_min: float


@dataclass(frozen=True)
class StackHistory:
    """The stack over a run: at every estimator step ``t``, the number of points ``count`` and
    ``lambda_min`` of ``S = sum psi_j psi_j^T``; the ``events``, the final ``stack`` and the
    ``S`` and ``v = sum psi_j Delta_j`` after each event (``S_events``, ``v_events``); in the
    direct form ``mu`` (the estimate of ``1/Lambda``) at every step, else None."""

    t: Float1D
    count: Float1D
    lambda_min: Float1D
    events: tuple[StackEvent, ...]
    stack: StackView
    S_events: Float2D
    v_events: Float2D
    oracle: bool
    mu: Float1D | None = None

    def S_at(self, time: float) -> Float2D:
        """``S`` as it was at ``time`` (zeros before the first event)."""
        times = np.array([ev.t for ev in self.events])
        k = int(np.searchsorted(times, time, side="right")) - 1
        p = self.stack.S.shape[0]
        return np.zeros((p, p)) if k < 0 else self.S_events[k]


def stack_history(design: Design, run: Trajectory | None = None) -> StackHistory:
    """Replay the concurrent-learning law of ``design`` over ``run`` (module docstring).

    ``run`` must be ``design``'s own run; it is simulated again with ``record_every = 1`` when
    it is None or decimated.
    """
    from ..laws._kernels import LawContext
    from ..laws.concurrent import ConcurrentLearning
    from ..laws.concurrent_kernels import H_COUNT, H_EVENTS, H_LAMBDA, H_MU
    from ..scenario_build import design_with
    from ..simulation import simulate
    from ..simulation.inputs import kernel_inputs
    from ..simulation.kernels import kernel_for

    law = design.law
    if not isinstance(law, ConcurrentLearning):
        raise ValueError(
            f"stack_history: the design's law is {law.name!r}, not concurrent-learning"
        )
    settings = design.simulation
    if run is None or settings.record_every != 1:
        design = design_with(design, {"simulation.record_every": 1})
        law = design.law
        assert isinstance(law, ConcurrentLearning)
        run = simulate(design)
    n, p = design.plant.n_states, design.plant.n_parameters
    inputs = kernel_inputs(design)
    kernel = kernel_for(design)
    noise = inputs.noise if inputs.has_noise else np.zeros((run.t.shape[0], n))
    x_seen = np.ascontiguousarray(run.x + noise[: run.t.shape[0]])
    phi = np.empty((x_seen.shape[0], p))
    r_c, t_c = np.ascontiguousarray(run.r), np.ascontiguousarray(run.t)
    kernel.regressor_samples(x_seen, r_c, t_c, phi)
    h = np.zeros((x_seen.shape[0], 1))
    if design.plant.h != 0:  # one input (the law refuses several): h is one expression
        kernel.known_terms(x_seen, r_c, t_c, h)
    params = law.pack(p)
    post_step = _compiled_post_step()
    layout = law.layout(n, p)
    state = law.initial_state(n, p)
    sampled = settings.method == "sampled"
    ratio = int(settings.sample_ratio) if sampled else 1
    limit = np.inf if design.actuator.limit is None else float(design.actuator.limit)
    step = settings.dt * ratio
    steps = range(0, run.t.shape[0], ratio) if sampled else range(run.t.shape[0] - 1)
    times, counts, lams, mus = [], [], [], []
    events: list[StackEvent] = []
    s_events: list[Float2D] = []
    v_events: list[Float1D] = []
    theta_prev = design.initial_estimate
    errors = run.e
    estimates = run.estimates
    lo, hi = layout.stack, layout.ring
    no_filter = np.zeros(0)
    for k in steps:
        theta_k = estimates[k]
        if sampled:
            u_cmd = run.u_command[k] + float((theta_k - theta_prev) @ phi[k])
            u = min(max(u_cmd, -limit), limit)
            theta_prev = theta_k
            if design.actuator.mode == "freeze" and u != u_cmd:
                continue
        else:
            u = float(run.u[k])
        before = state[H_EVENTS]
        before_count = state[H_COUNT]
        rows = state[lo:hi].copy()
        ctx = LawContext(
            float(run.t[k]), x_seen[k], float(run.r[k]), u, errors[k], float(run.sigma[k]),
            phi[k], theta_k.copy(), state, design.gamma, params, step, no_filter, float(h[k, 0]),
        )  # fmt: skip
        post_step(ctx)
        if state[H_EVENTS] != before:
            new = layout.view(state)
            old = rows.reshape(layout.size, layout.q + 2)[: int(before_count)]
            slot = _changed_slot(old, new)
            replaced = float(old[slot, layout.q + 1]) if slot < old.shape[0] else float("nan")
            events.append(
                StackEvent(
                    t=float(run.t[k]),
                    sampled=float(new.t[slot]),
                    slot=slot,
                    phi=new.phi[slot].copy(),
                    delta=float(new.delta[slot]),
                    replaced=replaced,
                    lambda_min=float(state[H_LAMBDA]),
                )
            )
            s_events.append(new.S)
            v_events.append(new.v)
        times.append(float(run.t[k]))
        counts.append(float(state[H_COUNT]))
        lams.append(float(state[H_LAMBDA]))
        mus.append(float(state[H_MU]))
    return StackHistory(
        t=np.array(times),
        count=np.array(counts),
        lambda_min=np.array(lams),
        events=tuple(events),
        stack=layout.view(state),
        S_events=np.array(s_events).reshape(len(s_events), layout.q, layout.q),
        v_events=np.array(v_events).reshape(len(v_events), layout.q),
        oracle=law.xdot == "exact",
        mu=np.array(mus) if layout.extra else None,
    )


def _compiled_post_step() -> Any:
    """The law's ``post_step`` compiled by numba (as the kernel compiles it, not inlined), or
    the plain Python function when numba is missing: the same code either way."""
    from ..laws.concurrent_kernels import concurrent_post_step

    global _POST_STEP
    if _POST_STEP is None:
        try:
            from ..laws._kernels import jit_law_function

            _POST_STEP = jit_law_function(concurrent_post_step, inline=False, cache=True)
        except ImportError:  # pragma: no cover - numba is a dependency
            _POST_STEP = concurrent_post_step
    return _POST_STEP


_POST_STEP: Any = None


def _changed_slot(old: Float2D, new: StackView) -> int:
    """The slot an event wrote: the new one while filling, else the one whose row changed."""
    if new.t.shape[0] > old.shape[0]:
        return new.t.shape[0] - 1
    p = new.phi.shape[1]
    changed = np.flatnonzero((new.t != old[:, p + 1]) | np.any(new.phi != old[:, :p], axis=1))
    return int(changed[0]) if changed.size else 0
