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

import hashlib
import importlib.util
import inspect
import os
import sys
import threading
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import sympy

from .._version import __version__
from ..expressions import to_numba_source
from ..io import write_text_atomically
from ..laws import LAWS, _kernels
from ..structure_direct import COMMAND
from ..structure_inputs import command_symbols
from .signature import constant_lines, kernel_text

if TYPE_CHECKING:
    from ..command_table import CommandTable
    from ..design import Design
    from ..reference import ReferenceModel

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

# The kernel's fixed text: the closed loop, then the batch and sample entry points.
_BODY = tuple(Path(__file__).with_name(name) for name in ("_kernel_body.py", "_kernel_entries.py"))
_LOADED: dict[str, ModuleType] = {}
_LOCK = threading.Lock()
_MODELS: weakref.WeakKeyDictionary[Design, KernelSource] = weakref.WeakKeyDictionary()
# Every kernel function is compiled with these options; no fastmath (results stay IEEE-exact,
# and the printed sign() relies on IEEE evaluation order).
_OPTIONS = 'error_model="numpy"'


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
    """

    sampled: bool = False
    saturation: int = 0
    has_noise: bool = False

    def lines(self) -> list[str]:
        return [
            "# structure, compiled in (numba prunes the branches this design does not use)",
            f"K_SAMPLED = {bool(self.sampled)!r}",
            f"K_SAT_MODE = {int(self.saturation)!r}",
            f"K_HAS_NOISE = {bool(self.has_noise)!r}",
        ]


@dataclass(frozen=True)
class KernelSource:
    """Generated source and its content hash.

    Attributes
    ----------
    text : str
        Python source. From :func:`generate_source`: the model functions of a design (not yet a
        loadable kernel); from :func:`kernel_module_source`: the complete kernel module.
    digest : str
        Hash of the text (and, for a complete module, of the bound law's source code).
    law : str or None
        The adaptive law bound in a complete module; None for the model part alone.
    structure : KernelStructure or None
        The structure compiled into a complete module; None for the model part alone.
    """

    text: str
    digest: str
    law: str | None = None
    structure: KernelStructure | None = None


def _function(name: str, args: str, lines: Sequence[str]) -> str:
    body = "\n".join(f"    {line}" for line in lines) if lines else "    return None"
    return f"@njit({_OPTIONS})\ndef {name}({args}):\n{body}\n"


def _digest(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _calls(expressions: Sequence[sympy.Expr], states: set[sympy.Symbol]) -> set[sympy.Expr]:
    found: set[sympy.Expr] = set()
    for expr in expressions:
        for call in sympy.sympify(expr).atoms(sympy.Function):
            if call.free_symbols and call.free_symbols <= states:
                found.add(call)
    return found


def _shared_calls(
    plant: Sequence[sympy.Expr],
    controller: Sequence[sympy.Expr],
    states: set[sympy.Symbol],
    printer: Callable[[sympy.Expr], str],
) -> list[str]:
    """Printed ``math.`` calls of the states alone that occur in both groups, shortest first."""
    common = _calls(plant, states) & _calls(controller, states)
    texts = {printer(call) for call in common}
    return sorted((t for t in texts if "math." in t), key=lambda t: (len(t), t))


def _substitute(text: str, shared: Sequence[str]) -> str:
    """``text`` with each shared call replaced by ``calls[c]`` (longest first, so nested calls
    inside a longer one are taken with it)."""
    for c in sorted(range(len(shared)), key=lambda c: -len(shared[c])):
        text = text.replace(shared[c], f"calls[{c}]")
    return text


def _substituted(lines: Sequence[str], shared: Sequence[str]) -> list[str]:
    return [_substitute(line, shared) for line in lines]


def generate_source(
    states: Sequence[sympy.Symbol],
    input_symbol: sympy.Symbol | Sequence[sympy.Symbol],
    parameters: Sequence[sympy.Symbol],
    time_symbol: sympy.Symbol,
    equations: Sequence[sympy.Expr],
    regressor: Sequence[sympy.Expr],
    known_matched: sympy.Expr,
    command: sympy.Expr,
    b: Sequence[float] | Sequence[Sequence[float]],
    matched_disturbance: sympy.Expr,
    unmatched_disturbance: Sequence[sympy.Expr],
    *,
    estimates: int | None = None,
    gain_index: int | None = None,
    gain_indices: Sequence[int | None] | None = None,
    command_table: CommandTable | None = None,
) -> KernelSource:
    """Print the model functions of a design (see :func:`kernel_module_source` for the kernel).

    The parameter values are not baked in (they are an argument), so Monte Carlo runs over
    ``theta`` share one compiled kernel. The state functions read ``x[i]`` from the augmented
    state ``[x, xm, thetahat]`` directly, so the kernel passes it without slicing.

    ``parameters`` are the plant's (``theta`` of ``plant_rhs``); ``estimates`` is the length of
    the estimate when it differs (the direct form's ``[Theta; kx; kr]``, whose regressor reads
    the command ``r``), and ``gain_index`` the parameter that scales the input column ``b``
    (``gain_indices`` with several inputs: one per column, None for a known one)
    (the direct form's ``Lambda``, which a matched disturbance enters with). A
    ``command_table`` replaces ``command``: its points are printed as module arrays and
    ``command(t)`` looks them up (:meth:`~mrac_analysis.command_table.CommandTable.kernel_lines`).
    """
    n = len(states)
    inputs = (input_symbol,) if isinstance(input_symbol, sympy.Symbol) else tuple(input_symbol)
    m = len(inputs)
    names: dict[sympy.Symbol, str] = {x: f"x[{i}]" for i, x in enumerate(states)}
    names.update({th: f"theta[{j}]" for j, th in enumerate(parameters)})
    names[time_symbol] = "t"
    if m == 1:
        names[inputs[0]] = "u"
        names[COMMAND] = "r"
    else:
        # Several inputs: u, r and the known terms h are arrays (one entry per input).
        names.update({u: f"u[{j}]" for j, u in enumerate(inputs)})
        names.update({r: f"r[{k}]" for k, r in enumerate(command_symbols(m))})

    def src(expr: sympy.Expr) -> str:
        return to_numba_source(sympy.sympify(expr), names)

    parts = [
        "# Generated by mrac_analysis.simulation.codegen; do not edit.",
        f"# mrac_analysis {__version__}",
        "import math",
        "import numpy as np",
        "from numba import njit, prange",
        f"N_STATES = {n}",
        f"N_PARAMS = {len(parameters) if estimates is None else estimates}",
        f"N_PLANT_PARAMS = {len(parameters)}",
        f"N_INPUTS = {m}",
        "",
    ]
    # Transcendental calls the true plant and the controller both evaluate (sin x1 in the
    # lesson) are computed once per state by ``model_calls`` and read from ``calls[c]``. The
    # printed text of a call is the same wherever it occurs, so substituting its value keeps
    # every expression bit-identical while halving the libm calls that dominate the run time.
    plant_lines = [f"out[{i}] = {src(f)}" for i, f in enumerate(equations)]
    regressor_lines = [f"out[{j}] = {src(phi)}" for j, phi in enumerate(regressor)]
    known = list(known_matched) if m > 1 else [known_matched]
    if m == 1:
        regressor_lines.append(f"return {src(known_matched)}")
    else:
        regressor_lines += [f"h[{j}] = {src(term)}" for j, term in enumerate(known)]
    shared = _shared_calls(equations, [*regressor, *known], set(states), src)
    call_lines = []
    for c, text in enumerate(shared):
        call_lines.append(f"calls[{c}] = {_substitute(text, shared[:c])}")
    # The scenario's unknown disturbances are added to the plant's derivative in the same
    # function: every generated function is compiled separately (~50 ms each on first use), so
    # the model is printed as few functions as the kernel needs, not one per concept.
    if sympy.sympify(matched_disturbance) != 0:
        plant_lines.append(f"d = {src(matched_disturbance)}")
        if m == 1:
            gain = "" if gain_index is None else f" * theta[{gain_index}]"
            column = [float(v) for v in b]  # type: ignore[arg-type]  # one input: a vector
            plant_lines += [
                f"out[{i}] += {column[i]!r}{gain} * d" for i in range(n) if column[i] != 0.0
            ]
        else:
            # Several inputs: the disturbance enters every input, B Lambda [d, ..., d].
            gains = gain_indices or [None] * m
            for i in range(n):
                row = b[i]
                assert isinstance(row, Sequence)
                terms = [
                    f"{float(row[j])!r}" + ("" if gains[j] is None else f" * theta[{gains[j]}]")
                    for j in range(m)
                    if float(row[j]) != 0.0
                ]
                if terms:
                    plant_lines.append(f"out[{i}] += ({' + '.join(terms)}) * d")
    for i, term in enumerate(unmatched_disturbance):
        if sympy.sympify(term) != 0:
            plant_lines.append(f"out[{i}] += {src(term)}")
    parts.append(f"N_CALLS = {len(shared)}")
    parts.append(_function("model_calls", "x, calls", call_lines))
    parts.append(
        _function("plant_rhs", "x, u, theta, t, calls, out", _substituted(plant_lines, shared))
    )
    # The regressor fills phi(x) and returns the known matched term h(x): the controller needs
    # both at the same state.
    regressor_args = "x, r, t, calls, out" if m == 1 else "x, r, t, calls, out, h"
    parts.append(_function("regressor", regressor_args, _substituted(regressor_lines, shared)))
    jumps = _has_jumps(command, command_table)
    parts.append(f"K_CMD_JUMPS = {jumps!r}")
    if m > 1:
        # Several inputs: commands(t, out) writes the m commands.
        lines = [f"out[{k}] = {src(c)}" for k, c in enumerate(command)]
        parts.append(_function("commands", "t, out", lines))
    elif command_table is None:
        parts.append(_function("command", "t", [f"return {src(command)}"]))
    else:
        table_globals, table_body = command_table.kernel_lines()
        parts += [*table_globals, _function("command", "t", table_body)]
    text = "\n".join(parts) + "\n"
    return KernelSource(text=text, digest=_digest(text))


def _has_jumps(command: sympy.Expr, table: CommandTable | None) -> bool:
    """Whether the command is piecewise (a "previous" table, or step / square / sawtooth)."""
    from ..expressions.vocabulary import FUNCTIONS

    if table is not None:
        return table.interpolation == "previous"
    piecewise = tuple(FUNCTIONS[name] for name in ("step", "square", "sawtooth"))
    return bool(sympy.sympify(command).atoms(*piecewise))


def command_has_jumps(reference: ReferenceModel) -> bool:
    """Whether the kernel handles jumps of ``reference``'s command on the grid (K_CMD_JUMPS)."""
    return _has_jumps(reference.command, reference.table)


def model_source(design: Design) -> KernelSource:
    """The model functions of ``design``'s closed loop (:func:`generate_source` of its plant,
    command and disturbances), generated once per design."""
    with _LOCK:
        cached = _MODELS.get(design)
    if cached is not None:
        return cached
    from .inputs import check_several_inputs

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
    return KernelSource(text=text, digest=_digest(text + law_sources), law=law, structure=structure)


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
