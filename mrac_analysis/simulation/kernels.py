"""Which compiled kernel a design runs: its structure, its module source (cached per process)
and the loaded module; the kernel's Lyapunov matrix ``P``."""

from __future__ import annotations

import threading
from types import ModuleType

from .._typing import Float2D
from ..design import Design
from .codegen import (
    KernelSource,
    KernelStructure,
    kernel_module_source,
    load_kernel,
    model_source,
)
from .signature import SATURATION

__all__ = [
    "kernel_for",
    "kernel_lyapunov_matrix",
    "kernel_source_for",
    "kernel_structure",
]

_SOURCES: dict[tuple[str, str, KernelStructure], KernelSource] = {}
_LOCK = threading.Lock()


def kernel_lyapunov_matrix(design: Design) -> Float2D:
    """The kernel's ``P`` for ``sigma = e^T P b``: :attr:`Design.P`, the design's ``Am`` and
    ``Q`` solved once by :func:`~mrac_analysis.lyapunov_equation.lyapunov_matrix` (the very
    ``P`` the Lyapunov certificate checks), without importing ``control``."""
    return design.P


def kernel_structure(design: Design) -> KernelStructure:
    """The structural switches of ``design`` its kernel is compiled with."""
    return KernelStructure(
        sampled=design.simulation.method == "sampled",
        saturation=SATURATION[design.actuator.mode],
        has_noise=design.uncertainty.noise is not None,
        actuator=design.actuator.dynamics,
        discrete_ref=design.simulation.reference_model == "discrete",
    )


def kernel_source_for(design: Design) -> KernelSource:
    """The complete kernel module source of ``design`` (its model functions, its law and its
    structure: integrator, actuator mode, noise)."""
    model = model_source(design)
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
