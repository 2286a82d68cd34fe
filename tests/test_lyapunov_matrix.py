"""One ``P``: the simulation's ``lyapunov_matrix`` is the certificate's, and it solves the equation.

Expected values: the lesson's exact ``P`` for ``Am = [[0, 1], [-4, -3]]``, ``Q = I`` (solved by
hand, ``[[29/24, 1/8], [1/8, 5/24]]``), residuals of random Hurwitz matrices, and python-control's
solver against the certificate's independent cross-check (LU on the vectorised equation).
"""

from __future__ import annotations

import sys

import numpy as np
import pytest

from mrac_analysis.certificates import lyapunov_certificate
from mrac_analysis.lyapunov_equation import lyapunov_matrix, lyapunov_matrix_and_asymmetry
from mrac_analysis.simulation.kernels import kernel_lyapunov_matrix

LESSON_AM = np.array([[0.0, 1.0], [-4.0, -3.0]])


def test_lesson_P_is_the_exact_solution() -> None:
    P = lyapunov_matrix(LESSON_AM, np.eye(2))
    np.testing.assert_allclose(P, [[29 / 24, 1 / 8], [1 / 8, 5 / 24]], rtol=1e-14)
    residual = LESSON_AM.T @ P + P @ LESSON_AM + np.eye(2)
    assert np.abs(residual).max() <= 1e-14


@pytest.mark.parametrize("seed", range(5))
def test_random_hurwitz_residual_symmetry_definiteness(seed: int) -> None:
    import control

    rng = np.random.default_rng(seed)
    n = 4
    M = rng.normal(size=(n, n))
    Am = M - (np.abs(np.linalg.eigvals(M).real).max() + 0.5) * np.eye(n)  # Hurwitz
    B = rng.normal(size=(n, n))
    Q = B @ B.T + np.eye(n)
    P, asymmetry = lyapunov_matrix_and_asymmetry(Am, Q)
    residual = np.linalg.norm(Am.T @ P + P @ Am + Q) / np.linalg.norm(Q)
    assert residual < 1e-12
    assert asymmetry < 1e-10 * np.abs(P).max()
    np.testing.assert_array_equal(P, P.T)
    assert np.linalg.eigvalsh(P)[0] > 0
    np.testing.assert_allclose(P, control.lyap(Am.T, Q), rtol=1e-9, atol=1e-12)


def test_the_certificate_checks_the_simulations_P(lesson) -> None:
    P = lyapunov_matrix(lesson.reference.Am, lesson.Q)
    np.testing.assert_array_equal(lyapunov_certificate(lesson).P, P)
    np.testing.assert_array_equal(kernel_lyapunov_matrix(lesson), P)
    assert lyapunov_certificate(lesson).verified


def test_a_disagreeing_cross_check_fails_the_certificate(monkeypatch) -> None:
    from mrac_analysis.certificates import lyapunov as lyapunov_module

    monkeypatch.setattr(
        lyapunov_module, "vectorised_lyapunov", lambda A, Q: lyapunov_matrix(A, Q) * (1 + 1e-6)
    )
    cert = lyapunov_certificate(LESSON_AM, np.eye(2))
    assert not cert.verified
    assert any("the vectorised solve's P differs" in note for note in cert.notes)
    monkeypatch.undo()
    assert lyapunov_certificate(LESSON_AM, np.eye(2)).verified


def test_a_disagreeing_control_lyap_fails_the_certificate(monkeypatch) -> None:
    import control

    monkeypatch.setattr(control, "lyap", lambda A, Q: lyapunov_matrix(A.T, Q) * (1 + 1e-6))
    cert = lyapunov_certificate(LESSON_AM, np.eye(2))
    assert not cert.verified
    assert any("control.lyap's P differs" in note for note in cert.notes)


@pytest.mark.parametrize("seed", range(5))
def test_the_vectorised_cross_check_is_an_independent_solver(seed: int) -> None:
    """The cross-check (LU on the n(n+1)/2 upper-triangle equations) against python-control and
    the residual: a different algorithm that finds the same P to rounding."""
    import control

    from mrac_analysis.certificates.lyapunov import vectorised_lyapunov

    rng = np.random.default_rng(10 + seed)
    n = 1 + seed
    M = rng.normal(size=(n, n))
    Am = M - (np.abs(np.linalg.eigvals(M).real).max() + 0.5) * np.eye(n)
    B = rng.normal(size=(n, n))
    Q = B @ B.T + np.eye(n)
    P = vectorised_lyapunov(Am, Q)
    np.testing.assert_array_equal(P, P.T)
    assert np.linalg.norm(Am.T @ P + P @ Am + Q) / np.linalg.norm(Q) < 1e-12
    np.testing.assert_allclose(P, control.lyap(Am.T, Q), rtol=1e-9, atol=1e-12)
    lesson = vectorised_lyapunov(LESSON_AM, np.eye(2))
    np.testing.assert_allclose(lesson, [[29 / 24, 1 / 8], [1 / 8, 5 / 24]], rtol=1e-14)


@pytest.mark.filterwarnings("ignore:Input .a. has an eigenvalue pair:RuntimeWarning")
def test_a_singular_lyapunov_operator_is_not_verified() -> None:
    """Eigenvalues +1 and -1 sum to zero: the vectorised equation is singular, and the
    certificate says so instead of raising."""
    cert = lyapunov_certificate(np.diag([1.0, -1.0]), np.eye(2))
    assert not cert.verified
    assert any("the vectorised solve's P differs from this P by inf" in n for n in cert.notes)


def _loads_control(code: str) -> bool:
    """Whether a fresh interpreter running ``code`` (after ``import mrac_analysis as ma``) ends
    with python-control imported."""
    import subprocess

    script = f"import sys, mrac_analysis as ma\n{code}\nprint('control' in sys.modules)\n"
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    return out.stdout.strip() == "True"


def test_the_simulate_path_does_not_import_control() -> None:
    assert not _loads_control(
        "from mrac_analysis.simulation.kernels import kernel_lyapunov_matrix\n"
        "kernel_lyapunov_matrix(ma.load_scenario())"
    )


def test_the_lyapunov_certificate_cross_checks_with_python_control() -> None:
    """The design card's lyap: the certificate calls python-control (it is imported)."""
    assert _loads_control(
        "from mrac_analysis.certificates import lyapunov_certificate\n"
        "assert lyapunov_certificate(ma.load_scenario()).verified"
    )
