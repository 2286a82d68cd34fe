"""e-modification: ``thetahat_dot = Gamma (phi e^T P b - mu |e^T P b| thetahat)``.

Narendra & Annaswamy's leakage scales with the error signal, so it vanishes when tracking is
perfect yet still bounds the estimate when a residual (lesson section 6.1) keeps the error
alive. Reference: Narendra & Annaswamy, IEEE TAC 32(2), 1987.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._typing import Float1D
from ..exceptions import ScenarioError
from ._kernels import LawContext, gamma_phi, subtract_gamma_times
from .base import AdaptiveLaw, require_nonnegative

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
    options = ("mu",)
    guarantee = (
        "Uniform ultimate boundedness of e and thetatilde under bounded disturbances, without "
        "persistent excitation, with a residual set that grows with mu ||theta||^2 and the "
        "disturbance bound; the leakage vanishes with e^T P b, but e -> 0 is no longer guaranteed."
    )
    reference = "Narendra & Annaswamy, IEEE Trans. Automatic Control 32(2):134-145 (1987)."
    update = staticmethod(emod_update)

    def __init__(self, *, mu: float | None = None) -> None:
        if mu is None:
            raise ScenarioError("adaptation.mu: law 'e-mod' requires a leakage gain mu >= 0")
        self.mu = require_nonnegative("mu", mu, self.name)

    def pack(self, n_parameters: int) -> Float1D:
        """``[mu]``."""
        return np.array([self.mu], dtype=np.float64)

    def settings(self) -> dict[str, Any]:
        return {"mu": self.mu}
