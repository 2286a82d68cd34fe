"""All certificates of a design at once: what ``mrac-analysis certify`` prints and the report
stores as ``certificates.json``."""

from __future__ import annotations

import contextlib
import platform
from collections.abc import Mapping
from dataclasses import dataclass, replace
from importlib import metadata
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..control_process import ControlProcess
from ..limits import check_certificate_dimension, check_excitation
from .base import Certificate, to_jsonable
from .decrease import DECREASE, DecreaseCertificate
from .excitation import EXCITATION, ExcitationCertificate
from .lmi import LMI, LMICertificate
from .lyapunov import LYAPUNOV, LyapunovCertificate
from .rank_condition import RANK_CONDITION
from .registry import CERTIFICATES, CertificateKind, CertifyContext, register_certificate

if TYPE_CHECKING:
    from ..design import Design
    from ..simulation import Trajectory

# The built-in certificates, in the order certify computes, prints and stores them; a
# certificate from elsewhere is one register_certificate call (appended after these).
for _kind in (LYAPUNOV, LMI, EXCITATION, DECREASE, RANK_CONDITION):
    register_certificate(_kind)

__all__ = ["CertificateSet", "certify", "software_versions"]


def software_versions() -> dict[str, str]:
    """Versions of this library and the numerical stack (for reproducibility records)."""
    out = {"python": platform.python_version()}
    for package in (
        "mrac-analysis",
        "numpy",
        "scipy",
        "control",
        "cvxpy",
        "sympy",
        "numba",
        "clarabel",
        "matplotlib",
    ):
        try:
            out[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            out[package] = "not installed"
    return out


@dataclass(frozen=True)
class CertificateSet:
    """The structure found and every certificate of one design.

    The registered certificates (:data:`~mrac_analysis.certificates.registry.CERTIFICATES`) by
    name, in registration order: ``certificates["lmi"]``, or as attributes for the built-in
    ones (``certificates.lmi``).

    Attributes
    ----------
    design : Design
    certificates : mapping of str to Certificate
        Every certificate computed, by registered name.
    kinds : tuple of CertificateKind
        What was registered when they were computed (JSON keys, what counts).
    """

    design: Design
    certificates: Mapping[str, Certificate]
    kinds: tuple[CertificateKind, ...]

    def __getitem__(self, name: str) -> Certificate:
        return self.certificates[name]

    def with_certificates(self, **changes: Certificate) -> CertificateSet:
        """A copy with the named certificates replaced (e.g. to see how a failure reads).

        Raises
        ------
        KeyError
            For a name this set has no certificate under.
        """
        unknown = sorted(set(changes) - set(self.certificates))
        if unknown:
            raise KeyError(
                f"no certificate {unknown[0]!r} in this set (it has {', '.join(self.certificates)})"
            )
        return replace(self, certificates={**self.certificates, **changes})

    @property
    def lyapunov(self) -> LyapunovCertificate:
        """``P`` solving ``Am^T P + P Am = -Q`` (float and exact), checked."""
        return cast(LyapunovCertificate, self.certificates[LYAPUNOV.name])

    @property
    def lmi(self) -> LMICertificate:
        """Stability LMI by cvxpy, re-checked in numpy, and the best decay rate."""
        return cast(LMICertificate, self.certificates[LMI.name])

    @property
    def excitation(self) -> ExcitationCertificate:
        """Persistent excitation of the regressor along the nominal run."""
        return cast(ExcitationCertificate, self.certificates[EXCITATION.name])

    @property
    def decrease(self) -> DecreaseCertificate:
        """Lyapunov decrease along the nominal run."""
        return cast(DecreaseCertificate, self.certificates[DECREASE.name])

    @property
    def stability_verified(self) -> bool:
        """Both the Lyapunov and the LMI certificate verified."""
        return self.lyapunov.verified and self.lmi.verified

    @property
    def pe_verified(self) -> bool:
        """The PE certificate verified: the regressor was persistently exciting over the run
        *and* the independent cross-check agreed (not only the eigenvalue computation)."""
        return self.excitation.verified

    @property
    def pe_status(self) -> str:
        """The PE verdict in words: ``yes`` only when verified; ``no`` when the data is not shown
        to be persistently exciting; ``not verified`` when the eigenvalue computation found PE
        but the independent cross-check did not agree (so no claim is made either way)."""
        if self.excitation.verified:
            return "yes"
        if self.excitation.persistently_exciting:
            return "not verified (the cross-check disagrees)"
        return "no"

    def failures(self, *, require_pe: bool = False) -> list[str]:
        """Titles of the certificates that count and did not verify (empty: all verified).

        Every registered certificate counts unless its kind says otherwise: Lyapunov, LMI and
        decrease always; persistent excitation only with ``require_pe`` (it is a property of the
        command signal, not of the design's stability). This is the exit-code rule of
        ``mrac-analysis certify``: 0 exactly when this is empty.
        """
        counted = [
            self.certificates[kind.name]
            for kind in self.kinds
            if kind.counts or (require_pe and kind.name == EXCITATION.name)
        ]
        return [c.title for c in counted if not c.verified]

    def structure_dict(self) -> dict[str, Any]:
        """The structure analysis as JSON-ready values (expressions as sympy-parsable strings)."""
        plant = self.design.plant
        return {
            "states": list(plant.state_names),
            "input": plant.input.name,
            "parameters": list(plant.parameter_names),
            "theta": plant.theta,
            "regressor": [str(r) for r in plant.regressor],
            "A": plant.A,
            "b": plant.b,
            "h": str(plant.h),
            "control_law": (
                str(self.design.control_law())
                if self.design.plant.n_inputs == 1
                else [
                    f"{u} = {_sum(self.design.control_law_terms(j))}"
                    for j, u in enumerate(self.design.plant.inputs)
                ]
            ),
            **_direct_structure(self.design),
        }

    def to_dict(self) -> dict[str, Any]:
        """The JSON document of ``mrac-analysis certify --json`` and ``certificates.json``."""
        design = self.design
        entries = {kind.json_key: self.certificates[kind.name].to_dict() for kind in self.kinds}
        return to_jsonable(
            {
                "scenario": design.name,
                "scenario_hash": design.scenario_hash,
                "versions": software_versions(),
                "structure": self.structure_dict(),
                "gains": {"kx": design.gains.kx, "kr": design.gains.kr},
                "reference_model": {
                    "Am": design.reference.Am,
                    "bm": design.reference.bm,
                    "eigenvalues": [
                        str(complex(v)) for v in np.linalg.eigvals(design.reference.Am)
                    ],
                },
                **entries,
                "stability_verified": self.stability_verified,
                "decrease_verified": self.decrease.verified,
                "persistently_exciting": self.pe_verified,
            }
        )

    def __str__(self) -> str:
        from ..design_text import design_card

        parts = [design_card(self.design), ""]
        for kind in self.kinds:
            parts += [str(self.certificates[kind.name]), ""]
        verdict = "VERIFIED" if self.stability_verified else "NOT VERIFIED"
        decrease = "VERIFIED" if self.decrease.verified else "NOT VERIFIED"
        parts.append(
            f"stability certificates: {verdict}; decrease along the run: {decrease}; "
            f"persistent excitation: {self.pe_status}"
        )
        return "\n".join(parts)

    def _repr_markdown_(self) -> str:
        """How a notebook shows the set: the design's table, each certificate, the verdicts."""
        from ..design_text import design_markdown

        parts = [design_markdown(self.design)]
        parts += [self.certificates[kind.name]._repr_markdown_() for kind in self.kinds]
        parts.append(str(self).splitlines()[-1])
        return "\n\n".join(parts)


def certify(
    design: Design,
    *,
    solver: str | None = None,
    pe_window: float | None = None,
    trajectory: Trajectory | None = None,
    control_process: ControlProcess | bool = False,
) -> CertificateSet:
    """Compute every certificate of ``design``.

    Parameters
    ----------
    design : Design
    solver : str, optional
        cvxpy solver for the LMI and PE certificates (default CLARABEL, else SCS).
    pe_window : float, optional
        PE window length ``T`` in seconds; scanned automatically when omitted.
    trajectory : Trajectory, optional
        The nominal run, if already simulated (otherwise simulated here).
    control_process : ControlProcess or bool
        Where the Lyapunov certificate's ``control.lyap`` cross-check is computed: in this
        process (False), in a :class:`~mrac_analysis.control_process.ControlProcess` started
        at once when a core is free, which imports python-control on it while this one
        simulates (True, what ``mrac-analysis certify`` does), or in the caller's (the
        report's). The results are
        the same either way; with a process the Lyapunov certificate is computed last (it is
        still listed first).
    """
    from ..simulation import simulate

    limits = design.simulation.limits
    # Before simulating: refuse certificates too big to compute (exit 2, naming the limit).
    check_certificate_dimension(
        f"plant.states: {design.plant.n_states} states", design.plant.n_states, limits
    )
    check_excitation(design.simulation.n_recorded, design.plant.n_parameters, limits)
    with contextlib.ExitStack() as stack:
        if control_process is True:
            control_process = stack.enter_context(ControlProcess())
        control_lyap = control_process.lyap if isinstance(control_process, ControlProcess) else None
        run = simulate(design) if trajectory is None else trajectory
        context = CertifyContext(
            design=design,
            run=run,
            solver=solver,
            pe_window=pe_window,
            control_lyap=control_lyap,
        )
        kinds = tuple(k for k in CERTIFICATES.values() if k.applies is None or k.applies(design))
        # The certificates are independent of each other, so the one that may wait for the
        # worker goes last; the set keeps the registration order.
        order = sorted(kinds, key=lambda k: control_lyap is not None and k.name == LYAPUNOV.name)
        computed = {kind.name: kind.compute(context) for kind in order}
    return CertificateSet(
        design=design, certificates={kind.name: computed[kind.name] for kind in kinds}, kinds=kinds
    )


def _direct_structure(design: Design) -> dict[str, Any]:
    """What the structure analysis decided adapts, with the ideal values from the true plant:
    ``form``, ``inputs``, ``Lambda`` (the unknown input gain), ``adapted`` and ``Kx``, ``Kr``,
    ``Theta`` (for a known input gain ``Kx``, ``Kr`` are the fixed ideal gains)."""
    plant = design.plant
    if plant.n_inputs > 1:
        return _inputs_structure(design)
    out: dict[str, Any] = {
        "form": plant.form,
        "inputs": [plant.input.name],
        "adapted": list(plant.adapted),
        "Kx": design.gains.kx,
        "Kr": float(design.gains.kr),
    }
    _, start, stop = plant.block("theta")
    out["Theta"] = plant.theta[start:stop]
    out["Theta_names"] = list(plant.theta_names)
    if plant.is_direct:
        out["Lambda"] = {
            "parameter": str(plant.input_gain),
            "value": plant.Lambda,
            "sign": int(plant.gain_sign),
        }
        out["B"] = plant.b
        out["plant_parameters"] = dict(
            zip(plant.plant_parameter_names, plant.parameter_values.tolist(), strict=True)
        )
    else:
        out["Lambda"] = None
    return out


def _inputs_structure(design: Design) -> dict[str, Any]:
    """:func:`_direct_structure` with several inputs: ``Kx`` (n x m), ``Kr`` (m x m), ``Theta``
    (k x m, on the shared ``Phi``), one ``Lambda`` entry per input (``parameter`` None for a
    known column)."""
    plant = design.plant
    m, w, k = plant.n_inputs, plant.channel_width, plant.n_theta
    return {
        "form": plant.form,
        "inputs": [u.name for u in plant.inputs],
        "adapted": list(plant.adapted),
        "Kx": design.gains.kx,
        "Kr": design.gains.kr,
        "Theta": plant.theta.reshape(m, w)[:, :k].T,
        "Theta_names": [f"Phi{q + 1} = {phi}" for q, phi in enumerate(plant.regressor[:k])],
        "Lambda": [
            {
                "input": u.name,
                "parameter": None if g is None else str(g),
                "value": float(v),
                "sign": int(sign),
            }
            for u, g, v, sign in zip(
                plant.inputs,
                plant.input_gains,
                np.atleast_1d(plant.Lambda),
                np.atleast_1d(plant.gain_sign),
                strict=True,
            )
        ],
        "B": plant.b,
        "plant_parameters": dict(
            zip(plant.plant_parameter_names, plant.parameter_values.tolist(), strict=True)
        ),
    }


def _sum(terms: Any) -> Any:
    """The sum of sympy terms (sympy imported lazily)."""
    import sympy

    return sympy.Add(*terms)
