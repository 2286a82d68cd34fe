"""Compile the kernels a study will need in other processes, while this one works.

Every (model, law, structure) has its own compiled kernel (see :mod:`.codegen`), and a first compile
takes a few seconds of a single core; a first report needs eight of them. :func:`precompile`
hands the kernels not yet in the on-disk cache to worker processes, which compile them into that
cache; when this process later loads them it finds the machine code there instead of compiling
(numba's cache, keyed by the kernel's source). Nothing depends on the workers for correctness: a
kernel they have not finished (or failed to build) is compiled here as usual, and the results
are the same either way, because the cache holds exactly what this process would compile.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from ..design import Design
from .codegen import KernelSource, cache_directory, kernel_path, load_kernel

if TYPE_CHECKING:
    from .run import KernelInputs

__all__ = ["Precompilation", "is_cached", "precompile"]


def is_cached(source: KernelSource) -> bool:
    """Whether numba's cache holds a compiled ``run`` for this kernel module (an index file
    beside it; a stale index only means this process compiles again)."""
    path = kernel_path(source)
    return any(path.parent.joinpath("__pycache__").glob(f"{path.stem}.run-*.nbi"))


def _compile(source: KernelSource, inputs: KernelInputs) -> None:
    """Import the kernel module and run it once with zero steps, which compiles ``run`` for the
    signature every real run has and saves it to the cache."""
    from .run import run_kernel

    run_kernel(load_kernel(source), inputs)


def _worker() -> None:
    """``python -m mrac_analysis.simulation.precompile``: compile the pickled jobs on stdin.

    A plain subprocess rather than ``multiprocessing``: a spawned worker re-imports the caller's
    ``__main__``, which breaks scripts without an ``if __name__ == "__main__"`` guard, and a
    forked one may deadlock on threads numba or BLAS started in the parent.
    """
    for source, inputs in pickle.load(sys.stdin.buffer):
        _compile(source, inputs)


@dataclass
class Precompilation:
    """Handle of a :func:`precompile` call: :meth:`wait` before relying on the cache (or not at
    all: a kernel still compiling elsewhere is simply compiled here too)."""

    digests: tuple[str, ...] = ()
    _workers: list[subprocess.Popen[bytes]] = field(default_factory=list)

    def wait(self) -> bool:
        """Block until the workers are done; True when all of them succeeded (a kernel a failed
        worker did not compile is compiled in this process when first used)."""
        ok = True
        for worker in self._workers:
            ok = worker.wait() == 0 and ok
        self._workers = []
        return ok

    def cancel(self) -> None:
        """Stop the workers (a compile nobody needs any more); the cache stays consistent, as
        numba writes each entry atomically."""
        for worker in self._workers:
            if worker.poll() is None:
                worker.kill()
            worker.wait()
        self._workers = []

    def __enter__(self) -> Precompilation:
        return self

    def __exit__(self, kind: object, *_: object) -> None:
        if kind is None:
            self.wait()
        else:
            self.cancel()


def _default_jobs() -> int:
    """``$MRAC_ANALYSIS_COMPILE_JOBS`` if set (0 turns background compiles off), else one per
    core: the caller is usually about to wait for the kernels anyway."""
    text = os.environ.get("MRAC_ANALYSIS_COMPILE_JOBS", "").strip()
    if text:
        try:
            return max(0, int(text))
        except ValueError:
            raise ValueError(
                f"MRAC_ANALYSIS_COMPILE_JOBS: expected a whole number of processes, got {text!r}"
            ) from None
    return os.cpu_count() or 1


def _tiny_inputs(design: Design) -> KernelInputs:
    from .run import kernel_inputs

    inputs = kernel_inputs(design)
    # The same argument types as every real run (the compiled signature), with zero steps.
    return replace(inputs, n_steps=0, record_every=1, noise=np.ascontiguousarray(inputs.noise[:1]))


def precompile(designs: Iterable[Design], *, jobs: int | None = None) -> Precompilation:
    """Start compiling the kernels of ``designs`` that are not cached, on ``jobs`` processes.

    Parameters
    ----------
    designs : iterable of Design
        Designs a study is about to run; designs sharing a kernel count once.
    jobs : int, optional
        Worker processes (default: ``$MRAC_ANALYSIS_COMPILE_JOBS``, else one per core); never
        more than there are kernels to compile. ``0`` starts none.

    Returns
    -------
    Precompilation
        Call :meth:`~Precompilation.wait` (or use it as a context manager) before the study's
        runs; if every kernel is cached no process is started.
    """
    from .run import kernel_source_for

    pending: dict[str, tuple[KernelSource, Design]] = {}
    for design in designs:
        source = kernel_source_for(design)
        if source.digest not in pending and not is_cached(source):
            pending[source.digest] = (source, design)
    if jobs is None:
        jobs = _default_jobs()
    workers = min(jobs, len(pending))
    if workers <= 0:
        return Precompilation()
    jobs_of: list[list[tuple[KernelSource, KernelInputs]]] = [[] for _ in range(workers)]
    for i, (source, design) in enumerate(pending.values()):
        jobs_of[i % workers].append((source, _tiny_inputs(design)))
    env = {
        **os.environ,
        "MRAC_ANALYSIS_CACHE": str(cache_directory()),
        # The caller's import path, in case it was changed at run time.
        "PYTHONPATH": os.pathsep.join(p for p in sys.path if p),
    }
    handles = []
    for batch in jobs_of:
        try:
            worker = subprocess.Popen(
                [sys.executable, "-m", __name__],
                stdin=subprocess.PIPE,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                env=env,
            )
        except OSError:  # no interpreter to start (embedded Python): compile in this process
            break
        assert worker.stdin is not None
        try:
            pickle.dump(batch, worker.stdin)
            worker.stdin.close()
        except OSError:  # the worker died at start-up: this process compiles instead
            worker.kill()
        handles.append(worker)
    return Precompilation(digests=tuple(pending), _workers=handles)


if __name__ == "__main__":
    _worker()
