"""The concurrent-learning law's packed options and state, described once.

``params`` (:func:`pack_params`): ``[stack_size, gamma_c, xdot (0 estimated, 1 exact), novelty,
delay, n, bound, off_S, off_v, off_last, off_stack, off_ring, off_work, direct]`` then the model
from :data:`P_MODEL` on. Known input gain: ``A`` (row-major, ``n x n``), ``b^+`` (``n``), the
oracle's ``theta`` (``p``). Direct form: ``Am``, ``b^+``, the oracle's ideal estimate ``w*``
(``p``), then ``b^+ bm``, the oracle's ``Lambda``, ``gamma_mu`` and the index of ``-r`` in the
regressor.

``state`` (:class:`StateLayout`): a header ``[count, samples seen, ring head, events,
lambda_min(S), time of the last event, mu]``, then ``S = sum psi_j psi_j^T`` (``q x q``),
``v = sum psi_j Delta_j``, the last candidate's ``psi``, the stack (``stack_size`` rows of
``[psi_j (q), Delta_j, t_j]``), the ring of past samples (``width`` rows of ``[t, u, h,
x (n), phi (p)]``) and a ``q x q`` work matrix. The stack vector ``psi`` is ``phi``
(``q = p``) with a known input gain and ``[phi; -y]`` (``q = p + 1``) in the direct form.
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
    H_MU,
    HEADER,
)


@dataclass(frozen=True)
class StateLayout:
    """Offsets of the law's state for ``n`` states, ``p`` parameters, a stack of ``size``
    points and a ring of ``width`` samples (``2 delay + 1``, or 1 for exact derivatives);
    ``extra`` is 1 in the direct form (the stack vector carries ``-y`` after ``phi``)."""

    n: int
    p: int
    size: int
    width: int
    extra: int = 0

    @property
    def q(self) -> int:
        """Length of a stack vector ``psi``."""
        return self.p + self.extra

    @property
    def s(self) -> int:
        return HEADER

    @property
    def v(self) -> int:
        return self.s + self.q * self.q

    @property
    def last(self) -> int:
        return self.v + self.q

    @property
    def stack(self) -> int:
        return self.last + self.q

    @property
    def ring(self) -> int:
        return self.stack + self.size * (self.q + 2)

    @property
    def work(self) -> int:
        return self.ring + self.width * (self.n + self.p + 3)

    @property
    def total(self) -> int:
        return self.work + self.q * self.q

    def view(self, state: Float1D) -> StackView:
        """The stack held in ``state``, as arrays (copies)."""
        count = int(state[H_COUNT])
        q = self.q
        rows = state[self.stack : self.ring].reshape(self.size, q + 2)[:count]
        return StackView(
            phi=rows[:, :q].copy(),
            delta=rows[:, q].copy(),
            t=rows[:, q + 1].copy(),
            S=state[self.s : self.v].reshape(q, q).copy(),
            v=state[self.v : self.last].copy(),
            lambda_min=float(state[H_LAMBDA]),
            events=int(state[H_EVENTS]),
            mu=float(state[H_MU]),
        )


@dataclass(frozen=True)
class StackView:
    """A history stack: its points ``phi`` (count x q: the stack vectors ``psi``), ``delta``,
    the times they were sampled ``t``, the sums ``S``, ``v`` the law keeps, its ``lambda_min``,
    the number of events and ``mu`` (the direct form's estimate of ``1/Lambda``; 0 otherwise)."""

    phi: Float2D
    delta: Float1D
    t: Float1D
    S: Float2D
    v: Float1D
    lambda_min: float
    events: int
    mu: float = 0.0


def pack_params(
    layout: StateLayout,
    *,
    gamma_c: float,
    exact: bool,
    novelty: float,
    delay: int,
    bound: float,
    model: Float1D,
    direct: bool = False,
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
        1.0 if direct else 0.0,
    ]
    return np.concatenate([np.array(head, dtype=np.float64), np.asarray(model, np.float64)])
