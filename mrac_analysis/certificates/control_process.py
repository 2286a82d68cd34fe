"""python-control's ``lyap`` in another process, started before the Lyapunov certificate needs it.

Importing python-control costs about 1.5 s of one core (``scipy.signal`` with ``scipy.stats``,
and ``matplotlib.pyplot`` through ``control.timeplot``): more than everything else
``mrac-analysis certify`` computes for the lesson. The certificate needs control for one call,
the cross-check ``control.lyap(Am.T, Q)``, so ``certify(..., control_process=True)`` starts
:class:`ControlLyapProcess` first, which imports control on the other core while this process
loads the kernel, simulates and solves the SDPs, and asks it for ``control.lyap`` last.

The answer is the one this process would compute: the same interpreter and libraries, the
matrices pickled exactly both ways, and an exception of ``control.lyap`` comes back as its message
(the certificate's note reads the same). When the worker cannot answer (it could not start, died,
or control failed to import) the call is made here, so every error surfaces exactly as it does
without a worker. A plain subprocess running a few lines with ``-c`` (no ``multiprocessing``: a
spawned child re-imports the caller's ``__main__``, a forked one may deadlock on BLAS threads);
it blocks reading its input, so it ends when this process closes the pipe or dies.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import subprocess
import sys
from typing import Any

import numpy as np

from .._typing import Float2D

__all__ = ["ControlLyapError", "ControlLyapProcess", "control_lyap_here"]

_WORKER = """\
import pickle, sys
import numpy as np
import control
A, Q = pickle.load(sys.stdin.buffer)
try:
    answer = ("P", np.asarray(control.lyap(A, Q), dtype=float))
except Exception as exc:
    answer = ("error", str(exc))
pickle.dump(answer, sys.stdout.buffer)
"""


class ControlLyapError(Exception):
    """``control.lyap`` raised in the worker; the message is its exception's."""


def control_lyap_here(A: Float2D, Q: Float2D) -> Float2D:
    """``control.lyap(A, Q)`` in this process (control imported here, lazily)."""
    import control

    return np.asarray(control.lyap(A, Q), dtype=float)


class ControlLyapProcess:
    """A worker process importing python-control from the moment it is made.

    Call it as ``control.lyap`` (``worker(A, Q)``) once; :meth:`close` (or leaving the
    ``with`` block) ends a worker that was not asked.
    """

    def __init__(self) -> None:
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
        self._process: subprocess.Popen[bytes] | None
        try:
            self._process = subprocess.Popen(
                [sys.executable, "-c", _WORKER],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                env=env,
            )
        except OSError:  # no interpreter to start (embedded Python): lyap is computed here
            self._process = None

    def __call__(self, A: Float2D, Q: Float2D) -> Float2D:
        answer = self._answer(np.asarray(A, dtype=float), np.asarray(Q, dtype=float))
        if answer is None:
            return control_lyap_here(A, Q)
        kind, value = answer
        if kind == "error":
            raise ControlLyapError(value)
        return np.asarray(value, dtype=float)

    def _answer(self, A: Float2D, Q: Float2D) -> tuple[str, Any] | None:
        process, self._process = self._process, None
        if process is None:
            return None
        try:
            out, _ = process.communicate(pickle.dumps((A, Q)))
            if process.returncode != 0:
                return None
            answer = pickle.loads(out)
        except Exception:  # a broken pipe, a truncated answer: computed here instead
            process.kill()
            process.wait()
            return None
        if isinstance(answer, tuple) and len(answer) == 2 and answer[0] in ("P", "error"):
            return answer
        return None

    def close(self) -> None:
        """End the worker if it was never asked."""
        process, self._process = self._process, None
        if process is not None:
            with contextlib.suppress(OSError):
                process.kill()
            process.wait()
            for stream in (process.stdin, process.stdout):
                if stream is not None:
                    stream.close()

    def __enter__(self) -> ControlLyapProcess:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()
