"""Concurrent learning: the gradient law plus a history stack of recorded data (Chowdhary &
Johnson 2010, 2011), for the known-input-gain (lesson) form.

    thetahat_dot = Gamma (phi(x) e^T P b - gamma_c sum_j phi_j eps_j),
    eps_j = thetahat^T phi_j - Delta_j,   Delta_j = b^+ (xdot_j - A x_j - b u_j)

(``A``, ``b`` the plant's known part, ``h = 0``): the recorded model error ``Delta_j`` equals
``theta^T phi_j`` when ``xdot_j`` is exact, so the stack term is ``-gamma_c Gamma S thetatilde``
with ``S = sum_j phi_j phi_j^T``, and ``lambda_min(S) > 0`` (the rank condition) makes
``thetatilde`` converge exponentially without persistent excitation.

The stack lives in the law's own state (:mod:`mrac_analysis.laws.concurrent_state` has its
layout), updated in ``post_step`` once per estimator step from the sample the controller saw
(measured, noisy ``x``, the applied ``u`` and ``phi(x)``):

* ``xdot = "estimated"`` (default): ``xdot_j`` from measured states only, the slope of the
  least-squares line through the ``2 d + 1`` samples around ``t_j`` (the derivative of the
  Savitzky-Golay quadratic smoother, exact for quadratics), so a point enters the stack ``d``
  estimator steps (``delay``) after it was sampled; noise of standard deviation ``s`` reaches
  ``xdot`` as ``s sqrt(3 / (d (d + 1) (2 d + 1))) / step``.
* ``xdot = "exact"``: an oracle for what-if studies: ``Delta_j = theta^T phi(x_j)`` from the
  true ``theta`` (equal to the plant's derivative put through the formula above).

A sample is a candidate when its regressor differs from the last candidate's by at least
``novelty`` (relative: ``||phi - phi_last|| >= novelty ||phi||``). While the stack has room the
candidate is added; when it is full, the candidate replaces the point whose replacement
maximises ``lambda_min(S)`` (the square of the stack matrix's minimum singular value), and only if
that exceeds the current ``lambda_min`` (Chowdhary & Johnson 2011's singular-value-maximising
algorithm), so ``lambda_min(S)`` never decreases. ``bound`` adds the exact projection onto the ball
``||thetahat|| <= bound`` after every step (projection's ``method = "exact"``).

``lambda_min`` is computed by cyclic Jacobi rotations written into ``post_step`` itself (the
kernel compiles a law function with the shared helpers only, and numba's LAPACK bindings would
add scipy's to every compile).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from .._typing import Float1D
from ..exceptions import ScenarioError
from ._kernels import LawContext, gamma_phi
from .base import AdaptiveLaw, LawSymbols
from .concurrent_state import (
    H_COUNT,
    H_EVENTS,
    H_HEAD,
    H_LAMBDA,
    H_LAST_EVENT,
    H_SEEN,
    P_BOUND,
    P_D,
    P_GC,
    P_MODE,
    P_MODEL,
    P_N,
    P_NOV,
    P_OFF_LAST,
    P_OFF_RING,
    P_OFF_S,
    P_OFF_STACK,
    P_OFF_V,
    P_OFF_WORK,
    P_STACK,
    StateLayout,
    pack_params,
)
from .options import CHOICE, NONNEGATIVE, POSITIVE, Option

if TYPE_CHECKING:
    import sympy

    from ..matched_plant import MatchedPlant

__all__ = ["ConcurrentLearning", "concurrent_post_step", "concurrent_update"]

_EXACT = 1.0
_JACOBI_SWEEPS = 30


def concurrent_update(ctx: LawContext, out: Float1D) -> None:
    """``out = Gamma (phi sigma - gamma_c (S thetahat - v))`` with ``S = sum phi_j phi_j^T`` and
    ``v = sum phi_j Delta_j`` kept in the state (so ``S thetahat - v = sum phi_j eps_j``)."""
    gamma_phi(ctx.gamma, ctx.phi, ctx.sigma, out)
    st = ctx.state
    if st.shape[0] == 0 or st[H_COUNT] == 0.0:
        return
    params, theta_hat, gamma = ctx.params, ctx.theta_hat, ctx.gamma
    p = theta_hat.shape[0]
    gc = params[P_GC]
    off_s = int(params[P_OFF_S])
    off_v = int(params[P_OFF_V])
    for i in range(p):
        acc = 0.0
        for k in range(p):
            w = -st[off_v + k]
            for j in range(p):
                w += st[off_s + k * p + j] * theta_hat[j]
            acc += gamma[i, k] * w
        out[i] -= gc * acc


def concurrent_post_step(ctx: LawContext) -> None:
    """Record the sample, offer the (delayed) candidate to the stack, then project (``bound``)."""
    st = ctx.state
    params = ctx.params
    n = int(params[P_N])
    if st.shape[0] == 0 or n == 0:
        return
    theta_hat = ctx.theta_hat
    p = theta_hat.shape[0]
    x, phi = ctx.x, ctx.phi
    size = int(params[P_STACK])
    d = int(params[P_D])
    exact = params[P_MODE] == _EXACT
    width = 1 if exact else 2 * d + 1
    row_len = n + p + 2
    off_s = int(params[P_OFF_S])
    off_v = int(params[P_OFF_V])
    off_last = int(params[P_OFF_LAST])
    off_stack = int(params[P_OFF_STACK])
    off_ring = int(params[P_OFF_RING])
    off_work = int(params[P_OFF_WORK])
    # The ring of past samples: [t, u, x (n), phi (p)] per row, the newest at H_HEAD.
    head = int(st[H_HEAD])
    head = head + 1 if head + 1 < width else 0
    if st[H_SEEN] == 0.0:
        head = 0
    st[H_HEAD] = head
    row = off_ring + head * row_len
    st[row] = ctx.t
    st[row + 1] = ctx.u
    for i in range(n):
        st[row + 2 + i] = x[i]
    for j in range(p):
        st[row + 2 + n + j] = phi[j]
    if st[H_SEEN] < width:
        st[H_SEEN] += 1.0
    if st[H_SEEN] >= width:
        # The candidate: the middle row (d steps old; the newest with exact derivatives).
        mid = head - (width // 2)
        if mid < 0:
            mid += width
        crow = off_ring + mid * row_len
        norm2 = 0.0
        diff2 = 0.0
        for j in range(p):
            f = st[crow + 2 + n + j]
            norm2 += f * f
            dv = f - st[off_last + j]
            diff2 += dv * dv
        nov = params[P_NOV]
        if norm2 > 0.0 and (st[H_EVENTS] == 0.0 or diff2 >= nov * nov * norm2):
            for j in range(p):
                st[off_last + j] = st[crow + 2 + n + j]
            delta = 0.0
            off_a = P_MODEL
            off_b = P_MODEL + n * n
            off_th = off_b + n
            if exact:
                for j in range(p):
                    delta += params[off_th + j] * st[crow + 2 + n + j]
            else:
                # Least-squares slope over the window, centred on the candidate.
                t0 = st[off_ring + (mid - d + width) % width * row_len]
                t1 = st[off_ring + (mid + d) % width * row_len]
                step = (t1 - t0) / (2.0 * d)
                denom = 0.0
                for m in range(1, d + 1):
                    denom += 2.0 * m * m
                for i in range(n):
                    slope = 0.0
                    for m in range(1, d + 1):
                        up = off_ring + (mid + m) % width * row_len
                        down = off_ring + (mid - m + width) % width * row_len
                        slope += m * (st[up + 2 + i] - st[down + 2 + i])
                    xdot = slope / (denom * step)
                    for q in range(n):
                        xdot -= params[off_a + i * n + q] * st[crow + 2 + q]
                    delta += params[off_b + i] * xdot
                delta -= st[crow + 1]
            count = int(st[H_COUNT])
            slot = -1
            lam_best = st[H_LAMBDA]
            if count < size:
                slot = count
            else:
                # Try every replacement: S - phi_k phi_k^T + phi_c phi_c^T, keep the best.
                for k in range(size):
                    krow = off_stack + k * (p + 2)
                    for a in range(p):
                        for c in range(p):
                            st[off_work + a * p + c] = (
                                st[off_s + a * p + c]
                                - st[krow + a] * st[krow + c]
                                + st[crow + 2 + n + a] * st[crow + 2 + n + c]
                            )
                    for _ in range(_JACOBI_SWEEPS):
                        off = 0.0
                        scale = 0.0
                        for a in range(p):
                            scale += abs(st[off_work + a * p + a])
                            for c in range(a + 1, p):
                                off += abs(st[off_work + a * p + c])
                        if off <= 1e-15 * scale or off == 0.0:
                            break
                        for a in range(p - 1):
                            for c in range(a + 1, p):
                                apq = st[off_work + a * p + c]
                                if apq == 0.0:
                                    continue
                                tau = (st[off_work + c * p + c] - st[off_work + a * p + a]) / (
                                    2.0 * apq
                                )
                                t = 1.0 / (abs(tau) + math.sqrt(1.0 + tau * tau))
                                if tau < 0.0:
                                    t = -t
                                cs = 1.0 / math.sqrt(1.0 + t * t)
                                sn = t * cs
                                for q in range(p):
                                    akp = st[off_work + q * p + a]
                                    akq = st[off_work + q * p + c]
                                    st[off_work + q * p + a] = cs * akp - sn * akq
                                    st[off_work + q * p + c] = sn * akp + cs * akq
                                for q in range(p):
                                    apk = st[off_work + a * p + q]
                                    aqk = st[off_work + c * p + q]
                                    st[off_work + a * p + q] = cs * apk - sn * aqk
                                    st[off_work + c * p + q] = sn * apk + cs * aqk
                    lam = st[off_work]
                    for a in range(1, p):
                        if st[off_work + a * p + a] < lam:
                            lam = st[off_work + a * p + a]
                    if lam > lam_best:
                        lam_best = lam
                        slot = k
            if slot >= 0:
                srow = off_stack + slot * (p + 2)
                if slot < count:
                    for a in range(p):
                        st[off_v + a] -= st[srow + a] * st[srow + p]
                        for c in range(p):
                            st[off_s + a * p + c] -= st[srow + a] * st[srow + c]
                for a in range(p):
                    st[srow + a] = st[crow + 2 + n + a]
                st[srow + p] = delta
                st[srow + p + 1] = st[crow]
                for a in range(p):
                    st[off_v + a] += st[srow + a] * delta
                    for c in range(p):
                        st[off_s + a * p + c] += st[srow + a] * st[srow + c]
                if slot == count:
                    st[H_COUNT] = count + 1.0
                st[H_EVENTS] += 1.0
                st[H_LAST_EVENT] = st[crow]
                if count + 1 >= p or slot < count:
                    # lambda_min of the new S (the same Jacobi sweeps, on a copy).
                    for a in range(p * p):
                        st[off_work + a] = st[off_s + a]
                    for _ in range(_JACOBI_SWEEPS):
                        off = 0.0
                        scale = 0.0
                        for a in range(p):
                            scale += abs(st[off_work + a * p + a])
                            for c in range(a + 1, p):
                                off += abs(st[off_work + a * p + c])
                        if off <= 1e-15 * scale or off == 0.0:
                            break
                        for a in range(p - 1):
                            for c in range(a + 1, p):
                                apq = st[off_work + a * p + c]
                                if apq == 0.0:
                                    continue
                                tau = (st[off_work + c * p + c] - st[off_work + a * p + a]) / (
                                    2.0 * apq
                                )
                                t = 1.0 / (abs(tau) + math.sqrt(1.0 + tau * tau))
                                if tau < 0.0:
                                    t = -t
                                cs = 1.0 / math.sqrt(1.0 + t * t)
                                sn = t * cs
                                for q in range(p):
                                    akp = st[off_work + q * p + a]
                                    akq = st[off_work + q * p + c]
                                    st[off_work + q * p + a] = cs * akp - sn * akq
                                    st[off_work + q * p + c] = sn * akp + cs * akq
                                for q in range(p):
                                    apk = st[off_work + a * p + q]
                                    aqk = st[off_work + c * p + q]
                                    st[off_work + a * p + q] = cs * apk - sn * aqk
                                    st[off_work + c * p + q] = sn * apk + cs * aqk
                    lam = st[off_work]
                    for a in range(1, p):
                        if st[off_work + a * p + a] < lam:
                            lam = st[off_work + a * p + a]
                    st[H_LAMBDA] = lam if lam > 0.0 else 0.0
    bound = params[P_BOUND]
    if bound > 0.0:
        norm2 = 0.0
        for j in range(p):
            norm2 += theta_hat[j] * theta_hat[j]
        norm = math.sqrt(norm2)
        if norm > bound:
            scale = bound / norm
            for j in range(p):
                theta_hat[j] *= scale


def _integer(name: str) -> Any:
    def check(values: Mapping[str, Any], law: str) -> None:
        value = values[name]
        if value != int(value):
            raise ScenarioError(
                f"adaptation.{name}: law '{law}' expects a whole number, got {value!r}"
            )

    return check


class ConcurrentLearning(AdaptiveLaw):
    """The gradient law plus a history stack (concurrent learning), known input gain only.

    Parameters
    ----------
    stack_size : int, optional
        Number of recorded points (default 20).
    gamma_c : float, optional
        Weight of the stack term relative to the instantaneous one (default 1: Chowdhary &
        Johnson's law, both terms under the same ``Gamma``); 0 gives the gradient law.
    xdot : {"estimated", "exact"}, optional
        Derivatives from measured states (default) or the oracle ``theta^T phi(x_j)``.
    novelty : float, optional
        Relative change of ``phi`` that makes a sample a candidate (default 0.1).
    delay : int, optional
        Half-width ``d`` of the derivative's least-squares window, in estimator steps
        (default 10: a point enters ``d`` steps after it was sampled).
    bound : float, optional
        Radius of an exact projection ball for the estimate (none by default).
    """

    name = "concurrent-learning"
    option_specs = (
        Option(
            "stack_size",
            "number of recorded points",
            POSITIVE,
            default=20.0,
            check=_integer("stack_size"),
        ),
        Option(
            "gamma_c",
            "weight of the stack term (Gamma_c = gamma_c Gamma; 0: the gradient law)",
            NONNEGATIVE,
            default=1.0,
        ),
        Option(
            "xdot",
            "derivative at a recorded point: from measured states, or the oracle "
            "theta^T phi(x_j) (what-if only)",
            CHOICE,
            default="estimated",
            choices=("estimated", "exact"),
        ),
        Option(
            "novelty",
            "relative change of phi that makes a sample a candidate",
            NONNEGATIVE,
            default=0.1,
        ),
        Option(
            "delay",
            "half-width d of the derivative's least-squares window (estimator "
            "steps; the delay before a point enters)",
            POSITIVE,
            default=10.0,
            check=_integer("delay"),
        ),
        Option(
            "bound", "radius of an exact projection ball ||thetahat|| <= bound (optional)", POSITIVE
        ),
    )
    guarantee = (
        "With exact derivatives and lambda_min(sum_j phi_j phi_j^T) = lambda_S > 0 from t0 on: "
        "e and thetatilde converge to 0 exponentially, V(t) <= V(t0) exp(-c (t - t0)) with "
        "c = min(lambda_min(Q)/lambda_max(P), 2 gamma_c lambda_S lambda_min(Gamma)), no "
        "persistent excitation needed; with derivative errors delta_j, to a ball of radius "
        "about ||sum_j phi_j delta_j|| / lambda_S."
    )
    reference = (
        "Chowdhary & Johnson, Concurrent learning for convergence in adaptive control without "
        "persistency of excitation, CDC 2010; Chowdhary & Johnson, A singular value maximizing "
        "data recording algorithm for concurrent learning, ACC 2011; Chowdhary, Yucelen, "
        "Mühlegg & Johnson, IJACSP 2013."
    )
    comparison = MappingProxyType({"gamma_c": 1.0})
    compared = False
    update = staticmethod(concurrent_update)
    post_step = staticmethod(concurrent_post_step)

    stack_size: float
    gamma_c: float
    xdot: str
    novelty: float
    delay: float
    bound: float | None

    _model: tuple[Float1D, Float1D, Float1D] | None = None

    @classmethod
    def examples(cls, n_parameters: int) -> tuple[dict[str, Any], ...]:
        return (
            {},
            {"xdot": "exact", "stack_size": 5, "novelty": 0.0},
            {"gamma_c": 0.5, "delay": 3, "bound": 4.0},
        )

    @classmethod
    def gradient_options(cls, n_parameters: int) -> tuple[dict[str, Any], ...]:
        """``gamma_c = 0``: the stack is kept but weighs nothing (``x - 0.0 == x``)."""
        return ({"gamma_c": 0.0},)

    def for_plant(self, plant: MatchedPlant) -> ConcurrentLearning:
        """The law bound to the plant's known part ``A``, ``b^+`` (and, for the oracle, the
        true ``theta``); refuses the direct form and a known term ``h``."""
        import copy

        if plant.is_direct:
            raise ScenarioError(
                "adaptation.law: law 'concurrent-learning' is for a known input gain (the "
                "lesson's form); this plant's input gain is unknown (the direct form)"
            )
        if not _is_zero(plant.h):
            raise ScenarioError(
                f"adaptation.law: law 'concurrent-learning' needs a plant without a known "
                f"matched term h(x) (this plant's h = {plant.h})"
            )
        b = np.asarray(plant.b, dtype=np.float64)
        b_pinv = b / float(b @ b)
        theta = np.asarray(plant.theta, dtype=np.float64)
        bound = copy.copy(self)
        bound._model = (np.asarray(plant.A, dtype=np.float64).reshape(-1), b_pinv, theta)
        return bound

    def check_initial(self, theta0: Any) -> None:
        """With ``bound``: the initial estimate must lie in the ball."""
        if self.bound is None:
            return
        norm = float(np.linalg.norm(np.asarray(theta0, dtype=np.float64)))
        if norm > self.bound:
            raise ScenarioError(
                f"adaptation.initial_estimate: has norm {norm:g}, outside the projection ball "
                f"of radius adaptation.bound = {self.bound:g}"
            )

    def layout(self, n_states: int, n_parameters: int) -> StateLayout:
        """Where each part of the state lives (:class:`StateLayout`)."""
        return StateLayout(
            n_states,
            n_parameters,
            int(self.stack_size),
            1 if self.xdot == "exact" else 2 * int(self.delay) + 1,
        )

    def state_size(self, n_states: int, n_parameters: int) -> int:
        return self.layout(n_states, n_parameters).total

    def pack(self, n_parameters: int) -> Float1D:
        """``[stack_size, gamma_c, xdot, novelty, delay, n, bound, offsets...]`` then ``A``
        (row-major), ``b^+`` and the oracle's ``theta`` (zeros for estimated derivatives);
        ``n = 0`` (a law not bound to a plant) makes ``post_step`` a no-op."""
        if self._model is None:
            n, a, b_pinv, theta = 0, np.zeros(0), np.zeros(0), np.zeros(n_parameters)
        else:
            a, b_pinv, theta = self._model
            n = b_pinv.shape[0]
        if self.xdot != "exact":
            theta = np.zeros(n_parameters)
        if theta.shape[0] != n_parameters:
            theta = np.zeros(n_parameters)
        return pack_params(
            self.layout(n, n_parameters),
            gamma_c=self.gamma_c,
            exact=self.xdot == "exact",
            novelty=self.novelty,
            delay=int(self.delay),
            bound=self.bound or 0.0,
            model=np.concatenate([a, b_pinv, theta]),
        )

    def rate(self, s: LawSymbols) -> sympy.Matrix:
        import sympy

        # The stack term sum_j phi_j (thetahat^T phi_j - Delta_j), named, not spelled out.
        stack = sympy.Matrix(
            [sympy.Function(f"CL_{i + 1}")(*s.theta_hat) for i in range(len(s.theta_hat))]
        )
        return s.gradient() - exact_gamma_c(self.gamma_c) * (s.gamma * stack)


def exact_gamma_c(value: float) -> sympy.Expr:
    from .base import exact

    return exact(value)


def _is_zero(expr: Any) -> bool:
    try:
        return bool(expr == 0) or bool(getattr(expr, "is_zero", False))
    except TypeError:
        return False
