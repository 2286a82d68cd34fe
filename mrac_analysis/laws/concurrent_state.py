"""The concurrent-learning law's packed options and state, described once.

``params`` (:func:`pack_params`): ``[stack_size, gamma_c, xdot (0 estimated, 1 exact), novelty,
delay, n, bound, off_S, off_v, off_last, off_stack, off_ring, off_work]`` then the model from
:data:`P_MODEL` on: ``A`` (row-major, ``n x n``), ``b^+`` (``n``), the oracle's ``theta`` (``p``).

``state`` (:class:`StateLayout`): a header ``[count, samples seen, ring head, events,
lambda_min(S), time of the last event]``, then ``S = sum phi_j phi_j^T`` (``p x p``),
``v = sum phi_j Delta_j``, the last candidate's ``phi``, the stack (``stack_size`` rows of
``[phi_j (p), Delta_j, t_j]``), the ring of past samples (``width`` rows of ``[t, u, x (n),
phi (p)]``) and a ``p x p`` work matrix.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._typing import Float1D, Float2D

__all__ = ["StackView", "StateLayout", "pack_params"]

from .concurrent_kernels import (
    H_COUNT,
    H_EVENTS,
    H_LAMBDA,
    HEADER,
)


@dataclass(frozen=True)
class StateLayout:
    """Offsets of the law's state for ``n`` states, ``p`` parameters, a stack of ``size``
    points and a ring of ``width`` samples (``2 delay + 1``, or 1 for exact derivatives)."""

    n: int
    p: int
    size: int
    width: int

    @property
    def s(self) -> int:
        return HEADER

    @property
    def v(self) -> int:
        return self.s + self.p * self.p

    @property
    def last(self) -> int:
        return self.v + self.p

    @property
    def stack(self) -> int:
        return self.last + self.p

    @property
    def ring(self) -> int:
        return self.stack + self.size * (self.p + 2)

    @property
    def work(self) -> int:
        return self.ring + self.width * (self.n + self.p + 2)

    @property
    def total(self) -> int:
        return self.work + self.p * self.p

    def view(self, state: Float1D) -> StackView:
        """The stack held in ``state``, as arrays (copies)."""
        count = int(state[H_COUNT])
        rows = state[self.stack : self.ring].reshape(self.size, self.p + 2)[:count]
        return StackView(
            phi=rows[:, : self.p].copy(),
            delta=rows[:, self.p].copy(),
            t=rows[:, self.p + 1].copy(),
            S=state[self.s : self.v].reshape(self.p, self.p).copy(),
            v=state[self.v : self.last].copy(),
            lambda_min=float(state[H_LAMBDA]),
            events=int(state[H_EVENTS]),
        )


@dataclass(frozen=True)
class StackView:
    """A history stack: its points ``phi`` (count x p), ``delta``, the times they were sampled
    ``t``, the sums ``S``, ``v`` the law keeps, its ``lambda_min`` and the number of events."""

    phi: Float2D
    delta: Float1D
    t: Float1D
    S: Float2D
    v: Float1D
    lambda_min: float
    events: int


def pack_params(
    layout: StateLayout,
    *,
    gamma_c: float,
    exact: bool,
    novelty: float,
    delay: int,
    bound: float,
    model: Float1D,
) -> Float1D:
    """The law's ``params`` vector (module docstring)."""
    head = [
        float(layout.size),
        float(gamma_c),
        1.0 if exact else 0.0,
        float(novelty),
        float(delay),
        float(layout.n),
        float(bound),
        float(layout.s),
        float(layout.v),
        float(layout.last),
        float(layout.stack),
        float(layout.ring),
        float(layout.work),
    ]
    return np.concatenate([np.array(head, dtype=np.float64), np.asarray(model, np.float64)])
