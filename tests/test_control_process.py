"""control.lyap in a worker process (certificates.control_process): the same answer as here."""

from __future__ import annotations

import control
import numpy as np
import pytest

import mrac_analysis as ma
from mrac_analysis.certificates import certify
from mrac_analysis.certificates.control_process import (
    ControlLyapError,
    ControlLyapProcess,
    control_lyap_here,
)
from mrac_analysis.certificates.lyapunov import lyapunov_certificate


def _matrices() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(16)
    A = rng.normal(size=(4, 4))
    A -= (np.linalg.eigvals(A).real.max() + 0.5) * np.eye(4)
    M = rng.normal(size=(4, 4))
    return A, M @ M.T + 4 * np.eye(4)


def test_worker_answers_bit_for_bit():
    """Exact replay: the same library on the same bits in another process."""
    A, Q = _matrices()
    with ControlLyapProcess() as worker:
        P = worker(A, Q)
    np.testing.assert_array_equal(P, np.asarray(control.lyap(A, Q), dtype=float))


def test_worker_error_reads_as_control_s():
    A, Q = _matrices()
    with pytest.raises(Exception) as here:
        control.lyap(A, Q[:3, :3])
    with ControlLyapProcess() as worker, pytest.raises(ControlLyapError) as there:
        worker(A, Q[:3, :3])
    assert str(there.value) == str(here.value)


def test_dead_worker_is_replaced_by_a_solve_here():
    A, Q = _matrices()
    worker = ControlLyapProcess()
    assert worker._process is not None
    worker._process.kill()
    np.testing.assert_array_equal(worker(A, Q), control_lyap_here(A, Q))
    worker.close()  # asked already: nothing left to end


def test_unasked_worker_is_ended():
    worker = ControlLyapProcess()
    process = worker._process
    assert process is not None
    worker.close()
    assert process.returncode is not None


def test_certificate_with_the_worker_is_the_same(lesson):
    here = lyapunov_certificate(lesson.reference.Am, lesson.Q)
    with ControlLyapProcess() as worker:
        there = lyapunov_certificate(lesson.reference.Am, lesson.Q, control_lyap=worker)
        assert worker._process is None  # it was asked
    assert there.to_dict() == here.to_dict()


def test_certify_with_a_control_process_is_the_same(lesson, lesson_run):
    here = certify(lesson, trajectory=lesson_run).to_dict()
    # A design of its own: the Lyapunov certificate is cached per design, and this one must
    # be computed with the worker.
    fresh = ma.load_scenario()
    there = certify(fresh, trajectory=lesson_run, control_process=True).to_dict()
    assert there == here
    assert list(there) == list(here)
