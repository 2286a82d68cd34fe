"""Concurrent learning: the gradient law plus a history stack of recorded data (Chowdhary &
Johnson 2010, 2011), for a known input gain (the lesson's form) and for the direct form.

Known input gain (``A``, ``b`` and the known term ``h`` the plant's known part):

    thetahat_dot = Gamma (phi(x) e^T P b - gamma_c sum_j phi_j eps_j),
    eps_j = thetahat^T phi_j - Delta_j,   Delta_j = b^+ (xdot_j - A x_j - b u_j - b h(x_j)):

the recorded model error ``Delta_j`` equals ``theta^T phi_j`` when ``xdot_j`` is exact, so the
stack term is ``-gamma_c Gamma S thetatilde`` with ``S = sum_j phi_j phi_j^T``, and
``lambda_min(S) > 0`` (the rank condition) makes ``thetatilde`` converge exponentially without
persistent excitation.

Direct form (one input, ``Lambda`` unknown with known sign, estimate ``w = [Theta; kx; kr]`` on
``omega = [Phi; -x; -r]``, ``u = -w^T omega``): ``A`` and ``Lambda`` are unknown, so no model
error of ``w`` alone can be formed from data. The matching conditions ``A + b Lambda kx*^T = Am``,
``b Lambda kr* = bm`` give, at every recorded point,

    y_j = b^+ (xdot_j - Am x_j - bm r_j) = Lambda (u_j + h_j + w*^T omega_j),

linear in ``(w*, mu = 1/Lambda)``: ``u_j + h_j + w*^T omega_j - mu y_j = 0`` (``h_j`` the known
term the control cancels, ``LawContext.h``). The law estimates ``mu`` too (in its own state,
from 0), with the error ``eps_j = u_j + h_j + w^T omega_j - mu y_j`` on the
stack vector ``psi_j = [omega_j; -y_j]``:

    w_dot = Gamma (omega sigma - gamma_c sum_j omega_j eps_j),
    mu_dot = gamma_c gamma_mu sum_j y_j eps_j,

so ``V = e^T P e + |Lambda| (wtilde^T Gamma^-1 wtilde + mutilde^2 / gamma_mu)`` has
``V_dot = -e^T Q e - 2 |Lambda| gamma_c sum_j eps_j^2`` and the rank condition is on
``S = sum_j psi_j psi_j^T`` (``p + 1`` square). ``mu`` is advanced by forward Euler at every
estimator step (the stack is constant between events). A stack is rich in the ``mu`` direction
only when ``w`` changed between its points (``y_j = Lambda wtilde(t_j)^T omega_j``), which it
does while it learns.

The stack lives in the law's own state (:mod:`mrac_analysis.laws.concurrent_state` has its
layout), updated in ``post_step`` once per estimator step from the sample the controller saw
(measured, noisy ``x``, the applied ``u`` and ``phi(x)``):

* ``xdot = "estimated"`` (default): ``xdot_j`` from measured states only, the slope of the
  least-squares line through the ``2 d + 1`` samples around ``t_j`` (the derivative of the
  Savitzky-Golay quadratic smoother, exact for quadratics), so a point enters the stack ``d``
  estimator steps (``delay``) after it was sampled; noise of standard deviation ``s`` reaches
  ``xdot`` as ``s sqrt(3 / (d (d + 1) (2 d + 1))) / step``.
* ``xdot = "exact"``: an oracle for what-if studies: ``Delta_j = theta^T phi(x_j)`` from the
  true ``theta`` (direct form: ``y_j = Lambda (u_j + w*^T omega_j)`` from the true ``Lambda``
  and ``w*``), equal to the plant's derivative put through the formula above.

A sample is a candidate when its regressor differs from the last candidate's by at least
``novelty`` (relative: ``||phi - phi_last|| >= novelty ||phi||``). While the stack has room the
candidate is added; when it is full, the candidate replaces the point whose replacement
maximises ``lambda_min(S)`` (the square of the stack matrix's minimum singular value), and only if
that exceeds the current ``lambda_min`` (Chowdhary & Johnson 2011's singular-value-maximising
algorithm), so ``lambda_min(S)`` never decreases. ``bound`` adds the exact projection onto the ball
``||thetahat|| <= bound`` after every step (projection's ``method = "exact"``).

The numba functions are in :mod:`~mrac_analysis.laws.concurrent_kernels`, the layout of the
packed options and the state in :mod:`~mrac_analysis.laws.concurrent_state`.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from .._typing import Float1D
from ..exceptions import ScenarioError
from .base import AdaptiveLaw, LawSymbols
from .concurrent_kernels import concurrent_post_step, concurrent_update
from .concurrent_state import StateLayout, pack_params
from .options import CHOICE, NONNEGATIVE, POSITIVE, Option

if TYPE_CHECKING:
    import sympy

    from ..matched_plant import MatchedPlant
    from ..reference import ReferenceModel

__all__ = ["ConcurrentLearning", "concurrent_post_step", "concurrent_update"]


def _integer(name: str) -> Any:
    def check(values: Mapping[str, Any], law: str) -> None:
        value = values[name]
        if value != int(value):
            raise ScenarioError(
                f"adaptation.{name}: law '{law}' expects a whole number, got {value!r}"
            )

    return check


class ConcurrentLearning(AdaptiveLaw):
    """The gradient law plus a history stack (concurrent learning), for a known input gain or
    the direct form with one input (module docstring).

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
    gamma_mu : float, optional
        Direct form: adaptation gain of ``mu``, the estimate of ``1/Lambda`` (default 1).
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
        Option(
            "gamma_mu",
            "direct form: adaptation gain of mu, the estimate of 1/Lambda",
            POSITIVE,
            default=1.0,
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
    gamma_mu: float

    _model: tuple[Float1D, Float1D, Float1D] | None = None
    _direct: tuple[float, float, int] | None = None

    @classmethod
    def examples(cls, n_parameters: int) -> tuple[dict[str, Any], ...]:
        return (
            {},
            {"xdot": "exact", "stack_size": 5, "novelty": 0.0},
            {"gamma_c": 0.5, "delay": 3, "bound": 4.0, "gamma_mu": 2.0},
        )

    @classmethod
    def gradient_options(cls, n_parameters: int) -> tuple[dict[str, Any], ...]:
        """``gamma_c = 0``: the stack is kept but weighs nothing (``x - 0.0 == x``)."""
        return ({"gamma_c": 0.0},)

    def for_plant(
        self, plant: MatchedPlant, reference: ReferenceModel | None = None
    ) -> ConcurrentLearning:
        """The law bound to the plant's known part: ``A``, ``b^+`` and, for the oracle, the
        true ``theta`` (known gain); ``Am``, ``b^+``, ``b^+ bm`` and, for the oracle, ``w*`` and
        ``Lambda`` (direct form, which needs ``reference``). A known term ``h`` reaches the law
        as ``ctx.h``; several inputs are refused."""
        import copy

        if plant.n_inputs > 1:
            names = ", ".join(str(u) for u in plant.inputs)
            raise ScenarioError(
                f"adaptation.law: law 'concurrent-learning' runs with one input (its stack is "
                f"one channel's); this plant has {plant.n_inputs} inputs ({names})"
            )
        bound = copy.copy(self)
        theta = np.asarray(plant.theta, dtype=np.float64)
        if plant.is_direct:
            if reference is None:
                return bound  # not bound without the reference model: the gradient law
            b = np.asarray(plant.b, dtype=np.float64).reshape(-1)
            b_pinv = b / float(b @ b)
            bm = np.asarray(reference.bm, dtype=np.float64).reshape(-1)
            am = np.asarray(reference.Am, dtype=np.float64)
            r_index = plant.block("kr")[1]
            bound._model = (am.reshape(-1), b_pinv, theta)
            bound._direct = (float(b_pinv @ bm), float(np.asarray(plant.Lambda)), r_index)
            return bound
        b = np.asarray(plant.b, dtype=np.float64)
        b_pinv = b / float(b @ b)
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
            1 if self._direct is not None else 0,
        )

    def state_size(self, n_states: int, n_parameters: int) -> int:
        return self.layout(n_states, n_parameters).total

    def pack(self, n_parameters: int) -> Float1D:
        """``[stack_size, gamma_c, xdot, novelty, delay, n, bound, offsets..., direct]`` then
        ``A`` (``Am`` in the direct form; row-major), ``b^+`` and the oracle's ``theta`` (zeros
        for estimated derivatives), and in the direct form ``b^+ bm``, the oracle's ``Lambda``
        (0 for estimated derivatives), ``gamma_mu`` and the index of ``-r`` in the regressor;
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
        tail = np.zeros(0)
        if self._direct is not None:
            bp_bm, lam, r_index = self._direct
            oracle_lam = lam if self.xdot == "exact" else 0.0
            tail = np.array([bp_bm, oracle_lam, float(self.gamma_mu), float(r_index)])
        return pack_params(
            self.layout(n, n_parameters),
            gamma_c=self.gamma_c,
            exact=self.xdot == "exact",
            novelty=self.novelty,
            delay=int(self.delay),
            bound=self.bound or 0.0,
            model=np.concatenate([a, b_pinv, theta, tail]),
            direct=self._direct is not None,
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
