"""e-modification: ``thetahat_dot = Gamma (phi e^T P b - mu |e^T P b| thetahat)``.

Narendra & Annaswamy's leakage scales with the error signal, so it vanishes when tracking is
perfect yet still bounds the estimate when a residual (lesson section 6.1) keeps the error
alive. Reference: Narendra & Annaswamy, IEEE TAC 32(2), 1987.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from .._typing import Float1D
from .base import AdaptiveLaw, LawSymbols, exact
from .options import NONNEGATIVE, Option

if TYPE_CHECKING:
    import sympy
from ._kernels import LawContext, gamma_phi, subtract_gamma_times

__all__ = ["EModification", "emod_update"]


def emod_update(ctx: LawContext, out: Float1D) -> None:
    """``out = Gamma (phi sigma - mu |sigma| thetahat)``, ``sigma = e^T P b``; ``params = [mu]``."""
    sigma = ctx.sigma
    gamma_phi(ctx.gamma, ctx.phi, sigma, out)
    subtract_gamma_times(ctx.gamma, ctx.theta_hat, ctx.params[0] * abs(sigma), out)


class EModification(AdaptiveLaw):
    """e-modification.

    Parameters
    ----------
    mu : float
        Leakage gain ``mu >= 0`` (``0`` gives the gradient law).
    """

    name = "e-mod"
    option_specs = (
        Option(
            "mu", "leakage gain (0: the gradient law)", rule=NONNEGATIVE, required="a leakage gain"
        ),
    )
    guarantee = (
        "Uniform ultimate boundedness of e and thetatilde under bounded disturbances, without "
        "persistent excitation, with a residual set that grows with mu ||theta||^2 and the "
        "disturbance bound; the leakage vanishes with e^T P b, but e -> 0 is no longer guaranteed."
    )
    reference = "Narendra & Annaswamy, IEEE Trans. Automatic Control 32(2):134-145 (1987)."
    comparison = MappingProxyType({"mu": 0.5})
    update = staticmethod(emod_update)

    mu: float

    @classmethod
    def gradient_options(cls, n_parameters: int) -> tuple[dict[str, Any], ...]:
        return ({"mu": 0.0},)

    def rate(self, s: LawSymbols) -> sympy.Matrix:
        import sympy

        leak = exact(self.mu) * sympy.Abs(s.sigma)
        return s.gradient() - leak * (s.gamma * s.theta_hat)
