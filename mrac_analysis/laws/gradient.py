"""The lesson's gradient law ``thetahat_dot = Gamma phi(x) e^T P b`` (section 5, boxed)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .._typing import Float1D
from .base import AdaptiveLaw, LawSymbols

if TYPE_CHECKING:
    import sympy
from ._kernels import LawContext, gamma_phi

__all__ = ["Gradient", "gradient_update"]


def gradient_update(ctx: LawContext, out: Float1D) -> None:
    """``out = Gamma phi sigma`` with ``sigma = e^T P b``: cancels the Lyapunov cross term."""
    gamma_phi(ctx.gamma, ctx.phi, ctx.sigma, out)


class Gradient(AdaptiveLaw):
    """Lyapunov gradient law of the lesson.

    Guarantees ``Vdot = -e^T Q e <= 0``: bounded signals and, by Barbalat's lemma, ``e -> 0``
    (lesson section 5.1). Parameter convergence needs persistent excitation (section 6).
    """

    name = "gradient"
    guarantee = (
        "Vdot = -e^T Q e <= 0: e and thetatilde bounded, e -> 0 (Barbalat); "
        "thetatilde -> 0 only under persistent excitation."
    )
    reference = "Lesson 18.2, section 5; Narendra & Valavani (1978)."
    update = staticmethod(gradient_update)

    @classmethod
    def gradient_options(cls, n_parameters: int) -> tuple[dict[str, Any], ...]:
        return ({},)

    def rate(self, s: LawSymbols) -> sympy.Matrix:
        return s.gradient()
