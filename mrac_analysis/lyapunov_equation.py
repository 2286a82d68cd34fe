"""The Lyapunov matrix ``P`` of ``Am^T P + P Am = -Q`` (lesson section 5), solved in one place.

The kernel's ``sigma = e^T P b`` and the Lyapunov certificate use this one solve:
:func:`lyapunov_matrix` is what the simulation runs with, and
:func:`~mrac_analysis.certificates.lyapunov.lyapunov_certificate` takes the same ``P`` and checks
it (residual, symmetry, definiteness, and agreement with an independent vectorised solve).
Only scipy is imported, lazily: ``control`` takes about a second to import, more than a whole
simulation.
"""

from __future__ import annotations

import numpy as np

from ._typing import ArrayLike, Float2D

__all__ = ["lyapunov_matrix", "lyapunov_matrix_and_asymmetry"]


def lyapunov_matrix_and_asymmetry(Am: ArrayLike, Q: ArrayLike) -> tuple[Float2D, float]:
    """:func:`lyapunov_matrix` and the largest ``|P - P^T|`` of the solver's ``P`` before it
    was symmetrised (part of what the certificate reports).

    The solve is ``scipy.linalg.solve_continuous_lyapunov(Am^T, -Q)`` (scipy solves
    ``A X + X A^H = Q``), which is also what ``control.lyap(Am^T, Q)`` computes when slycot is
    not installed.
    """
    from scipy.linalg import solve_continuous_lyapunov

    A = np.asarray(Am, dtype=float)
    Qm = np.asarray(Q, dtype=float)
    P = np.asarray(solve_continuous_lyapunov(np.array(A.T, ndmin=2), -Qm), dtype=float)
    symmetric = np.asarray(0.5 * (P + P.T), dtype=np.float64)
    return symmetric, float(np.abs(P - P.T).max())


def lyapunov_matrix(Am: ArrayLike, Q: ArrayLike) -> Float2D:
    """``P = P^T`` of ``Am^T P + P Am = -Q``: the solver's ``P`` symmetrised as
    ``(P + P^T) / 2``. Not verified here (see the Lyapunov certificate)."""
    return lyapunov_matrix_and_asymmetry(Am, Q)[0]
