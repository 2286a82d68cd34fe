"""Certificates: Lyapunov ``P``, stability LMI, persistent excitation, decrease along a run.

Each is an object saying what was checked, by which method, with what margin, and whether an
independent numerical re-check confirmed it — never a bare boolean.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .base import Certificate, to_jsonable
from .bundle import CertificateSet, certify
from .decrease import DecreaseCertificate, decrease_certificate
from .excitation import ExcitationCertificate, excitation_certificate, gram_windows, scan_windows
from .lmi import LMICertificate, check_lmi, lmi_certificate
from .lyapunov import LyapunovCertificate, design_lyapunov, exact_lyapunov
from .lyapunov import lyapunov_certificate as _lyapunov_from_matrices

if TYPE_CHECKING:
    from ..design import Design

__all__ = [
    "Certificate",
    "CertificateSet",
    "DecreaseCertificate",
    "ExcitationCertificate",
    "LMICertificate",
    "LyapunovCertificate",
    "certify",
    "check_lmi",
    "decrease_certificate",
    "exact_lyapunov",
    "excitation_certificate",
    "gram_windows",
    "lmi_certificate",
    "lyapunov_certificate",
    "scan_windows",
    "to_jsonable",
]


def lyapunov_certificate(design_or_Am: Design | Any, Q: Any = None) -> LyapunovCertificate:
    """``P`` solving ``Am^T P + P Am = -Q``, verified (lesson section 5, problem 4).

    Pass a :class:`~mrac_analysis.design.Design` (its ``Am`` and ``Q``), or ``Am`` and ``Q``.
    """
    from ..design import Design

    if isinstance(design_or_Am, Design):
        if Q is not None:
            raise TypeError("lyapunov_certificate(design) takes no Q: the design has one")
        return design_lyapunov(design_or_Am)
    if Q is None:
        raise TypeError("lyapunov_certificate(Am, Q): Q is required with a matrix Am")
    return _lyapunov_from_matrices(design_or_Am, Q)
