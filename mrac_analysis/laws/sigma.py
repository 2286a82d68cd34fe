"""Sigma-modification (leakage): ``thetahat_dot = Gamma (phi e^T P b - s thetahat)``.

The leakage ``-s Gamma thetahat`` makes ``Vdot`` negative for large ``||thetatilde||`` whatever
the residual of lesson section 6.1 does, so the estimate cannot drift; the price is a bias that
removes exact tracking. The switching variant of Ioannou & Kokotovic applies no leakage while
``||thetahat|| <= M0`` and ramps it linearly to ``s`` at ``2 M0``, which restores the ideal-case
result when ``||theta|| <= M0``. References: Ioannou & Kokotovic (1983); Ioannou & Sun (1996), §8.5.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .._typing import Float1D
from ..exceptions import ScenarioError
from ..validation import describe
from ._kernels import LawContext, gamma_phi, squared_norm, subtract_gamma_times
from .base import AdaptiveLaw, require_nonnegative, require_positive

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
    options = ("sigma", "switching", "M0")
    guarantee = (
        "Uniform ultimate boundedness of e and thetatilde, with a residual set proportional to "
        "sigma ||theta||^2 plus the disturbance bound; asymptotic tracking is lost even without "
        "disturbance (switching: leakage 0 for ||thetahat|| <= M0 recovers e -> 0 in the ideal "
        "case when ||theta|| <= M0)."
    )
    reference = "Ioannou & Kokotovic (1983); Ioannou & Sun, Robust Adaptive Control (1996), §8.5."
    update = staticmethod(sigma_update)

    def __init__(
        self, *, sigma: float | None = None, switching: bool | None = None, M0: float | None = None
    ) -> None:
        if sigma is None:
            raise ScenarioError("adaptation.sigma: law 'sigma' requires a leakage sigma >= 0")
        self.sigma = require_nonnegative("sigma", sigma, self.name)
        self._given: dict[str, Any] = {"sigma": self.sigma}
        if switching is not None and not isinstance(switching, bool):
            raise ScenarioError(
                f"adaptation.switching: law 'sigma' expects true or false, got "
                f"{describe(switching)}"
            )
        self.switching = bool(switching)
        if switching is not None:
            self._given["switching"] = switching
        self.M0: float | None = None
        if self.switching:
            if M0 is None:
                raise ScenarioError(
                    "adaptation.M0: switching sigma-modification requires M0 > 0 "
                    "(the estimate norm below which leakage is off)"
                )
            self.M0 = require_positive("M0", M0, self.name)
            self._given["M0"] = self.M0
        elif M0 is not None:
            raise ScenarioError(
                f"adaptation.M0: only used with switching = true, got M0={M0!r} "
                f"with switching = {self.switching}"
            )

    def pack(self, n_parameters: int) -> Float1D:
        """``[sigma, switching (0 or 1), M0 (0 without switching)]``."""
        return np.array(
            [self.sigma, 1.0 if self.switching else 0.0, self.M0 or 0.0], dtype=np.float64
        )

    def settings(self) -> dict[str, Any]:
        return dict(self._given)
