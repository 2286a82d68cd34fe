"""Which compiled kernel a design runs: its structure, its module source (cached per process)
and the loaded module; the kernel's Lyapunov matrix ``P``."""

from __future__ import annotations

import threading
import weakref
from types import ModuleType
from typing import TYPE_CHECKING

from .._typing import Float2D
from ..design import Design
from ..lyapunov_equation import lyapunov_matrix
from .codegen import KernelSource, KernelStructure, kernel_module_source, load_kernel
from .signature import METHODS, SATURATION

if TYPE_CHECKING:
    from .inputs import BatchInputs, KernelInputs

__all__ = [
    "check_structure",
    "kernel_for",
    "kernel_lyapunov_matrix",
    "kernel_source_for",
    "kernel_structure",
]

_P_CACHE: weakref.WeakKeyDictionary[Design, Float2D] = weakref.WeakKeyDictionary()
_SOURCES: dict[tuple[str, str, KernelStructure], KernelSource] = {}
_LOCK = threading.Lock()


def kernel_lyapunov_matrix(design: Design) -> Float2D:
    """The kernel's ``P`` for ``sigma = e^T P b``: the design's ``Am`` and ``Q`` solved by
    :func:`~mrac_analysis.lyapunov_equation.lyapunov_matrix` (the very ``P`` the Lyapunov
    certificate checks), read-only and computed once per design, without importing ``control``.
    """
    with _LOCK:
        cached = _P_CACHE.get(design)
    if cached is not None:
        return cached
    P = lyapunov_matrix(design.reference.Am, design.Q)
    P.setflags(write=False)
    with _LOCK:
        _P_CACHE[design] = P
    return P


def kernel_structure(design: Design) -> KernelStructure:
    """The structural switches of ``design`` its kernel is compiled with."""
    return KernelStructure(
        sampled=design.simulation.method == "sampled",
        saturation=SATURATION[design.actuator.mode],
        has_noise=design.uncertainty.noise is not None,
    )


def _inputs_structure(inputs: KernelInputs | BatchInputs) -> KernelStructure:
    return KernelStructure(
        sampled=inputs.method == METHODS["sampled"],
        saturation=int(inputs.saturation),
        has_noise=bool(inputs.has_noise),
    )


def check_structure(kernel: ModuleType, inputs: KernelInputs | BatchInputs) -> None:
    """Raise ValueError unless ``inputs`` have the structure compiled into ``kernel``."""
    compiled = KernelStructure(
        sampled=kernel.K_SAMPLED, saturation=kernel.K_SAT_MODE, has_noise=kernel.K_HAS_NOISE
    )
    given = _inputs_structure(inputs)
    if given != compiled:
        raise ValueError(f"inputs have {given}, the kernel was compiled for {compiled}")


def kernel_source_for(design: Design) -> KernelSource:
    """The complete kernel module source of ``design`` (its model functions, its law and its
    structure: integrator, actuator mode, noise)."""
    model = design.kernel_source
    structure = kernel_structure(design)
    key = (model.digest, design.law.name, structure)
    with _LOCK:
        source = _SOURCES.get(key)
    if source is None:
        source = kernel_module_source(model, design.law.name, structure)
        with _LOCK:
            _SOURCES[key] = source
    return source


def kernel_for(design: Design) -> ModuleType:
    """The loaded (compiled or cache-loaded) kernel module of ``design``."""
    return load_kernel(kernel_source_for(design))
