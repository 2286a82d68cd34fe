"""The plug-in proof for certificates: one defined here, registered with one call, is computed by
``certify``, printed, stored in the JSON document and counted in the exit code, with no other file
edited; the registry is restored afterwards.

The test certificate bounds the estimates along the nominal run, ``max_t ||thetahat(t)|| <= B``.
Its expected verdicts come from the lesson's own numbers, not from the code under test: over the
first 5 s the lesson's estimates rise from 0 to ``||thetahat|| = 0.31`` on their way to
``theta = (1, 0.8)``, so a bound of 100 holds and a bound of 0.01 does not.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pytest

import mrac_analysis as ma
from mrac_analysis.certificates import (
    CERTIFICATES,
    Certificate,
    CertificateKind,
    CertifyContext,
    register_certificate,
)
from mrac_analysis.cli import main
from mrac_analysis.scenario import design_with

BUILT_IN = ["lyapunov", "lmi", "excitation", "decrease", "rank_condition"]
ON_THE_LESSON = ["lyapunov", "lmi", "excitation", "decrease"]  # rank_condition: its law only


@dataclass(frozen=True, kw_only=True)
class EstimateBoundCertificate(Certificate):
    """``max_t ||thetahat(t)|| <= bound`` along the run; ``margin = bound - max``."""

    bound: float
    largest: float

    @property
    def title(self) -> str:
        return "Estimate bound"


BOUND = {"value": 100.0}


def estimate_bound(context: CertifyContext) -> EstimateBoundCertificate:
    largest = float(np.max(np.linalg.norm(context.run.theta_hat, axis=1)))
    bound = BOUND["value"]
    return EstimateBoundCertificate(
        verified=largest <= bound,
        checked=f"max_t ||thetahat(t)|| <= {bound:g}",
        margin=bound - largest,
        method="numpy, along the nominal run",
        bound=bound,
        largest=largest,
    )


KIND = CertificateKind("estimate_bound", "estimate_bound", estimate_bound)


@pytest.fixture
def registered() -> Iterator[CertificateKind]:
    saved = dict(CERTIFICATES)
    try:
        yield register_certificate(KIND)
    finally:
        CERTIFICATES.clear()
        CERTIFICATES.update(saved)
        BOUND["value"] = 100.0


@pytest.fixture(scope="module")
def short(lesson: ma.Design) -> ma.Design:
    return design_with(lesson, {"simulation.t_final": 5.0})


def test_the_registry_is_restored() -> None:
    assert list(CERTIFICATES) == BUILT_IN


def test_certify_computes_prints_and_stores_the_registered_certificate(registered, short):
    certificates = ma.certify(short)
    assert list(certificates.certificates) == [*ON_THE_LESSON, "estimate_bound"]
    found = certificates["estimate_bound"]
    assert isinstance(found, EstimateBoundCertificate)
    # Computed from the nominal run certify simulated: the same as from a run of our own.
    own = ma.simulate(short)
    assert found.largest == float(np.max(np.linalg.norm(own.theta_hat, axis=1)))
    assert 0.01 < found.largest < 100 and found.verified
    text = str(certificates)
    assert "Estimate bound: VERIFIED" in text
    assert text.index("Estimate bound") > text.index(certificates.decrease.title)
    document = certificates.to_dict()
    assert list(document)[list(document).index("lyapunov_decrease") + 1] == "estimate_bound"
    assert document["estimate_bound"]["largest"] == pytest.approx(found.largest, rel=0)
    assert certificates.failures() == []


def test_a_failing_registered_certificate_fails_certify(registered, short, capsys):
    BOUND["value"] = 0.01  # below the lesson's estimates (0.31 at 5 s, about 1.28 at 20 s)
    certificates = ma.certify(short)
    assert certificates.failures() == ["Estimate bound"]
    assert main(["certify", "lesson-18-2"]) == 1  # every built-in certificate verifies
    out = capsys.readouterr().out
    assert "Estimate bound: NOT VERIFIED" in out
    assert main(["certify", "lesson-18-2", "--json"]) == 1
    printed = json.loads(capsys.readouterr().out)
    assert printed["estimate_bound"]["verified"] is False
    assert printed["estimate_bound"]["bound"] == 0.01


def test_without_registration_certify_has_only_the_built_in_certificates(short):
    assert list(ma.certify(short).certificates) == ON_THE_LESSON


def test_registration_refuses_a_taken_name_or_key(registered):
    with pytest.raises(ValueError, match="taken by 'estimate_bound'"):
        register_certificate(KIND)
    with pytest.raises(ValueError, match="taken by 'excitation'"):
        register_certificate(CertificateKind("other", "pe", estimate_bound))
    with pytest.raises(ValueError, match="field of the set itself"):
        register_certificate(CertificateKind("design", "x", estimate_bound))
    with pytest.raises(TypeError, match="expected a CertificateKind"):
        register_certificate(estimate_bound)  # type: ignore[arg-type]


def test_with_certificates_replaces_by_name_only(short):
    certificates = ma.certify(short)
    failing = dataclasses.replace(certificates.lmi, verified=False)
    changed = certificates.with_certificates(lmi=failing)
    assert changed.lmi is failing and certificates.lmi.verified
    assert changed.failures() == [failing.title]
    with pytest.raises(KeyError, match="no certificate 'lmj'"):
        certificates.with_certificates(lmj=failing)
