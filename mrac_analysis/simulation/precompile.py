"""Compile the kernels a study will need in other processes, while this one works.

Every (model, law, structure) has its own compiled kernel (see :mod:`.codegen`), and a first compile
takes a few seconds of a single core; a first lesson report needs thirteen of them.
:func:`precompile` hands the kernels not yet in the on-disk cache to worker processes, which
compile them (``run`` and, where a run calls it, ``regressor_samples``) into that cache and
report each one they finish, so that a study can wait for its own kernels only
(:meth:`Precompilation.wait_for`); when this process later loads them it finds the machine code
there instead of compiling (numba's cache, keyed by the kernel's source). Nothing depends on
the workers for correctness: a
kernel they have not finished (or failed to build) is compiled here as usual, and the results
are the same either way, because the cache holds exactly what this process would compile.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import pickle
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..design import Design
from .codegen import KernelSource, cache_directory, kernel_path, load_kernel

if TYPE_CHECKING:
    from .run import KernelInputs

__all__ = ["Precompilation", "is_cached", "precompile"]


def is_cached(source: KernelSource) -> bool:
    """Whether numba's cache holds a compiled ``run`` for this kernel module (its index file
    where numba keeps it; a stale index only means this process compiles again)."""
    path = kernel_path(source)
    return any(
        any(directory.glob(f"{path.stem}.run-*.nbi")) for directory in _numba_cache_dirs(path)
    )


def _numba_cache_dirs(path: Path) -> list[Path]:
    """Where numba looks for the cache of functions defined in ``path``, in the order of
    ``numba.core.caching._CacheImpl._locator_classes``: ``NUMBA_CACHE_DIR`` (numba's
    ``config.CACHE_DIR``) alone when it is set, else ``__pycache__`` beside the file and the
    user-wide cache numba falls back to when that is not writable."""
    from numba.core import config
    from numba.core.caching import UserProvidedCacheLocator
    from numba.misc.appdirs import AppDirs

    subpath = UserProvidedCacheLocator.get_suitable_cache_subpath(str(path))
    cache_dir = getattr(config, "CACHE_DIR", "")  # set by numba's config from the environment
    if cache_dir:
        return [Path(cache_dir) / subpath]
    user_wide = AppDirs(appname="numba", appauthor=False).user_cache_dir
    return [path.parent / "__pycache__", Path(user_wide) / subpath]


def _compile(source: KernelSource, inputs: KernelInputs) -> None:
    """Import the kernel module and compile what a single run calls, saving it to the cache:
    ``run`` (called once with zero steps, so with the signature every real run has) and, where
    a run will call it, ``regressor_samples`` (``phi`` of each recorded sample: about a tenth of
    the kernel's compile). A kernel that records ``phi`` itself (``K_RECORD_PHI``: one input,
    RK4, no noise) needs it only for a law with a state of its own, whose stack the
    concurrent-learning replay rebuilds from the record."""
    from .run import run_kernel

    kernel = load_kernel(source)
    run_kernel(kernel, inputs)
    if getattr(kernel, "K_RECORD_PHI", False) and inputs.law_state0.size == 0:
        return
    # The argument types of trajectory_from_raw's call (C-contiguous float64: states, command,
    # times, phi), with no rows; with several inputs the command has a column per input.
    command = np.zeros((0, 1)) if getattr(kernel, "N_INPUTS", 1) > 1 else np.zeros(0)
    kernel.regressor_samples(np.zeros((0, 1)), command, np.zeros(0), np.zeros((0, 1)))


PARENT_POLL_S = 0.2
"""How often a worker checks that the process that started it is still alive."""

_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _worker_command() -> list[str]:
    """The worker's command line: it is told who its parent is, to end with it."""
    started_by_main_thread = threading.current_thread() is threading.main_thread()
    return [
        sys.executable,
        "-m",
        __name__,
        str(os.getpid()),
        "main" if started_by_main_thread else "thread",
    ]


def _exit_with_parent(parent: int, *, death_signal: bool) -> None:
    """End this process as soon as ``parent`` (the process that started it) is gone.

    A parent killed outright (SIGKILL, the OOM killer) cannot stop its workers, which would
    otherwise compile on for many seconds. On Linux the kernel sends SIGKILL when the parent
    dies (``PR_SET_PDEATHSIG``; only when the parent's main thread started the worker, since
    the signal follows the starting thread, not the process); everywhere a daemon thread also
    watches for being handed to another parent (``os.getppid()`` changes), every
    :data:`PARENT_POLL_S` seconds.
    """
    if death_signal and sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent:  # the parent died before the signal was set up
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="parent-watchdog", daemon=True).start()


def _worker(argv: list[str]) -> None:
    """``python -m mrac_analysis.simulation.precompile PARENT main|thread``: compile the
    pickled jobs on stdin, for as long as the parent process lives.

    A plain subprocess rather than ``multiprocessing``: a spawned worker re-imports the caller's
    ``__main__``, which breaks scripts without an ``if __name__ == "__main__"`` guard, and a
    forked one may deadlock on threads numba or BLAS started in the parent.
    """
    if argv:
        _exit_with_parent(int(argv[0]), death_signal=argv[1:2] == ["main"])
    for source, inputs in pickle.load(sys.stdin.buffer):
        _compile(source, inputs)
        print(source.digest, flush=True)  # for Precompilation.wait_for


@dataclass
class Precompilation:
    """Handle of a :func:`precompile` call: :meth:`wait` before relying on the cache (or not at
    all: a kernel still compiling elsewhere is simply compiled here too)."""

    digests: tuple[str, ...] = ()
    _workers: list[subprocess.Popen[bytes]] = field(default_factory=list)
    _jobs: list[tuple[str, ...]] = field(default_factory=list)  # each worker's, in its order
    _done: set[str] = field(default_factory=set)

    def wait_for(self, designs: Iterable[Design]) -> None:
        """Block until the workers have compiled the kernels of ``designs`` they were given (or
        ended: what a worker did not finish is compiled here when first used).

        A study that needs a few of the background's kernels starts as soon as those are in
        the cache, while the workers go on with the others (they compile in the order the
        studies were listed), instead of waiting for all of them with :meth:`wait`.
        """
        from .run import kernel_source_for

        needed = {kernel_source_for(design).digest for design in designs}
        for worker, digests in zip(self._workers, self._jobs, strict=True):
            wanted = (needed & set(digests)) - self._done
            while wanted and worker.stdout is not None:
                line = worker.stdout.readline()  # a worker prints each digest it finished
                if not line:
                    break
                digest = line.decode("ascii", "replace").strip()
                self._done.add(digest)
                wanted.discard(digest)

    def wait(self) -> bool:
        """Block until the workers are done; True when all of them succeeded (a kernel a failed
        worker did not compile is compiled in this process when first used)."""
        ok = True
        for worker in self._workers:
            ok = worker.wait() == 0 and ok
        self._release()
        return ok

    def cancel(self) -> None:
        """Stop the workers (a compile nobody needs any more); the cache stays consistent, as
        numba writes each entry atomically."""
        for worker in self._workers:
            if worker.poll() is None:
                worker.kill()
            worker.wait()
        self._release()

    def _release(self) -> None:
        for worker in self._workers:
            if worker.stdout is not None:
                worker.stdout.close()
        self._workers = []
        self._jobs = []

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


def precompile(
    designs: Iterable[Design], *, jobs: int | None = None, compiled_here: Iterable[Design] = ()
) -> Precompilation:
    """Start compiling the kernels of ``designs`` that are not cached, on ``jobs`` processes.

    Parameters
    ----------
    designs : iterable of Design
        Designs a study is about to run; designs sharing a kernel count once.
    jobs : int, optional
        Worker processes (default: ``$MRAC_ANALYSIS_COMPILE_JOBS``, else one per core); never
        more than there are kernels to compile. ``0`` starts none.
    compiled_here : iterable of Design
        Designs this process is about to compile itself (the report's nominal run): their
        kernels are not handed to a worker, which would compile the same kernel a second time
        on the other core, or at best load it from the cache.

    Returns
    -------
    Precompilation
        Call :meth:`~Precompilation.wait` (or use it as a context manager) before the study's
        runs; if every kernel is cached no process is started.
    """
    from .run import kernel_source_for

    here = {kernel_source_for(design).digest for design in compiled_here}
    pending: dict[str, tuple[KernelSource, Design]] = {}
    for design in designs:
        source = kernel_source_for(design)
        if source.digest not in pending and source.digest not in here and not is_cached(source):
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
                _worker_command(),
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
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
    return Precompilation(
        digests=tuple(pending),
        _workers=handles,
        _jobs=[tuple(source.digest for source, _ in batch) for batch in jobs_of[: len(handles)]],
    )


if __name__ == "__main__":
    _worker(sys.argv[1:])
