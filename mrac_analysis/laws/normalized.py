"""Normalized gradient: ``thetahat_dot = Gamma phi e^T P b / m^2``, ``m^2 = c0 + c1 phi^T phi``.

Dividing by ``m^2`` keeps the adaptation rate bounded when the regressor is large (a fast-growing
``phi(x)`` of lesson section 2 would otherwise give huge parameter steps and, with section 8's
discrete integration, instability). Reference: Ioannou & Sun (1996), ch. 4.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._typing import Float1D
from ._kernels import LawContext, gamma_phi, squared_norm
from .base import AdaptiveLaw, require_nonnegative, require_positive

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
    options = ("m2_offset", "m2_weight")
    guarantee = (
        "Bounded adaptation rate, ||thetahat_dot|| <= ||Gamma|| |e^T P b| ||phi|| / m^2; with "
        "m2_weight = 0 it is the gradient law with gain Gamma/m2_offset and keeps Vdot = "
        "-e^T Q e, but for m2_weight > 0 the section-5 cross term no longer cancels, so no "
        "Lyapunov guarantee of boundedness or e -> 0 is claimed."
    )
    reference = "Ioannou & Sun, Robust Adaptive Control (1996), ch. 4 (normalized adaptive laws)."
    update = staticmethod(normalized_update)

    def __init__(self, *, m2_offset: float | None = None, m2_weight: float | None = None) -> None:
        self._given: dict[str, Any] = {}
        self.m2_offset = 1.0
        self.m2_weight = 1.0
        if m2_offset is not None:
            self.m2_offset = require_positive("m2_offset", m2_offset, self.name)
            self._given["m2_offset"] = self.m2_offset
        if m2_weight is not None:
            self.m2_weight = require_nonnegative("m2_weight", m2_weight, self.name)
            self._given["m2_weight"] = self.m2_weight

    def pack(self, n_parameters: int) -> Float1D:
        """``[m2_offset, m2_weight]``."""
        return np.array([self.m2_offset, self.m2_weight], dtype=np.float64)

    def settings(self) -> dict[str, Any]:
        return dict(self._given)
