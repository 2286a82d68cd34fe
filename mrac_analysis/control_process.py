"""python-control in another process, started before anything needs it.

Importing python-control costs about 1.5 s of one core (``scipy.signal`` with ``scipy.stats``,
and ``matplotlib.pyplot`` through ``control.timeplot``): more than everything else
``mrac-analysis certify`` computes for the lesson. The library calls control for two numbers'
worth of work, the Lyapunov certificate's cross-check ``control.lyap(Am.T, Q)`` and the ideal
loop's ``control.stability_margins`` (the margins study), so ``certify(..., control_process=True)``
and the report start a :class:`ControlProcess` first, which imports control on the other core
while this process loads kernels, simulates and solves SDPs, and ask it when they get there.
Only when the load average leaves a core free (:func:`a_core_is_free`): on a busy machine the
worker's own start-up and imports would only add CPU time, and every call is made here.

The answers are the ones this process would compute: the same interpreter and libraries, the
arrays pickled exactly both ways, and an exception raised by control comes back as its message
(:class:`ControlCallError`; the certificate's note reads the same). When the worker cannot answer
(it could not start, died, or control failed to import) the call is made here, and so is every
later one, so every error surfaces exactly as it does without a worker. A plain subprocess
running a few lines with ``-c`` (no ``multiprocessing``: a spawned child re-imports the caller's
``__main__``, a forked one may deadlock on BLAS threads); it blocks reading its requests, so it
ends when this process closes the pipe or dies.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import subprocess
import sys
from typing import Any

import numpy as np

from ._typing import Float2D

__all__ = [
    "ControlCallError",
    "ControlProcess",
    "a_core_is_free",
    "control_lyap_here",
    "stability_margins_here",
]

_WORKER = """\
import pickle, sys
import numpy as np
import control
calls = {
    "lyap": lambda A, Q: np.asarray(control.lyap(A, Q), dtype=float),
    "stability_margins": lambda A, B, C, D: tuple(
        float(v) for v in control.stability_margins(control.ss(A, B, C, D))
    ),
}
while True:
    try:
        name, args = pickle.load(sys.stdin.buffer)
    except EOFError:
        break
    try:
        answer = ("value", calls[name](*args))
    except Exception as exc:
        answer = ("error", str(exc))
    pickle.dump(answer, sys.stdout.buffer)
    sys.stdout.flush()
"""


class ControlCallError(Exception):
    """python-control raised in the worker; the message is its exception's."""


def control_lyap_here(A: Float2D, Q: Float2D) -> Float2D:
    """``control.lyap(A, Q)`` in this process (control imported here, lazily)."""
    import control

    return np.asarray(control.lyap(A, Q), dtype=float)


def stability_margins_here(
    A: Float2D, B: Float2D, C: Float2D, D: Float2D, *, feature: str = "the ideal loop's margins"
) -> tuple[float, ...]:
    """``control.stability_margins(control.ss(A, B, C, D))`` in this process, as floats
    (``gm, pm, sm, wpc, wgc, wms``); control is imported here, with its install command in the
    ImportError naming ``feature``."""
    from ._optional import optional_import

    control = optional_import("control", feature=feature)
    return tuple(float(v) for v in control.stability_margins(control.ss(A, B, C, D)))


def _runnable_tasks() -> int | None:
    """Tasks runnable at this moment, this process included (None: not Linux)."""
    try:
        with open("/proc/loadavg", encoding="ascii") as f:
            return int(f.read().split()[3].split("/")[0])
    except (OSError, ValueError, IndexError):
        return None


def a_core_is_free() -> bool:
    """Whether a core is idle for a worker: fewer runnable tasks than cores at this moment
    (Linux's ``/proc/loadavg``, this process included), elsewhere a 1-minute load average
    leaving a core. Without one, a worker only adds its own start-up and imports of numpy and
    scipy (about 0.5 CPU-s) to a machine with no time to run it in parallel."""
    cores = os.cpu_count() or 1
    runnable = _runnable_tasks()
    if runnable is not None:
        return runnable < cores
    try:
        return os.getloadavg()[0] + 1.0 <= cores
    except (AttributeError, OSError):  # no load average on this platform
        return False


class ControlProcess:
    """A worker process importing python-control from the moment it is made.

    :meth:`lyap` and :meth:`stability_margins` take the arguments of the functions of the
    same name here (:func:`control_lyap_here`, :func:`stability_margins_here`) and return
    their results; :meth:`close` (or leaving the ``with`` block) ends the worker. ``start``:
    whether to start the worker (default: when :func:`a_core_is_free`); without one every call
    is made here, with the same results.
    """

    def __init__(self, *, start: bool | None = None) -> None:
        self._process: subprocess.Popen[bytes] | None = None
        if not (a_core_is_free() if start is None else start):
            return
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
        try:
            self._process = subprocess.Popen(
                # -P: the import path is exactly this process's (PYTHONPATH), not also the cwd
                [sys.executable, "-P", "-c", _WORKER],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                env=env,
            )
        except OSError:  # no interpreter to start (embedded Python): computed here
            self._process = None

    def lyap(self, A: Float2D, Q: Float2D) -> Float2D:
        """``control.lyap(A, Q)``."""
        A, Q = np.asarray(A, dtype=float), np.asarray(Q, dtype=float)
        answer = self._ask("lyap", (A, Q))
        return control_lyap_here(A, Q) if answer is None else np.asarray(answer, dtype=float)

    def stability_margins(
        self,
        A: Float2D,
        B: Float2D,
        C: Float2D,
        D: Float2D,
        *,
        feature: str = "the ideal loop's margins",
    ) -> tuple[float, ...]:
        """``control.stability_margins(control.ss(A, B, C, D))`` as floats."""
        args = tuple(np.asarray(M, dtype=float) for M in (A, B, C, D))
        answer = self._ask("stability_margins", args)
        if answer is None:
            return stability_margins_here(*args, feature=feature)
        return tuple(answer)

    def _ask(self, name: str, args: tuple[Any, ...]) -> Any:
        """The worker's value (None: it cannot answer, compute here); raises
        :class:`ControlCallError` with the message of control's exception."""
        process = self._process
        if process is None or process.stdin is None or process.stdout is None:
            return None
        try:
            pickle.dump((name, args), process.stdin)
            process.stdin.flush()
            kind, value = pickle.load(process.stdout)
        except Exception:  # a dead worker, a broken pipe, a truncated answer
            self.close()
            return None
        if kind == "error":
            raise ControlCallError(value)
        return value

    def close(self) -> None:
        """End the worker (no answer is lost: each call waits for its own)."""
        process, self._process = self._process, None
        if process is None:
            return
        for stream in (process.stdin, process.stdout):
            if stream is not None:
                with contextlib.suppress(OSError):
                    stream.close()
        with contextlib.suppress(OSError):
            process.kill()
        process.wait()

    def __enter__(self) -> ControlProcess:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()
