"""The model functions of a kernel, printed from the symbolic model (see :mod:`.codegen`).

:func:`generate_source` prints ``model_calls``, ``plant_rhs`` (with the disturbances),
``regressor`` and ``command`` from the same sympy expressions the structure analysis produced,
so there is one source of truth for every equation; :mod:`.codegen` appends the law binding
and the kernel's fixed text and caches the module.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import sympy

from .._version import __version__
from ..expressions import to_numba_source
from ..matched_inputs import command_symbols
from ..structure_direct import COMMAND

if TYPE_CHECKING:
    from ..command_table import CommandTable
    from ..reference import ReferenceModel
    from .codegen import KernelStructure

__all__ = [
    "KERNEL_OPTIONS",
    "KernelSource",
    "command_has_jumps",
    "generate_source",
    "njit_function",
    "source_digest",
]

# Every kernel function is compiled with these options; no fastmath (results stay IEEE-exact,
# and the printed sign() relies on IEEE evaluation order).
KERNEL_OPTIONS = 'error_model="numpy"'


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


def njit_function(name: str, args: str, lines: Sequence[str]) -> str:
    body = "\n".join(f"    {line}" for line in lines) if lines else "    return None"
    return f"@njit({KERNEL_OPTIONS})\ndef {name}({args}):\n{body}\n"


def source_digest(text: str) -> str:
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
    parts.append(njit_function("model_calls", "x, calls", call_lines))
    parts.append(
        njit_function("plant_rhs", "x, u, theta, t, calls, out", _substituted(plant_lines, shared))
    )
    # The regressor fills phi(x) and returns the known matched term h(x): the controller needs
    # both at the same state.
    regressor_args = "x, r, t, calls, out" if m == 1 else "x, r, t, calls, out, h"
    parts.append(njit_function("regressor", regressor_args, _substituted(regressor_lines, shared)))
    jumps = _has_jumps(command, command_table)
    parts.append(f"K_CMD_JUMPS = {jumps!r}")
    if m > 1:
        # Several inputs: command(t) returns the m commands as a tuple.
        listed = ", ".join(src(c) for c in command)
        parts.append(njit_function("command", "t", [f"return ({listed},)"]))
    elif command_table is None:
        parts.append(njit_function("command", "t", [f"return {src(command)}"]))
    else:
        table_globals, table_body = command_table.kernel_lines()
        parts += [*table_globals, njit_function("command", "t", table_body)]
    text = "\n".join(parts) + "\n"
    return KernelSource(text=text, digest=source_digest(text))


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
