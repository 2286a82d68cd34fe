"""Sigma-modification (leakage): ``thetahat_dot = Gamma (phi e^T P b - s thetahat)``.

The leakage ``-s Gamma thetahat`` makes ``Vdot`` negative for large ``||thetatilde||`` whatever
the residual of lesson section 6.1 does, so the estimate cannot drift; the price is a bias that
removes exact tracking. The switching variant of Ioannou & Kokotovic applies no leakage while
``||thetahat|| <= M0`` and ramps it linearly to ``s`` at ``2 M0``, which restores the ideal-case
result when ``||theta|| <= M0``. References: Ioannou & Kokotovic (1983); Ioannou & Sun (1996), §8.5.
"""

from __future__ import annotations

import math
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from .._typing import Float1D
from .base import AdaptiveLaw, LawSymbols, exact
from .options import FLAG, NONNEGATIVE, POSITIVE, Option

if TYPE_CHECKING:
    import sympy
from ._kernels import LawContext, gamma_phi, squared_norm, subtract_gamma_times

__all__ = ["SigmaModification", "sigma_update"]


def sigma_update(ctx: LawContext, out: Float1D) -> None:
    """``out = Gamma (phi sigma - s thetahat)``; ``params = [s, switching, M0]``.

    ``sigma`` is ``e^T P b``; the leakage coefficient is called ``s`` here to keep them apart.
    """
    params = ctx.params
    leak = params[0]
    if params[1] != 0.0:
        m0 = params[2]
        norm = math.sqrt(squared_norm(ctx.theta_hat))
        if norm <= m0:
            leak = 0.0
        elif norm < 2.0 * m0:
            leak = params[0] * (norm / m0 - 1.0)
    gamma_phi(ctx.gamma, ctx.phi, ctx.sigma, out)
    subtract_gamma_times(ctx.gamma, ctx.theta_hat, leak, out)


class SigmaModification(AdaptiveLaw):
    """Fixed or switching sigma-modification.

    Parameters
    ----------
    sigma : float
        Leakage coefficient ``s >= 0`` (``0`` gives the gradient law).
    switching : bool, optional
        Use the switching-sigma leakage (default ``False``).
    M0 : float, optional
        Norm below which the switching leakage is off; required with, and only with,
        ``switching = true``. Choose ``M0 >= ||theta||``.
    """

    name = "sigma"
    option_specs = (
        Option(
            "sigma",
            "leakage coefficient s (0: the gradient law)",
            rule=NONNEGATIVE,
            required="a leakage",
        ),
        Option("switching", "switching-sigma leakage", rule=FLAG, default=False),
        Option(
            "M0",
            "estimate norm below which the switching leakage is off (choose M0 >= ||theta||)",
            rule=POSITIVE,
            when=("switching", True),
            missing="switching sigma-modification requires M0 > 0 (the estimate norm below "
            "which leakage is off)",
            unused="only used with switching = true, got M0={value!r} with switching = {other}",
        ),
    )
    guarantee = (
        "Uniform ultimate boundedness of e and thetatilde, with a residual set proportional to "
        "sigma ||theta||^2 plus the disturbance bound; asymptotic tracking is lost even without "
        "disturbance (switching: leakage 0 for ||thetahat|| <= M0 recovers e -> 0 in the ideal "
        "case when ||theta|| <= M0)."
    )
    reference = "Ioannou & Kokotovic (1983); Ioannou & Sun, Robust Adaptive Control (1996), §8.5."
    comparison = MappingProxyType({"sigma": 0.1})
    update = staticmethod(sigma_update)

    sigma: float
    switching: bool
    M0: float | None

    @classmethod
    def examples(cls, n_parameters: int) -> tuple[dict[str, Any], ...]:
        return ({"sigma": 0.2}, {"sigma": 0.2, "switching": True, "M0": 1.0})

    @classmethod
    def gradient_options(cls, n_parameters: int) -> tuple[dict[str, Any], ...]:
        return ({"sigma": 0.0}, {"sigma": 0.0, "switching": True, "M0": 0.1})

    def kink(self) -> str | None:
        return "the switching sigma leakage" if self.switching else None

    def rate(self, s: LawSymbols) -> sympy.Matrix:
        import sympy

        leak: sympy.Expr = exact(self.sigma)
        if self.switching:
            # The ramp w(||thetahat||, M0) from 0 at M0 to 1 at 2 M0, named, not spelled out.
            norm = sympy.sqrt(sum((v**2 for v in s.theta_hat), sympy.S.Zero))
            leak = leak * sympy.Function("w")(norm, exact(self.M0 or 0.0))
        return s.gradient() - leak * (s.gamma * s.theta_hat)
