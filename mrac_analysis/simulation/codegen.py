"""Generate, cache and load the compiled closed-loop kernel of a design.

The model functions (plant right-hand sides, regressor, known matched terms, command,
disturbances) are printed from the same sympy expressions the structure analysis produced, and
the design's adaptive law is imported from its own module, so there is one source of truth for
every equation. The generated text, the law binding and the fixed kernel body
(``_kernel_body.py``) are written to a file in the cache directory named by the hash of their
content: numba's on-disk cache only works for functions defined in real files, and a second
process with the same model and law then loads the compiled machine code instead of
recompiling.

The law is bound when the module is generated rather than chosen at run time: a run-time
dispatch over every registered law compiled all of them into each kernel (most of the compile
time) and, because each branch called out of line, cost reference-count traffic at every RK4
stage (most of the run time). A sweep over laws compiles one small kernel per law instead.
"""

from __future__ import annotations

import importlib.util
import inspect
import os
import sys
import threading
import weakref
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import sympy

from ..io import write_text_atomically
from ..laws import LAWS, _kernels
from .model_text import (
    KernelSource,
    command_has_jumps,
    generate_source,
    source_digest,
)
from .signature import constant_lines, kernel_text
from .support import check_several_inputs

if TYPE_CHECKING:
    from ..design import Design

__all__ = [
    "KernelSource",
    "KernelStructure",
    "cache_directory",
    "command_has_jumps",
    "generate_source",
    "kernel_module_source",
    "kernel_path",
    "load_kernel",
    "model_source",
]

# The kernel's fixed text: the controller, the actuator's path, the closed loop, then the batch
# and sample entry points.
_BODY = tuple(
    Path(__file__).with_name(name)
    for name in (
        "_kernel_control.py",
        "_kernel_actuator.py",
        "_kernel_body.py",
        "_kernel_entries.py",
    )
)
_LOADED: dict[str, ModuleType] = {}
_LOCK = threading.Lock()
_MODELS: weakref.WeakKeyDictionary[Design, KernelSource] = weakref.WeakKeyDictionary()


def cache_directory() -> Path:
    """Where generated kernels and numba's compiled code live.

    ``$MRAC_ANALYSIS_CACHE`` if set, else ``$XDG_CACHE_HOME/mrac_analysis`` or
    ``~/.cache/mrac_analysis``.
    """
    env = os.environ.get("MRAC_ANALYSIS_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "mrac_analysis"


def _law_names() -> list[str]:
    return sorted(LAWS)


@dataclass(frozen=True)
class KernelStructure:
    """The closed loop's structural switches, compiled into a kernel as constants.

    numba prunes the branches a design does not use when their conditions are module constants,
    which cut the lesson kernel's first compile by about a fifth and its run by 6 %; a design
    with noise, the sampled estimator or another saturation mode gets a kernel of its own.

    Attributes
    ----------
    sampled : bool
        Forward-Euler estimator at a sample period (section 8.1) instead of RK4 throughout.
    saturation : int
        Actuator mode: 0 clip, 1 freeze, 2 hedge (:data:`~.signature.SATURATION`).
    has_noise : bool
        Measurement noise is added to the state the controller sees.
    actuator : bool
        The actuator's delay, lag and input gain (``[actuator] delay / bandwidth / gain``) sit
        between the saturated control and the plant; their values are kernel arguments.
    discrete_ref : bool
        The sampled controller's own discrete reference model (``reference_model =
        "discrete"``), advanced once per sample instead of integrated with the plant.
    """

    sampled: bool = False
    saturation: int = 0
    has_noise: bool = False
    actuator: bool = False
    discrete_ref: bool = False

    def lines(self) -> list[str]:
        return [
            "# structure, compiled in (numba prunes the branches this design does not use)",
            f"K_SAMPLED = {bool(self.sampled)!r}",
            f"K_SAT_MODE = {int(self.saturation)!r}",
            f"K_HAS_NOISE = {bool(self.has_noise)!r}",
            f"K_ACTUATOR = {bool(self.actuator)!r}",
            f"K_DISCRETE_REF = {bool(self.discrete_ref)!r}",
        ]


def model_source(design: Design) -> KernelSource:
    """The model functions of ``design``'s closed loop (:func:`generate_source` of its plant,
    command and disturbances), generated once per design."""
    with _LOCK:
        cached = _MODELS.get(design)
    if cached is not None:
        return cached
    check_several_inputs(design)
    plant = design.plant
    unmatched = design.uncertainty.unmatched or tuple(sympy.S.Zero for _ in plant.states)
    direct = plant.is_direct
    several = plant.n_inputs > 1
    source = generate_source(
        plant.states,
        plant.inputs if several else plant.input,
        plant.plant_parameters,
        design.time_symbol,
        plant.equations,
        plant.regressor,
        plant.h,
        design.reference.command,
        plant.b.tolist(),
        design.uncertainty.matched,
        unmatched,
        estimates=(len(plant.regressor) if several else plant.n_parameters) if direct else None,
        gain_index=(
            plant.plant_parameters.index(plant.input_gain)
            if direct and plant.input_gain is not None
            else None
        ),
        gain_indices=[
            None if g is None else plant.plant_parameters.index(g) for g in plant.input_gains
        ]
        if several
        else None,
        command_table=design.reference.table,
    )
    with _LOCK:
        _MODELS[design] = source
    return source


def kernel_module_source(
    source: KernelSource, law: str, structure: KernelStructure | None = None
) -> KernelSource:
    """The complete kernel module: ``source``\'s model functions, ``law`` and ``structure``
    bound, the kernel body.

    Parameters
    ----------
    source : KernelSource
        Model functions from :func:`generate_source`.
    law : str
        A registered law name (:data:`mrac_analysis.laws.LAWS`); its ``update`` and
        ``post_step`` functions become ``law_update`` and ``law_post``.
    structure : KernelStructure, optional
        Default: RK4, clip, no noise.
    """
    structure = KernelStructure() if structure is None else structure
    if source.law is not None:
        _check_binding(source, law, structure)
        return source
    try:
        cls = LAWS[law]
    except KeyError:
        raise ValueError(f"unknown adaptive law {law!r}; registered: {_law_names()}") from None
    lines = [
        f"# adaptive law: {law}",
        f"from {_kernels.__name__} import LawContext, jit_law_function",
    ]
    roles = (("update", cls.update), ("post", cls.post_step), ("filter", cls.filter_rate))
    for role, fn in roles:
        lines.append(f"from {fn.__module__} import {fn.__name__} as _law_{role}_py")
    # The update runs at every RK4 stage; inlined at numba level it costs no call (LLVM leaves
    # a function with loops out of line), which is worth ~0.3 ms of a 2 ms lesson run; both
    # functions are inlined so the context's arrays are never reference-counted across a call.
    lines.append("law_update = jit_law_function(_law_update_py)")
    lines.append("law_post = jit_law_function(_law_post_py)")
    lines.append(f"K_LAW_POST = {cls.post_step is not _kernels.no_post_step!r}")
    # A law with filters (the MIT rule) integrates one more state per estimate with RK4.
    lines.append(f"K_FILTER = {bool(cls.filters)!r}")
    if cls.filters:
        lines.append("law_filter = jit_law_function(_law_filter_py)")
        lines.append("N_FILTER = N_PARAMS")
    else:
        lines.append("N_FILTER = 0")
    lines += structure.lines()
    lines += constant_lines()
    body = kernel_text("\n\n".join(path.read_text(encoding="utf-8") for path in _BODY))
    text = source.text + "\n".join(lines) + "\n\n" + body
    # numba freezes a law module's constants into the machine code, so the whole modules count.
    modules = sorted(
        {cls.update.__module__, cls.post_step.__module__, cls.filter_rate.__module__}
        | {_kernels.__name__}
    )
    law_sources = "".join(inspect.getsource(sys.modules[name]) for name in modules)
    return KernelSource(
        text=text, digest=source_digest(text + law_sources), law=law, structure=structure
    )


def _check_binding(
    source: KernelSource, law: str | None, structure: KernelStructure | None
) -> None:
    """Raise ValueError if the complete ``source`` is bound to another law or structure (None:
    either is fine)."""
    if (law is not None and law != source.law) or (
        structure is not None and source.structure is not None and structure != source.structure
    ):
        raise ValueError(
            f"kernel source is bound to law {source.law!r} and {source.structure}, not "
            f"{law!r} and {structure}"
        )


def kernel_path(source: KernelSource) -> Path:
    """The file the kernel module of ``source`` is written to (numba caches beside it)."""
    return cache_directory() / "kernels" / f"kernel_{source.digest}.py"


def load_kernel(
    source: KernelSource, law: str | None = None, structure: KernelStructure | None = None
) -> ModuleType:
    """Import (and on first use compile) the kernel module for ``source``.

    ``source`` is either a complete module (:func:`kernel_module_source`) or a design\'s model
    functions, in which case ``law`` (and ``structure``, default RK4/clip/no noise) say what to
    bind. Loaded modules are kept per process; the file is written once per content hash.
    """
    if source.law is None:
        if law is None:
            raise ValueError("load_kernel: give the adaptive law to bind to the model source")
        source = kernel_module_source(source, law, structure)
    else:
        _check_binding(source, law, structure)
    with _LOCK:
        module = _LOADED.get(source.digest)
        if module is not None:
            return module
        path = kernel_path(source)
        if not path.exists() or path.read_text(encoding="utf-8") != source.text:
            path.parent.mkdir(parents=True, exist_ok=True)
            write_text_atomically(path, source.text)
        name = f"mrac_analysis_kernel_{source.digest}"
        spec = importlib.util.spec_from_file_location(name, path)
        if spec is None or spec.loader is None:  # pragma: no cover - importlib contract
            raise ImportError(f"cannot load generated kernel {path}")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
        _LOADED[source.digest] = module
        return module
