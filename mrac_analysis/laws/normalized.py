"""Normalized gradient: ``thetahat_dot = Gamma phi e^T P b / m^2``, ``m^2 = c0 + c1 phi^T phi``.

Dividing by ``m^2`` keeps the adaptation rate bounded when the regressor is large (a fast-growing
``phi(x)`` of lesson section 2 would otherwise give huge parameter steps and, with section 8's
discrete integration, instability). Reference: Ioannou & Sun (1996), ch. 4.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .._typing import Float1D
from .base import AdaptiveLaw, LawSymbols, exact
from .options import NONNEGATIVE, POSITIVE, Option

if TYPE_CHECKING:
    import sympy
from ._kernels import LawContext, gamma_phi, squared_norm

__all__ = ["Normalized", "normalized_update"]


def normalized_update(ctx: LawContext, out: Float1D) -> None:
    """``out = Gamma phi sigma / m^2``; ``params = [m2_offset, m2_weight]``."""
    params = ctx.params
    m2 = params[0] + params[1] * squared_norm(ctx.phi)
    gamma_phi(ctx.gamma, ctx.phi, ctx.sigma, out)
    for i in range(out.shape[0]):
        out[i] /= m2


class Normalized(AdaptiveLaw):
    """Gradient law normalized by ``m^2 = m2_offset + m2_weight phi^T phi``.

    Parameters
    ----------
    m2_offset : float, optional
        ``c0 > 0`` (default 1).
    m2_weight : float, optional
        ``c1 >= 0`` (default 1); ``0`` gives the gradient law with gain ``Gamma / c0``.

    Notes
    -----
    In the Lyapunov design of lesson section 5 the cross term ``2 e^T P b thetatilde^T phi``
    cancels only when ``m^2`` is constant; with ``m2_weight > 0`` a factor ``1 - 1/m^2`` of it
    remains, so this law's stability is not implied by that proof. Normalization earns its
    ``L2 and Linf`` guarantees in estimation-error (identifier) schemes, Ioannou & Sun ch. 4; in
    direct MRAC combine it with projection or leakage.
    """

    name = "normalized"
    option_specs = (
        Option("m2_offset", "c0 in m^2 = c0 + c1 phi^T phi", rule=POSITIVE, default=1.0),
        Option(
            "m2_weight",
            "c1 in m^2 = c0 + c1 phi^T phi (0: the gradient law with gain Gamma / c0)",
            rule=NONNEGATIVE,
            default=1.0,
        ),
    )
    guarantee = (
        "Bounded adaptation rate, ||thetahat_dot|| <= ||Gamma|| |e^T P b| ||phi|| / m^2; with "
        "m2_weight = 0 it is the gradient law with gain Gamma/m2_offset and keeps Vdot = "
        "-e^T Q e, but for m2_weight > 0 the section-5 cross term no longer cancels, so no "
        "Lyapunov guarantee of boundedness or e -> 0 is claimed."
    )
    reference = "Ioannou & Sun, Robust Adaptive Control (1996), ch. 4 (normalized adaptive laws)."
    # No Lyapunov guarantee in direct MRAC (see Notes): not part of the default comparison.
    compared = False
    update = staticmethod(normalized_update)

    m2_offset: float
    m2_weight: float

    @classmethod
    def examples(cls, n_parameters: int) -> tuple[dict[str, Any], ...]:
        return ({}, {"m2_offset": 2.0, "m2_weight": 0.5})

    @classmethod
    def gradient_options(cls, n_parameters: int) -> tuple[dict[str, Any], ...]:
        return ({"m2_offset": 1.0, "m2_weight": 0.0},)

    def rate(self, s: LawSymbols) -> sympy.Matrix:
        m2 = exact(self.m2_offset) + exact(self.m2_weight) * (s.phi.T * s.phi)[0, 0]
        return s.gradient() / m2
