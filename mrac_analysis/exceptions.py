"""Exceptions raised by :mod:`mrac_analysis`.

Every error subclasses a builtin so that callers who do not know this library can still catch it
(``except ValueError``), following python-control's ``ControlDimension(ValueError)``.
"""

from __future__ import annotations

__all__ = [
    "CertificateError",
    "MRACError",
    "MatchingError",
    "NonFiniteSimulationError",
    "NotLinearInParametersError",
    "NumericalAccuracyWarning",
    "ReferenceModelError",
    "ScenarioError",
    "SolverError",
    "StructureError",
    "UnmatchedUncertaintyError",
    "UnreliableSimulationError",
]


class MRACError(Exception):
    """Base class of every error raised on purpose by this library."""


class ScenarioError(MRACError, ValueError):
    """A scenario (file, TOML text or Python arguments) is invalid.

    The message names the key or expression at fault and what would be valid.
    """


class StructureError(ScenarioError):
    """The plant does not have the structure ``xdot = A x + b [u + h(x) + theta^T phi(x)]``."""


class NotLinearInParametersError(StructureError):
    """An unknown parameter enters the equations nonlinearly (lesson section 2.1)."""


class UnmatchedUncertaintyError(StructureError):
    """An uncertainty acts in a state the input does not reach (lesson problem 6)."""


class MatchingError(StructureError):
    """The matching equations ``A + b kx^T = Am``, ``b kr = bm`` have no exact solution."""


class ReferenceModelError(ScenarioError):
    """The reference model is invalid (for instance ``Am`` is not Hurwitz)."""


class NonFiniteSimulationError(MRACError, FloatingPointError):
    """A simulated signal became NaN or infinite.

    Attributes
    ----------
    time : float
        Simulation time at which the first non-finite value appeared.
    signal : str
        Name of the first non-finite signal (``"x1"``, ``"theta_hat2"``, ...).
    """

    def __init__(self, message: str, *, time: float, signal: str) -> None:
        super().__init__(message)
        self.time = time
        self.signal = signal


class UnreliableSimulationError(NonFiniteSimulationError):
    """A run stayed finite but its numbers are not a solution: RK4's step was outside its
    stability region for the closed loop along the run (``time``: where it was worst;
    ``signal``: the loop concerned). Reported like a diverged run."""


class NumericalAccuracyWarning(UserWarning):
    """A result is computed, but less accurately than it looks (for instance a step too long for
    a fast mode); the message names the setting and a value that would do."""


class CertificateError(MRACError, RuntimeError):
    """A certificate could not be computed (as opposed to computed and found false)."""


class SolverError(CertificateError):
    """A convex-optimisation solver is missing or failed; the message says how to fix it."""
