"""LMI stability certificate of the reference model (lesson section 5, problem 4)."""

from __future__ import annotations

import json
from typing import Any

import control
import numpy as np
import pytest

from mrac_analysis.certificates import _solvers
from mrac_analysis.certificates import lmi as lmi_module
from mrac_analysis.certificates.lmi import LMICertificate, check_lmi, lmi_certificate
from mrac_analysis.exceptions import SolverError

LESSON_AM = np.array([[0.0, 1.0], [-4.0, -3.0]])
LESSON_P = np.array([[29 / 24, 1 / 8], [1 / 8, 5 / 24]])


def _random_matrix(seed: int, n: int, max_real_part: float) -> np.ndarray:
    """A random matrix shifted so that its spectral abscissa is ``max_real_part``."""
    r = np.random.default_rng(seed).standard_normal((n, n))
    return r - (np.max(np.linalg.eigvals(r).real) - max_real_part) * np.eye(n)


def _numpy_recheck(am: np.ndarray, p: np.ndarray) -> tuple[float, float]:
    """The test's own re-check: lambda_min(P) and lambda_max(Am^T P + P Am)."""
    ps = 0.5 * (p + p.T)
    lmi = am.T @ ps + ps @ am
    return float(np.linalg.eigvalsh(ps)[0]), float(np.linalg.eigvalsh(0.5 * (lmi + lmi.T))[-1])


@pytest.mark.parametrize("n", range(1, 9))
@pytest.mark.parametrize("seed", [0, 1])
def test_random_hurwitz_matrices_are_certified(n: int, seed: int) -> None:
    am = _random_matrix(100 * seed + n, n, -0.5)
    cert = lmi_certificate(am)
    assert cert.status == "optimal"
    assert cert.verified
    assert cert.P is not None
    p_min, lmi_max = _numpy_recheck(am, cert.P)
    # verified promises P >= eps I and Am^T P + P Am <= -eps I with room: strict comparisons.
    assert p_min > cert.eps
    assert lmi_max < -cert.eps
    assert np.max(np.linalg.eigvalsh(cert.P)) <= 1.0 + 1e-7  # normalisation P <= I, solver tol 1e-8
    assert cert.margin > 0
    # Supremum of the decay rate is -max Re eig = 0.5; the rate is tried 5e-8 below it first, and
    # the bracket narrows to 1e-6 relative when that does not verify (solver accuracy ~1e-8).
    assert cert.decay_rate is not None
    assert cert.decay_rate <= 0.5 * (1 + 1e-9)
    assert cert.decay_rate == pytest.approx(0.5, rel=1e-4)


@pytest.mark.parametrize("n", range(1, 9))
def test_random_unstable_matrices_are_not_certified(n: int) -> None:
    am = _random_matrix(7 + n, n, 0.3)
    assert np.max(np.linalg.eigvals(am).real) > 0.1
    cert = lmi_certificate(am)
    assert not cert.verified
    assert not cert.feasible or cert.status != "optimal"
    assert cert.status  # a status string is reported, not an exception
    assert cert.decay_rate is None
    assert any("status" in note for note in cert.notes)


def test_lesson_decay_rate_matches_spectral_abscissa() -> None:
    cert = lmi_certificate(LESSON_AM)
    # s^2 + 3 s + 4 = 0: eigenvalues (-3 +/- i sqrt(7)) / 2, so max Re eig = -1.5 (not -1).
    assert cert.spectral_abscissa == pytest.approx(-1.5, abs=1e-12)  # eig rounding ~1e-15
    assert cert.verified
    assert cert.decay_rate is not None
    assert cert.decay_rate == pytest.approx(1.5, abs=1e-4)  # 5e-8 relative below the supremum
    assert cert.decay_rate <= 1.5
    # The lesson's P (Q = I) certifies alpha = 1/(2 lambda_max(P)), since then
    # Am^T P + P Am + 2 alpha P = -I + 2 alpha P <= 0 (margin 0 up to rounding); the optimised
    # rate must do better.
    lesson_alpha = 1.0 / (2.0 * np.max(np.linalg.eigvalsh(LESSON_P)))
    assert check_lmi(LESSON_AM, LESSON_P, alpha=lesson_alpha)[1] >= -1e-12
    assert cert.decay_rate > lesson_alpha


def test_lesson_lyapunov_solution_passes_check_lmi() -> None:
    p = control.lyap(LESSON_AM.T, np.eye(2))
    # control.lyap solves A X + X A^T + Q = 0; with A = Am^T this is Am^T P + P Am = -I.
    np.testing.assert_allclose(p, LESSON_P, rtol=0, atol=1e-12)  # 2x2 Bartels-Stewart rounding
    residual = LESSON_AM.T @ p + p @ LESSON_AM + np.eye(2)
    assert np.max(np.abs(residual)) < 1e-12  # residual test as in harold
    p_margin, lmi_margin = check_lmi(LESSON_AM, p)
    assert p_margin > 0
    assert lmi_margin == pytest.approx(1.0, abs=1e-12)  # Am^T P + P Am = -I exactly
    p_margin_eps, lmi_margin_eps = check_lmi(LESSON_AM, p, eps=0.5)
    assert p_margin_eps == pytest.approx(p_margin - 0.5, abs=1e-15)
    assert lmi_margin_eps == pytest.approx(0.5, abs=1e-12)


def test_check_lmi_symmetrises_and_rejects_bad_input() -> None:
    skew = np.array([[0.0, 1.0], [-1.0, 0.0]])
    assert check_lmi(LESSON_AM, LESSON_P + skew) == pytest.approx(check_lmi(LESSON_AM, LESSON_P))
    with pytest.raises(ValueError, match="P must have the shape"):
        check_lmi(LESSON_AM, np.eye(3))
    with pytest.raises(ValueError, match="Am has non-finite"):
        check_lmi(np.array([[np.nan, 0.0], [0.0, -1.0]]), np.eye(2))


@pytest.mark.parametrize(
    "am",
    [np.diag([-1e-9, -1.0]), np.array([[-1e-9, 1.0], [0.0, -1.0]])],
    ids=["diagonal", "coupled"],
)
def test_eigenvalue_near_zero_is_not_verified(am: np.ndarray) -> None:
    cert = lmi_certificate(am)
    assert not cert.verified
    assert np.isfinite(cert.condition_number)
    assert cert.condition_number >= 1.0
    assert "condition_number" in cert.to_dict()
    assert cert.spectral_abscissa == pytest.approx(-1e-9, rel=1e-6)


def test_defective_matrix_near_zero_is_not_verified() -> None:
    cert = lmi_certificate(np.array([[-1e-9, 1.0], [0.0, -1e-9]]))
    assert not cert.verified
    assert cert.condition_number > lmi_module.DEFECTIVE_CONDITION
    assert any("defective" in note for note in cert.notes)


def test_jordan_block_is_certified_with_decay_rate_below_supremum() -> None:
    cert = lmi_certificate(np.array([[-1.0, 1.0], [0.0, -1.0]]))
    assert cert.verified
    assert cert.condition_number > lmi_module.DEFECTIVE_CONDITION
    # For a Jordan block the supremum 1 is not attained and P degenerates as alpha -> 1, so the
    # verified rate stops where the margin falls under solver accuracy (about 1 - 1e-3 or better).
    assert cert.decay_rate is not None
    assert 0.99 < cert.decay_rate < 1.0


def test_a_normal_Am_gets_its_decay_rate_from_one_solve(monkeypatch: pytest.MonkeyPatch) -> None:
    """The rate is tried just below the supremum -max Re eig(Am) = 1.5 (the eigenvalues): for the
    lesson the first candidate verifies, so the certificate costs the margin solve and one more
    (the bisection took 21). The reported rate is a true decay rate by an independent proof:
    ``P = lyap((Am + alpha I)^T, I)`` gives ``Am^T P + P Am + 2 alpha P = -I``."""
    calls = []
    real_solve = lmi_module.solve

    def counting(problem: object, solver: str) -> str:
        calls.append(solver)
        return real_solve(problem, solver)

    monkeypatch.setattr(lmi_module, "solve", counting)
    cert = lmi_certificate(LESSON_AM)
    assert len(calls) == 2
    assert cert.decay_rate == 1.5 * (1 - lmi_module.DECAY_GAPS[0])
    assert cert.decay_rate_text() == "1.4999999"  # below the supremum at 8 digits
    assert any("after 1 SDP solve," in note for note in cert.notes)
    rate = cert.decay_rate
    shifted = control.lyap((LESSON_AM + rate * np.eye(2)).T, np.eye(2))
    assert np.linalg.eigvalsh(shifted)[0] > 0
    assert check_lmi(LESSON_AM, shifted, alpha=rate)[1] == pytest.approx(1.0, abs=1e-6)


def test_the_decay_rate_never_exceeds_the_supremum_and_a_failing_candidate_is_bracketed(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """When the nearest candidates do not verify (here: refused above 1.4), the rate falls to the
    next verified one and the bracket narrows to ``bisection_tol``: the largest verified alpha
    below 1.4, never one that failed."""
    real_verified = lmi_module._verified_at

    def refuse_above(am: np.ndarray, p: object, alpha: float, eps: float) -> tuple[bool, float]:
        ok, margin = real_verified(am, p, alpha, eps)
        return (ok and alpha <= 1.4), margin

    monkeypatch.setattr(lmi_module, "_verified_at", refuse_above)
    cert = lmi_certificate(LESSON_AM, bisection_tol=1e-6)
    assert cert.verified
    assert cert.decay_rate is not None
    assert 1.4 - 1.5e-6 <= cert.decay_rate <= 1.4


def test_decay_rate_can_be_skipped() -> None:
    cert = lmi_certificate(LESSON_AM, decay_rate=False)
    assert cert.verified
    assert cert.decay_rate is None


def test_scs_can_be_requested() -> None:
    cert = lmi_certificate(LESSON_AM, solver="scs", decay_rate=False)
    assert cert.solver == "SCS"
    # SCS is accurate to ~1e-5, far below the lesson's margin of ~0.4: still verifiable in numpy.
    assert cert.verified


@pytest.mark.parametrize("name", ["NOT_A_SOLVER", "MOSEK"])
def test_missing_solver_raises_with_alternatives(name: str) -> None:
    import cvxpy

    if name in cvxpy.installed_solvers():
        pytest.skip(f"{name} is installed here")
    with pytest.raises(SolverError) as info:
        lmi_certificate(LESSON_AM, solver=name)
    message = str(info.value)
    assert name in message
    assert "CLARABEL" in message
    # The advice is what is true here: Clarabel is installed (a dependency), so the message says
    # so and does not tell the user to install it (issue 15).
    assert "CLARABEL" in cvxpy.installed_solvers()
    assert "CLARABEL, the default, is installed" in message
    assert "pip install" not in message


def test_the_install_hint_when_clarabel_is_missing(monkeypatch: pytest.MonkeyPatch) -> None:
    import cvxpy

    monkeypatch.setattr(cvxpy, "installed_solvers", lambda: ["SCS", "OSQP"])
    with pytest.raises(SolverError) as info:
        lmi_certificate(LESSON_AM, solver="MOSEK")
    assert "pip install clarabel" in str(info.value)
    monkeypatch.setattr(cvxpy, "installed_solvers", lambda: ["OSQP"])
    with pytest.raises(SolverError, match=r"none of the preferred solvers .*pip install clarabel"):
        lmi_certificate(LESSON_AM)


def test_solver_without_sdp_support_is_refused() -> None:
    import cvxpy

    if "OSQP" not in cvxpy.installed_solvers():
        pytest.skip("OSQP not installed")
    with pytest.raises(SolverError, match="cannot solve semidefinite"):
        lmi_certificate(LESSON_AM, solver="OSQP")


def test_optimal_inaccurate_is_a_solution_not_a_certificate(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    real_solve = lmi_module.solve

    def inaccurate(problem: object, solver: str) -> str:
        real_solve(problem, solver)
        return "optimal_inaccurate"

    monkeypatch.setattr(lmi_module, "solve", inaccurate)
    cert = lmi_certificate(LESSON_AM)
    assert cert.status == "optimal_inaccurate"
    assert cert.feasible
    assert cert.P is not None
    assert not cert.verified
    assert cert.decay_rate is None
    assert any("optimal_inaccurate" in note for note in cert.notes)


def test_solver_failure_is_reported_in_the_certificate(monkeypatch: pytest.MonkeyPatch) -> None:
    def failing(problem: object, solver: str) -> str:
        raise SolverError(f"solver {solver} failed: numerical trouble")

    monkeypatch.setattr(lmi_module, "solve", failing)
    cert = lmi_certificate(LESSON_AM)
    assert cert.status == "solver_error"
    assert not cert.verified
    assert cert.P is None
    assert any("numerical trouble" in note for note in cert.notes)


def test_solve_reraises_cvxpy_errors_from_the_original() -> None:
    import cvxpy

    class Broken:
        def solve(self, solver: str) -> None:
            raise cvxpy.error.SolverError("boom")

    with pytest.raises(SolverError, match="CLARABEL failed: boom") as info:
        _solvers.solve(Broken(), "CLARABEL")
    assert isinstance(info.value.__cause__, cvxpy.error.SolverError)


@pytest.mark.parametrize(
    ("am", "match"),
    [
        (np.ones((2, 3)), "square"),
        (np.array([[np.inf]]), "non-finite"),
        (np.array([[1j]]), "real"),
        (np.zeros((0, 0)), "square"),
    ],
)
def test_invalid_matrices_are_rejected(am: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        lmi_certificate(am)


@pytest.mark.parametrize("kwargs", [{"eps": 0.0}, {"eps": -1.0}, {"bisection_tol": float("nan")}])
def test_invalid_options_are_rejected(kwargs: dict[str, Any]) -> None:
    with pytest.raises(ValueError):
        lmi_certificate(LESSON_AM, **kwargs)


def test_unknown_keywords_are_rejected() -> None:
    with pytest.raises(TypeError):
        lmi_certificate(LESSON_AM, tolerance=1e-3)  # type: ignore[call-arg]
    with pytest.raises(TypeError):
        check_lmi(LESSON_AM, LESSON_P, margin=0.0)  # type: ignore[call-arg]
    with pytest.raises(TypeError):
        lmi_certificate(LESSON_AM, 1e-6)  # type: ignore[call-arg]


@pytest.mark.parametrize(
    ("am", "verdict"),
    [(LESSON_AM, "VERIFIED"), (np.array([[0.5]]), "NOT VERIFIED")],
)
def test_to_dict_is_json_and_str_is_readable(am: np.ndarray, verdict: str) -> None:
    cert = lmi_certificate(am)
    assert isinstance(cert, LMICertificate)
    data = cert.to_dict()
    text = json.dumps(data, allow_nan=False)
    assert json.loads(text)["status"] == cert.status
    summary = str(cert)
    assert summary.splitlines()[0] == f"LMI certificate: {verdict}"
    assert "max Re eig(Am)" in summary
