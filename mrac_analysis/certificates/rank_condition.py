"""The rank condition of concurrent learning, and the exponential rate it guarantees.

Concurrent learning (:mod:`mrac_analysis.laws.concurrent`) converges without persistent
excitation once its history stack is rich: ``lambda_S = lambda_min(S) > 0`` with
``S = sum_j phi_j phi_j^T`` (Chowdhary & Johnson 2010). With ``V = e^T P e +
thetatilde^T Gamma^-1 thetatilde`` and exact recorded model errors, the stack term adds
``-2 gamma_c thetatilde^T S thetatilde`` to the lesson's ``V_dot = -e^T Q e``, so from any time
``t0`` after which ``lambda_min(S) >= lambda_S``

    V(t) <= V(t0) exp(-c (t - t0)),   c = min(lambda_min(Q) / lambda_max(P),
                                             2 gamma_c lambda_S lambda_min(Gamma)),

and ``||thetatilde(t)|| <= sqrt(lambda_max(Gamma) V(t0)) exp(-c (t - t0) / 2)``: the guaranteed
rate of ``||thetatilde||`` is ``c / 2``. With derivative errors ``delta_j = Delta_j -
theta^T phi_j`` the stack term carries ``d = sum_j phi_j delta_j``; outside
``||thetatilde|| >= 2 ||d|| / lambda_S`` the same argument gives half the stack's share of ``c``,
so the estimate reaches the ball ``sqrt(cond(Gamma)) 2 ||d|| / lambda_S`` at that rate (``d`` is
read from the stack against the true ``theta``: an a-posteriori check a simulation can make).

In the direct form (:mod:`mrac_analysis.laws.concurrent`) the stack vectors are
``psi_j = [omega_j; -y_j]`` and the unknowns ``[w*; 1/Lambda]`` under
``blockdiag(Gamma, gamma_mu)``; ``V`` gains ``|Lambda| mutilde^2 / gamma_mu`` (``mu`` from the
replay) and the envelope is ``sqrt(lambda_max(Gamma_a) V(t0) / |Lambda|) exp(-c (t - t0) / 2)``.

The certificate replays the stack (:mod:`~mrac_analysis.certificates.stack_history`), re-checks
the law's own ``lambda_min`` (Jacobi rotations in the kernel) with numpy's ``eigvalsh`` and cvxpy
(``max a`` with ``S - a I >= 0``, Clarabel by default, like the PE certificate), finds the time
from which the condition holds (``lambda_min(S)`` never decreases: points are only added or
replaced by better ones), and checks the run against the bound. ``measured_rate`` is the
least-squares slope of ``log ||thetatilde||`` from ``holds_from`` until it first comes within 10
times its final value (the floor set by derivative errors, noise or rounding).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..exceptions import SolverError
from .base import Certificate
from .registry import CertificateKind, CertifyContext
from .stack_history import StackHistory, stack_history

if TYPE_CHECKING:
    from ..design import Design
    from ..simulation import Trajectory

__all__ = ["RANK_CONDITION", "RankConditionCertificate", "rank_condition_certificate"]

RANK_TOLERANCE = 1e-9
"""``lambda_min(S) > RANK_TOLERANCE lambda_max(S)``: the stack has full rank."""
AGREEMENT = 1e-6
"""Relative tolerance (of ``lambda_max(S)``) for the law's, numpy's and cvxpy's lambda_min."""
RATE_LEVEL = 0.5
"""The rate is certified from the first time ``lambda_min(S) >= RATE_LEVEL`` times its final
value (it holds for every later time, as ``lambda_min(S)`` never decreases)."""


@dataclass(frozen=True, kw_only=True)
class RankConditionCertificate(Certificate):
    """The rank condition of the stack over the run and the rate it implies.

    Attributes
    ----------
    rank_condition : bool
        ``lambda_min(S) > 0`` (relative :data:`RANK_TOLERANCE`) at the end of the run.
    lambda_min : float
        ``lambda_min(S)`` of the final stack (numpy).
    lambda_min_cvxpy : float or None
        The same by cvxpy (None when the cross-check did not run).
    holds_from : float or None
        Time the point that gave the stack full rank entered (None: never).
    rate_from : float or None
        Time from which ``lambda_min(S) >= RATE_LEVEL lambda_min(S_final)``.
    guaranteed_rate : float
        The rate ``c / 2`` of ``||thetatilde||`` (module docstring) from ``rate_from`` on; with
        estimated derivatives, valid outside ``ball``.
    measured_rate : float
        Fitted decay rate of ``||thetatilde||`` from ``holds_from`` (NaN: too few samples).
    ball : float
        Radius of the ball the derivative errors allow (0 for the oracle).
    bound_holds : bool
        ``||thetatilde(t)||`` stays below the guaranteed envelope (or the ball) from
        ``rate_from`` on.
    oracle : bool
        The stack's derivatives came from the oracle (``xdot = "exact"``).
    events, stack_size : int
        Stack changes over the run, and its size at the end.
    lambda_min_t, lambda_min_values : ndarray
        ``lambda_min(S)`` after each event (for plots).
    """

    rank_condition: bool
    lambda_min: float
    lambda_min_cvxpy: float | None
    holds_from: float | None
    rate_from: float | None
    guaranteed_rate: float
    measured_rate: float
    ball: float
    bound_holds: bool
    oracle: bool
    events: int
    stack_size: int
    lambda_min_t: np.ndarray
    lambda_min_values: np.ndarray

    @property
    def title(self) -> str:
        return "Rank-condition certificate (concurrent learning)"

    def __str__(self) -> str:
        source = "exact (oracle)" if self.oracle else "estimated"
        held = "never" if self.holds_from is None else f"from t = {self.holds_from:.4g}"
        extra = [
            f"  stack: {self.stack_size} points, {self.events} events, derivatives {source}",
            f"  lambda_min(S) = {self.lambda_min:.6g}; rank condition holds {held}",
            f"  rate of ||thetatilde||: guaranteed {self.guaranteed_rate:.4g}/s, "
            f"measured {self.measured_rate:.4g}/s (ball {self.ball:.3g})",
        ]
        return "\n".join([super().__str__(), *extra])


def _cvxpy_lambda_min(S: np.ndarray, solver: str | None) -> tuple[float | None, str, list[str]]:
    from ._solvers import import_cvxpy, select_solver, solve

    name = select_solver(solver)
    cp = import_cvxpy()
    scale = max(float(np.max(np.abs(S))), 1e-300)
    a = cp.Variable()
    problem = cp.Problem(cp.Maximize(a), [cp.Constant(S / scale) - a * np.eye(S.shape[0]) >> 0])
    try:
        status = solve(problem, name)
    except SolverError as exc:
        return None, name, [f"cvxpy cross-check failed: {exc}"]
    if status != "optimal" or a.value is None:
        return None, name, [f"cvxpy cross-check status {status}: not used"]
    return float(a.value) * scale, name, []


def measured_rate(t: np.ndarray, error: np.ndarray, start: float) -> float:
    """Least-squares decay rate of ``error`` (a norm) from ``start`` until it first comes
    within 10 times its final value; NaN with fewer than 10 samples."""
    k0 = int(np.searchsorted(t, start))
    floor = 10.0 * max(float(error[-1]), 1e-300)
    below = np.flatnonzero(error[k0:] <= floor)
    k1 = k0 + (int(below[0]) if below.size else error.shape[0] - k0)
    if k1 - k0 < 10:
        return math.nan
    slope = np.polyfit(t[k0:k1], np.log(np.maximum(error[k0:k1], 1e-300)), 1)[0]
    return float(-slope)


def rank_condition_certificate(
    design: Design,
    run: Trajectory,
    *,
    solver: str | None = None,
    use_cvxpy: bool = True,
    history: StackHistory | None = None,
) -> RankConditionCertificate:
    """The rank-condition certificate of a concurrent-learning run (module docstring)."""
    hist = stack_history(design, run) if history is None else history
    law: Any = design.law
    notes: list[str] = []
    S = hist.stack.S
    q = S.shape[0]
    eig = np.linalg.eigvalsh(0.5 * (S + S.T)) if hist.events else np.zeros(q)
    lam, lam_max = float(eig[0]), float(eig[-1])
    scale = max(lam_max, 1e-300)
    agrees = abs(hist.stack.lambda_min - max(lam, 0.0)) <= AGREEMENT * scale
    if not agrees:
        notes.append(
            f"the law's lambda_min {hist.stack.lambda_min:.9g} disagrees with numpy's {lam:.9g}"
        )
    rank = bool(hist.events) and lam > RANK_TOLERANCE * scale
    event_t = np.array([ev.t for ev in hist.events])
    event_lam = np.linalg.eigvalsh(hist.S_events)[:, 0] if hist.events else np.zeros(0)
    full = np.flatnonzero(event_lam > RANK_TOLERANCE * scale)
    holds_from = float(event_t[full[0]]) if rank and full.size else None
    lam_cvx: float | None = None
    method = "numpy eigvalsh of the replayed stack"
    if use_cvxpy and hist.events:
        lam_cvx, name, cvx_notes = _cvxpy_lambda_min(S, solver)
        notes += cvx_notes
        method += f"; cross-checked by cvxpy/{name}"
        if lam_cvx is not None and abs(lam_cvx - lam) > AGREEMENT * scale:
            agrees = False
            notes.append(f"cvxpy lambda_min {lam_cvx:.9g} disagrees with numpy's {lam:.9g}")
    gamma, P, Q = np.asarray(run.gamma), np.asarray(run.P), np.asarray(run.Q)
    truth = np.asarray(design.plant.theta, dtype=np.float64)
    weight = 1.0
    if hist.mu is not None:
        # Direct form: the stack's unknowns are [w*; 1/Lambda] under blockdiag(Gamma, gamma_mu),
        # and V = e^T P e + |Lambda| (wtilde^T Gamma^-1 wtilde + mutilde^2 / gamma_mu).
        lam_true = float(np.asarray(design.plant.Lambda))
        truth = np.append(truth, 1.0 / lam_true)
        gamma = np.block([[gamma, np.zeros((q - 1, 1))], [np.zeros((1, q - 1)), law.gamma_mu]])
        weight = abs(lam_true)
    g_min, g_max = (float(v) for v in np.linalg.eigvalsh(gamma)[[0, -1]])
    c_e = float(np.linalg.eigvalsh(Q)[0] / np.linalg.eigvalsh(P)[-1])
    rate_from: float | None = None
    guaranteed = 0.0
    measured = math.nan
    ball = 0.0
    bound_holds = False
    if rank:
        lam_s = RATE_LEVEL * lam
        rate_from = float(event_t[np.flatnonzero(event_lam >= lam_s)[0]])
        share = 2.0 * law.gamma_c * lam_s * g_min
        after = event_t >= rate_from - 1e-12
        d = hist.v_events[after] - hist.S_events[after] @ truth
        d_max = 0.0 if hist.oracle else float(np.max(np.linalg.norm(d, axis=1)))
        if d_max > 0.0:
            share *= 0.5
            ball = math.sqrt(g_max / g_min) * 2.0 * d_max / lam_s
        c = min(c_e, share)
        guaranteed = 0.5 * c
        t = run.t
        k0 = int(np.searchsorted(t, rate_from))
        error = run.parameter_error_norm
        v0 = float(run.V[k0])
        if hist.mu is not None:
            mu0 = float(np.interp(t[k0], hist.t, hist.mu))
            v0 += weight * (mu0 - truth[-1]) ** 2 / law.gamma_mu
        envelope = math.sqrt(g_max * v0 / weight) * np.exp(-guaranteed * (t[k0:] - t[k0]))
        limit = np.maximum(envelope, ball) * (1.0 + 1e-9) + 1e-12
        bound_holds = bool(np.all(error[k0:] <= limit))
        if not bound_holds:
            worst = int(np.argmax(error[k0:] / limit))
            notes.append(
                f"||thetatilde|| = {error[k0 + worst]:.4g} exceeds the bound "
                f"{limit[worst]:.4g} at t = {t[k0 + worst]:.4g}"
            )
        measured = measured_rate(t, error, holds_from if holds_from is not None else rate_from)
    notes.append(
        "assumes: "
        + ("exact recorded model errors (the oracle)" if hist.oracle else
           f"derivative errors |delta| read against the true theta (ball {ball:.3g})")
        + "; no noise, disturbance or saturation in the bound; RK4 of the continuous law"
    )  # fmt: skip
    verified = rank and agrees and bound_holds
    return RankConditionCertificate(
        verified=verified,
        checked="lambda_min(sum_j phi_j phi_j^T) > 0 and ||thetatilde(t)|| <= "
        "sqrt(lambda_max(Gamma) V(t0)) exp(-c (t - t0) / 2)",
        margin=lam,
        method=method,
        notes=tuple(notes),
        rank_condition=rank,
        lambda_min=lam,
        lambda_min_cvxpy=lam_cvx,
        holds_from=holds_from,
        rate_from=rate_from,
        guaranteed_rate=guaranteed,
        measured_rate=measured,
        ball=ball,
        bound_holds=bound_holds,
        oracle=hist.oracle,
        events=len(hist.events),
        stack_size=int(hist.stack.phi.shape[0]),
        lambda_min_t=event_t,
        lambda_min_values=event_lam,
    )


def _applies(design: Design) -> bool:
    return design.law.name == "concurrent-learning"


def _from_context(context: CertifyContext) -> RankConditionCertificate:
    return rank_condition_certificate(context.design, context.run, solver=context.solver)


RANK_CONDITION = CertificateKind(
    "rank_condition", "concurrent_learning", _from_context, counts=False, applies=_applies
)
"""The rank condition of a concurrent-learning design (not counted in the verdict: parameter
convergence, like PE, is not stability)."""
