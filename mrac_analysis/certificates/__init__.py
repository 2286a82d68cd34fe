"""Certificates: Lyapunov ``P``, stability LMI, persistent excitation, decrease along a run.

``certify`` computes every registered certificate (:mod:`~mrac_analysis.certificates.registry`):
a new one is one file declaring a :class:`CertificateKind` and one :func:`register_certificate`.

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
from .registry import (
    CERTIFICATES,
    CertificateKind,
    CertifyContext,
    register_certificate,
    unregister_certificate,
)

if TYPE_CHECKING:
    from ..design import Design

__all__ = [
    "CERTIFICATES",
    "Certificate",
    "CertificateKind",
    "CertificateSet",
    "CertifyContext",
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
    "register_certificate",
    "scan_windows",
    "to_jsonable",
    "unregister_certificate",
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
