"""What ``mrac-analysis codegen`` does: the design the C is the controller of, the checks, the
files written.

The C carries the sampled controller with its own discrete reference model: it cannot
integrate a continuous one. :func:`codegen_design` is therefore the scenario run with
``simulation.method = "sampled"`` and ``simulation.reference_model = "discrete"`` (a scenario
sampled with the continuous reference model is switched to the discrete one, and one with
``method = "rk4"`` needs the controller's sample period): the generated code equals that
design's simulation, which the tests prove sample by sample.
"""

from __future__ import annotations

import keyword
import os
import re
from pathlib import Path

from ..design import Design
from ..exceptions import ScenarioError
from ..io import write_text_atomically
from .emit import CSource, emit
from .laws import STATE_LAWS, check_law

__all__ = ["check_prefix", "codegen_design", "generate_c", "write_c"]

_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,30}")
_C_KEYWORDS = frozenset(
    [
        "auto",
        "break",
        "case",
        "char",
        "const",
        "continue",
        "default",
        "do",
        "double",
        "else",
        "enum",
        "extern",
        "float",
        "for",
        "goto",
        "if",
        "inline",
        "int",
        "long",
        "register",
        "restrict",
        "return",
        "short",
        "signed",
        "sizeof",
        "static",
        "struct",
        "switch",
        "typedef",
        "union",
        "unsigned",
        "void",
        "volatile",
        "while",
    ]
)


def check_prefix(prefix: str) -> None:
    """Raise ScenarioError naming ``--prefix`` unless it is a C identifier (at most 31
    characters, not a keyword, not reserved: no leading underscore)."""
    if (
        not _IDENTIFIER.fullmatch(prefix)
        or prefix in _C_KEYWORDS
        or keyword.iskeyword(prefix)
        or prefix.startswith("_")
    ):
        raise ScenarioError(
            f"--prefix: {prefix!r} is not usable as a C name prefix (letters, digits and '_', "
            "starting with a letter, at most 31 characters, not a C keyword)"
        )


def codegen_design(design: Design, sample_period: float | None = None) -> Design:
    """The design whose sampled simulation the generated C equals: ``design`` with
    ``reference_model = "discrete"`` (and, given ``sample_period``, sampled at it)."""
    from ..scenario import design_with

    changes: dict[str, object] = {}
    if sample_period is not None:
        changes["simulation.method"] = "sampled"
        changes["simulation.sample_period"] = float(sample_period)
    elif design.simulation.method != "sampled":
        raise ScenarioError(
            f"simulation.method: codegen generates the sampled controller, and scenario "
            f"{design.name!r} has method = {design.simulation.method!r}: give the controller's "
            "sample period (--sample-period TS) or set method = 'sampled' and sample_period"
        )
    if design.simulation.reference_model != "discrete" or changes:
        changes["simulation.reference_model"] = "discrete"
    return design_with(design, changes) if changes else design


def _check_features(design: Design) -> None:
    check_law(design)
    law, plant = design.law, design.plant
    if law.state_size(plant.n_states, plant.channel_width) and (
        law.name not in STATE_LAWS or plant.n_inputs > 1
    ):
        raise ScenarioError(
            f"adaptation.law: codegen cannot generate law {law.name!r}: it keeps a state of "
            "its own that the C does not translate"
            + (f" with {plant.n_inputs} inputs" if law.name in STATE_LAWS else "")
        )


def generate_c(
    design: Design,
    prefix: str = "mrac",
    *,
    single: bool = False,
    sample_period: float | None = None,
) -> CSource:
    """The C99 files of ``design``'s sampled controller (``<prefix>.h``, ``<prefix>.c``).

    Parameters
    ----------
    design : Design
        Sampled (``simulation.method = "sampled"``), or give ``sample_period``.
    prefix : str
        Prefix of every exported name (``mrac_step``, ``MRAC_N_STATES``).
    single : bool
        Single precision; the header then states its error against double, measured by
        replaying the scenario's sampled run through both (needs a C compiler).
    sample_period : float, optional
        The controller's sample period, replacing the scenario's (``simulation.sample_period``).

    Raises
    ------
    ScenarioError
        Naming the setting that cannot be generated: the law (the MIT rule, a law without a
        C translation), ``simulation.method`` without a sample period, the
        prefix.
    """
    check_prefix(prefix)
    check_law(design)
    target = codegen_design(design, sample_period)
    _check_features(target)
    notes: list[str] = []
    if target is not design and design.simulation.method == "sampled":
        notes.append(
            "The scenario simulates the continuous reference model; this code (and the equal "
            "simulation) the discrete one."
        )
    if not single:
        return emit(target, prefix, notes=notes)
    from .measure import float_error_notes

    double = emit(target, prefix, notes=notes)
    draft = emit(target, prefix, single=True, notes=notes)
    return emit(
        target, prefix, single=True, notes=[*notes, *float_error_notes(target, double, draft)]
    )


def write_c(code: CSource, out: str | os.PathLike[str]) -> list[Path]:
    """Write ``<prefix>.h`` and ``<prefix>.c`` into the directory ``out`` (created), each
    atomically; returns their paths."""
    folder = Path(out)
    if folder.exists() and not folder.is_dir():
        raise ScenarioError(f"--out: {folder} exists and is not a directory")
    folder.mkdir(parents=True, exist_ok=True)
    paths = [folder / f"{code.prefix}.h", folder / f"{code.prefix}.c"]
    write_text_atomically(paths[0], code.header)
    write_text_atomically(paths[1], code.source)
    return paths
