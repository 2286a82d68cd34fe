"""The certificates ``certify`` computes, in one registry: a new certificate is one file and one
:func:`register_certificate` call.

A :class:`CertificateKind` says how to compute its certificate from a :class:`CertifyContext`
(the design, the nominal run, the solver and the PE window), the key of its entry in the JSON
document, and whether it counts in the verdict of ``mrac-analysis certify`` (exit 0 exactly when
every counted certificate verified). ``certify`` computes the registered kinds in registration
order; the text output, ``certify --json`` and the report's ``certificates.json`` list them in
that order.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .._typing import Float2D
    from ..design import Design
    from ..simulation import Trajectory
    from .base import Certificate

__all__ = [
    "CERTIFICATES",
    "CertificateKind",
    "CertifyContext",
    "register_certificate",
    "unregister_certificate",
]


@dataclass(frozen=True)
class CertifyContext:
    """What a certificate may be computed from.

    Attributes
    ----------
    design : Design
    run : Trajectory
        The nominal closed-loop run (simulated once for every certificate).
    solver : str or None
        The cvxpy solver the user asked for (None: the default, Clarabel).
    pe_window : float or None
        The PE window the user asked for (None: scanned automatically).
    control_lyap : callable or None
        Where the Lyapunov certificate's ``control.lyap`` cross-check is computed (None: in
        this process; see :mod:`mrac_analysis.control_process`).
    """

    design: Design
    run: Trajectory
    solver: str | None = None
    pe_window: float | None = None
    control_lyap: Callable[[Float2D, Float2D], Float2D] | None = None


@dataclass(frozen=True)
class CertificateKind:
    """One registered certificate.

    Attributes
    ----------
    name : str
        Registry key and attribute name on :class:`~mrac_analysis.certificates.CertificateSet`
        (``certificates.lmi``, or ``certificates["lmi"]``).
    json_key : str
        Key of its entry in the JSON document.
    compute : callable
        ``compute(context) -> Certificate``.
    counts : bool
        Whether a certificate that does not verify makes ``certify`` exit 1. Persistent excitation
        does not (it is a property of the command, not of stability): ``--require-pe`` counts it.
    applies : callable, optional
        ``applies(design) -> bool``: whether the certificate belongs to the design at all (the
        rank condition only to a concurrent-learning design); None: to every design.
    """

    name: str
    json_key: str
    compute: Callable[[CertifyContext], Certificate]
    counts: bool = True
    applies: Callable[[Design], bool] | None = None


CERTIFICATES: dict[str, CertificateKind] = {}
"""The registered certificates by name, in the order ``certify`` computes and prints them."""


def register_certificate(kind: CertificateKind) -> CertificateKind:
    """Add ``kind`` to :data:`CERTIFICATES` (after those registered before it).

    Raises
    ------
    TypeError
        For something that is not a :class:`CertificateKind` or has no ``compute``.
    ValueError
        For a name or JSON key another certificate has, or one that the certificate set's own
        attributes or document use.
    """
    if not isinstance(kind, CertificateKind) or not callable(kind.compute):
        raise TypeError(f"register_certificate: expected a CertificateKind, got {kind!r}")
    if not kind.name.isidentifier():
        raise ValueError(f"register_certificate: name must be an identifier, got {kind.name!r}")
    for other in CERTIFICATES.values():
        if kind.name == other.name or kind.json_key == other.json_key:
            raise ValueError(
                f"register_certificate: {kind.name!r} ({kind.json_key!r}) is taken by "
                f"{other.name!r} ({other.json_key!r})"
            )
    if kind.name in _RESERVED or kind.json_key in _RESERVED:
        raise ValueError(f"register_certificate: {kind.name!r} names a field of the set itself")
    CERTIFICATES[kind.name] = kind
    return kind


def unregister_certificate(name: str) -> None:
    """Remove the certificate registered as ``name`` (KeyError if there is none)."""
    del CERTIFICATES[name]


_RESERVED = frozenset(
    {
        "design",
        "certificates",
        "scenario",
        "scenario_hash",
        "versions",
        "structure",
        "gains",
        "reference_model",
        "stability_verified",
        "decrease_verified",
        "persistently_exciting",
    }
)
