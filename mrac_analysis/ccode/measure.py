"""Compiling the generated C and driving it from Python (ctypes): the replay of a sampled
simulation's recorded samples that the tests and ``--float``'s error statement use.

:func:`compile_c` builds a shared library with the system C compiler (``$CC``, else ``cc``)
and the strict flags of :data:`C_FLAGS`; :class:`Controller` calls ``<prefix>_init`` /
``<prefix>_step`` and reads the state; :func:`sample_records` runs the library's sampled
simulation and keeps its samples ``t_k``; :func:`replay` feeds their ``x_k`` and ``r_k`` to the C
controller and returns what it computed.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .._typing import Float2D
from ..design import Design
from ..exceptions import MRACError
from ..io import write_text_atomically
from .emit import CSource

__all__ = [
    "C_FLAGS",
    "Controller",
    "Replay",
    "SampleRecords",
    "c_compiler",
    "compile_c",
    "float_error_notes",
    "replay",
    "sample_records",
]

C_FLAGS = ("-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2", "-ffp-contract=off")
"""The flags the generated C is compiled with here (``-ffp-contract=off``: no fused
multiply-add, so the C rounds as the kernel does)."""


def c_compiler() -> str | None:
    """``$CC`` or ``cc`` on the path, or None."""
    return shutil.which(os.environ.get("CC", "cc"))


def compile_c(code: CSource, directory: str | os.PathLike[str]) -> Path:
    """Write ``code`` into ``directory`` and build ``lib<prefix>.so`` with :data:`C_FLAGS`.

    Raises
    ------
    MRACError
        No C compiler, or the compiler failed (its messages quoted).
    """
    compiler = c_compiler()
    if compiler is None:
        raise MRACError("no C compiler: set CC or install cc")
    folder = Path(directory)
    write_text_atomically(folder / f"{code.prefix}.h", code.header)
    write_text_atomically(folder / f"{code.prefix}.c", code.source)
    library = folder / f"lib{code.prefix}.so"
    command = [compiler, *C_FLAGS, "-fPIC", "-shared", "-o", str(library)]
    command += [str(folder / f"{code.prefix}.c"), "-lm"]
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise MRACError(f"{' '.join(command)} failed: {done.stderr.strip()}")
    return library


class Controller:
    """The compiled controller: :meth:`init`, :meth:`step`, and its state's arrays."""

    def __init__(self, library: str | os.PathLike[str], code: CSource):
        real = ctypes.c_float if code.single else ctypes.c_double
        self.code = code
        self.dtype = np.float32 if code.single else np.float64

        law = [("law", real * code.n_law_state)] if code.n_law_state else []

        class State(ctypes.Structure):
            _fields_ = [
                ("xm", real * code.n_states),
                ("theta", real * code.n_estimates),
                ("u", real * code.n_inputs),
                *law,
                ("k", ctypes.c_ulong),
            ]

        self.lib = ctypes.CDLL(str(library))
        prefix = code.prefix
        self._init = getattr(self.lib, f"{prefix}_init")
        self._step = getattr(self.lib, f"{prefix}_step")
        size = getattr(self.lib, f"{prefix}_state_size")
        size.restype = ctypes.c_size_t
        if size() != ctypes.sizeof(State):
            raise MRACError(
                f"{prefix}_state_size() = {size()}, ctypes layout {ctypes.sizeof(State)}"
            )
        pointer = ctypes.POINTER(real)
        self._step.argtypes = [ctypes.POINTER(State), pointer, pointer, ctypes.c_int, pointer]
        self.state = State()
        self._x = (real * code.n_states)()
        self._r = (real * code.n_inputs)()
        self._u = (real * code.n_inputs)()
        self.init()

    def init(self) -> None:
        self._init(ctypes.byref(self.state))

    def step(self, x: np.ndarray, r: np.ndarray, adapt: bool = True) -> np.ndarray:
        """One sample: ``u_k`` (as float64) from ``x_k`` and ``r_k``."""
        for i, value in enumerate(np.asarray(x, self.dtype).reshape(-1)):
            self._x[i] = value
        for i, value in enumerate(np.asarray(r, self.dtype).reshape(-1)):
            self._r[i] = value
        self._step(ctypes.byref(self.state), self._x, self._r, int(bool(adapt)), self._u)
        return np.array(self._u[:], dtype=np.float64)

    @property
    def theta(self) -> np.ndarray:
        return np.array(self.state.theta[:], dtype=np.float64)

    @property
    def xm(self) -> np.ndarray:
        return np.array(self.state.xm[:], dtype=np.float64)

    @property
    def law_state(self) -> np.ndarray:
        """The law's own state (empty for a law without one)."""
        if not self.code.n_law_state:
            return np.zeros(0)
        return np.array(self.state.law[:], dtype=np.float64)


@dataclass(frozen=True)
class SampleRecords:
    """A sampled simulation at its samples ``t_k``: ``x``, ``xm`` (the controller's ``xm[k]``),
    the estimate after the sample's update, ``r`` and ``u`` (one column per input)."""

    t: np.ndarray
    x: Float2D
    xm: Float2D
    theta: Float2D
    r: Float2D
    u: Float2D


def sample_records(design: Design) -> SampleRecords:
    """The library's run of ``design`` (sampled, discrete reference model) at every sample."""
    from ..simulation.inputs import kernel_inputs
    from ..simulation.run import run_raw
    from ..simulation.signature import AUX_COLUMNS

    ratio = design.simulation.sample_ratio
    inputs = replace(kernel_inputs(design), record_every=ratio)
    raw = run_raw(design, inputs)
    if not raw.ok:
        raise MRACError(
            f"the sampled run of {design.name!r} is not finite at step {raw.failed_step}"
        )
    steps = np.rint(raw.t / design.simulation.dt).astype(np.int64)
    keep = steps % ratio == 0
    n, ni = design.plant.n_states, design.plant.n_inputs
    p = raw.z.shape[1] - 2 * n
    z, aux = raw.z[keep], raw.aux[keep]
    column = {name: k for k, name in enumerate(AUX_COLUMNS)}

    def signal(name: str) -> Float2D:
        start = column[name] * ni
        return np.ascontiguousarray(aux[:, start : start + ni])

    return SampleRecords(
        t=raw.t[keep],
        x=z[:, :n],
        xm=z[:, n : 2 * n],
        theta=z[:, 2 * n : 2 * n + p],
        r=signal("r"),
        u=signal("u"),
    )


class Replay(NamedTuple):
    """What the C controller computed at each sample: ``u_k``, the estimates after the step,
    the ``xm[k]`` the step read and the law's own state after the step (no columns for a
    law without one)."""

    u: Float2D
    theta: Float2D
    xm: Float2D
    law: Float2D


def replay(controller: Controller, records: SampleRecords) -> Replay:
    """Drive ``controller`` with the records' ``x_k``, ``r_k`` (:class:`Replay`)."""
    controller.init()
    count = records.t.shape[0]
    u = np.empty((count, controller.code.n_inputs))
    theta = np.empty((count, controller.code.n_estimates))
    xm = np.empty((count, controller.code.n_states))
    law = np.empty((count, controller.code.n_law_state))
    for k in range(count):
        xm[k] = controller.xm
        u[k] = controller.step(records.x[k], records.r[k])
        theta[k] = controller.theta
        law[k] = controller.law_state
    return Replay(u, theta, xm, law)


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    scale = float(np.max(np.abs(b)))
    return float(np.max(np.abs(a - b))) / scale if scale > 0 else float(np.max(np.abs(a - b)))


def float_error_notes(design: Design, double: CSource, single: CSource) -> list[str]:
    """The header lines stating the single-precision controller's error against the double
    one, measured by replaying the scenario's sampled run through both."""
    if c_compiler() is None:
        return ["Single precision: its error against double was NOT measured (no C compiler)."]
    records = sample_records(design)
    with tempfile.TemporaryDirectory(prefix="mrac-codegen-") as folder:
        results = []
        for code in (double, single):
            sub = Path(folder) / ("float" if code.single else "double")
            sub.mkdir()
            results.append(replay(Controller(compile_c(code, sub), code), records))
    (u_d, th_d, _, _), (u_f, th_f, _, _) = results
    return [
        "",
        "Single precision, measured against the double-precision controller on the",
        f"scenario's {records.t.shape[0]} samples (both fed the double run's x_k, r_k):",
        f"  max |u_float - u_double| / max |u_double|             = {_relative(u_f, u_d):.3g}",
        f"  max |theta_float - theta_double| / max |theta_double| = {_relative(th_f, th_d):.3g}",
    ]
