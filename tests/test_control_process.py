"""python-control in a worker process (mrac_analysis.control_process): the answers this process
would compute, bit for bit (exact replay: the same library on the same bits elsewhere)."""

from __future__ import annotations

import control
import numpy as np
import pytest

import mrac_analysis as ma
from mrac_analysis.certificates import certify
from mrac_analysis.certificates.lyapunov import lyapunov_certificate
from mrac_analysis.control_process import (
    ControlCallError,
    ControlProcess,
    control_lyap_here,
    stability_margins_here,
)
from mrac_analysis.margins import ideal_margins
from mrac_analysis.margins.ideal import _loop_matrices


def _matrices() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(16)
    A = rng.normal(size=(4, 4))
    A -= (np.linalg.eigvals(A).real.max() + 0.5) * np.eye(4)
    M = rng.normal(size=(4, 4))
    return A, M @ M.T + 4 * np.eye(4)


def test_worker_answers_bit_for_bit(lesson):
    A, Q = _matrices()
    loop = _loop_matrices(lesson, 0)
    with ControlProcess(start=True) as worker:
        P = worker.lyap(A, Q)
        margins = worker.stability_margins(*loop)
        P_again = worker.lyap(A, Q)  # one worker answers any number of calls
        assert worker._process is not None  # answered by the worker, not by the fallback
    np.testing.assert_array_equal(P, np.asarray(control.lyap(A, Q), dtype=float))
    np.testing.assert_array_equal(P_again, P)
    expected = control.stability_margins(control.ss(*loop))
    # assert_array_equal: the phase crossover of a loop without one is nan in both
    np.testing.assert_array_equal(margins, np.array(expected, dtype=float))
    np.testing.assert_array_equal(margins, stability_margins_here(*loop))


def test_worker_error_reads_as_control_s():
    A, Q = _matrices()
    with pytest.raises(Exception) as here:
        control.lyap(A, Q[:3, :3])
    with ControlProcess(start=True) as worker:
        with pytest.raises(ControlCallError) as there:
            worker.lyap(A, Q[:3, :3])
        assert str(there.value) == str(here.value)
        np.testing.assert_array_equal(worker.lyap(A, Q), control_lyap_here(A, Q))  # still up


def test_dead_worker_is_replaced_by_calls_here():
    A, Q = _matrices()
    worker = ControlProcess(start=True)
    assert worker._process is not None
    worker._process.kill()
    np.testing.assert_array_equal(worker.lyap(A, Q), control_lyap_here(A, Q))
    assert worker._process is None  # the later calls are made here too
    np.testing.assert_array_equal(worker.lyap(A, Q), control_lyap_here(A, Q))


def test_closed_worker_has_ended():
    worker = ControlProcess(start=True)
    process = worker._process
    assert process is not None
    worker.close()
    assert process.returncode is not None


def test_certificates_and_margins_with_the_worker_are_the_same(lesson, lesson_run):
    here = certify(lesson, trajectory=lesson_run).to_dict()
    # A design of its own: the Lyapunov certificate is cached per design, and this one must
    # be computed with the worker.
    fresh = ma.load_scenario()
    with ControlProcess(start=True) as worker:
        there = certify(fresh, trajectory=lesson_run, control_process=worker).to_dict()
        ideal_there = ideal_margins(lesson, control=worker)
    assert there == here
    assert list(there) == list(here)
    assert (
        certify(ma.load_scenario(), trajectory=lesson_run, control_process=True).to_dict() == here
    )
    assert ideal_there == ideal_margins(lesson)


def test_lyapunov_certificate_takes_the_worker_s_lyap(lesson):
    here = lyapunov_certificate(lesson.reference.Am, lesson.Q)
    with ControlProcess(start=True) as worker:
        there = lyapunov_certificate(lesson.reference.Am, lesson.Q, control_lyap=worker.lyap)
    assert there.to_dict() == here.to_dict()


def test_without_a_free_core_no_worker_starts_and_calls_are_made_here(monkeypatch):
    import mrac_analysis.control_process as cp

    monkeypatch.setattr(cp.os, "cpu_count", lambda: 2)
    monkeypatch.setattr(cp, "_runnable_tasks", lambda: 2)
    assert not cp.a_core_is_free()  # two runnable (this one included) on two cores
    monkeypatch.setattr(cp, "_runnable_tasks", lambda: 1)
    assert cp.a_core_is_free()
    monkeypatch.setattr(cp, "_runnable_tasks", lambda: None)  # not Linux: the load average
    monkeypatch.setattr(cp.os, "getloadavg", lambda: (1.5, 0.0, 0.0))
    assert not cp.a_core_is_free()
    monkeypatch.setattr(cp.os, "getloadavg", lambda: (0.5, 0.0, 0.0))
    assert cp.a_core_is_free()
    monkeypatch.setattr(cp, "_runnable_tasks", lambda: 2)
    A, Q = _matrices()
    with ControlProcess() as here:
        assert here._process is None
        np.testing.assert_array_equal(here.lyap(A, Q), control_lyap_here(A, Q))


def test_runnable_tasks_reads_this_machine():
    import mrac_analysis.control_process as cp

    runnable = cp._runnable_tasks()
    assert runnable is None or runnable >= 1  # this process is running while it reads
