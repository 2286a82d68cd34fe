"""Dead zone: ``thetahat_dot = mu(||e||) Gamma phi e^T P b``, adaptation off for small errors.

Inside the dead zone the error may be caused by the residual of lesson section 6.1 rather than
by ``thetatilde``, so adapting on it only makes the estimate drift. The hard version uses
``mu = 0`` for ``||e|| < d`` and ``1`` otherwise (Peterson & Narendra 1982); the smooth version
uses the continuous ramp ``mu = min(1, max(0, ||e|| / d - 1))``, zero up to ``d`` and full from
``2 d`` on (Lavretsky & Wise 2013, ch. 11). References: Ioannou & Sun (1996), §8.5.
"""

from __future__ import annotations

import math
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from .._typing import Float1D
from .base import AdaptiveLaw, LawSymbols, exact
from .options import FLAG, NONNEGATIVE, Option

if TYPE_CHECKING:
    import sympy
from ._kernels import LawContext, gamma_phi, squared_norm

__all__ = ["DeadZone", "deadzone_update"]


def deadzone_update(ctx: LawContext, out: Float1D) -> None:
    """``out = mu(||e||) Gamma phi sigma``; ``params = [dead_zone, smooth (0 or 1)]``."""
    params = ctx.params
    norm = math.sqrt(squared_norm(ctx.e))
    width = params[0]
    if params[1] == 0.0:
        scale = 0.0 if norm < width else 1.0
    elif norm >= 2.0 * width:
        scale = 1.0
    elif norm <= width:
        scale = 0.0
    else:
        scale = norm / width - 1.0
    if scale == 0.0:
        for i in range(out.shape[0]):
            out[i] = 0.0
        return
    gamma_phi(ctx.gamma, ctx.phi, ctx.sigma * scale, out)


class DeadZone(AdaptiveLaw):
    """Gradient law switched off while ``||e||_2`` is below a threshold.

    Parameters
    ----------
    dead_zone : float
        Threshold ``d >= 0`` on ``||e||_2`` (``0`` gives the gradient law). For the guarantee it
        must exceed the error level the residual alone can sustain,
        ``2 ||P b|| sup|residual| / lambda_min(Q)``.
    smooth : bool, optional
        Continuous ramp from 0 at ``d`` to 1 at ``2 d`` instead of a switch (default ``False``).
    """

    name = "dead-zone"
    option_specs = (
        Option(
            "dead_zone",
            "threshold d on ||e||_2 (0: the gradient law)",
            rule=NONNEGATIVE,
            required="a threshold",
        ),
        Option("smooth", "continuous ramp from 0 at d to 1 at 2 d", rule=FLAG, default=False),
    )
    guarantee = (
        "All signals bounded under a bounded residual when dead_zone exceeds the error level it "
        "can sustain; e ultimately enters a ball of radius ~dead_zone (2 dead_zone for the "
        "smooth ramp) and the estimate stops moving inside it; e -> 0 is not guaranteed."
    )
    reference = (
        "Peterson & Narendra, IEEE TAC 27(6), 1982; Ioannou & Sun, Robust Adaptive Control "
        "(1996), §8.5; Lavretsky & Wise, Robust and Adaptive Control (2013), ch. 11."
    )
    # A few percent of the lesson's command amplitude; size it above 2 ||P b|| sup|residual| /
    # lambda_min(Q) for a scenario with a known residual (docs/laws.md).
    comparison = MappingProxyType({"dead_zone": 0.05})
    update = staticmethod(deadzone_update)

    dead_zone: float
    smooth: bool

    @classmethod
    def examples(cls, n_parameters: int) -> tuple[dict[str, Any], ...]:
        return ({"dead_zone": 0.3}, {"dead_zone": 0.3, "smooth": True})

    @classmethod
    def gradient_options(cls, n_parameters: int) -> tuple[dict[str, Any], ...]:
        return ({"dead_zone": 0.0}, {"dead_zone": 0.0, "smooth": True})

    def kink(self) -> str | None:
        return None if self.smooth else "the hard dead zone"

    def rate(self, s: LawSymbols) -> sympy.Matrix:
        import sympy

        norm = sympy.sqrt(sum((v**2 for v in s.e), sympy.S.Zero))
        # The switch (or the ramp) mu(||e||, d), named rather than spelled out.
        scale = sympy.Function("mu")(norm, exact(self.dead_zone))
        return s.gradient() * scale
