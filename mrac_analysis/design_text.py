"""A design described for people: one row per fact, formulas printed for people (``x1*|x1|``),
the control law in the lesson's term order (section 3, as the report's title page prints it).

``design_card`` is the text ``certify`` prints above its certificates; ``design_markdown`` the
same rows as a Markdown table for notebooks (``Design._repr_markdown_``)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from .expressions.printing import terms_text, to_text

if TYPE_CHECKING:
    from .design import Design

__all__ = ["design_card", "design_markdown", "design_rows", "numbers_text"]

LABEL_WIDTH = 12
"""Width of the label column of the card (and of the certificates' rows)."""


def numbers_text(values: Any) -> str:
    """Nested lists of numbers printed with ``:g`` (``[[0, 1], [-4, -3]]``, ``[1.2, -0.4]``)."""
    array = np.asarray(values, dtype=float)
    if array.ndim == 0:
        return f"{float(array):g}"
    return "[" + ", ".join(numbers_text(v) for v in array) + "]"


def design_rows(design: Design) -> list[tuple[str, str]]:
    """(label, text) rows: scenario, structure, reference model, gains, the control law
    ``u = kx*^T x + kr* r - h(x) - thetahat^T phi(x)`` in that order, law, run."""
    plant = design.plant
    if plant.n_inputs > 1:
        return _input_rows(design)
    title = f"{design.name}" + (f" — {design.title}" if design.title else "")
    rows = [
        ("scenario", title),
        ("states", f"x = [{', '.join(plant.state_names)}], input {plant.input}"),
        (
            "parameters",
            f"theta = [{', '.join(plant.parameter_names)}] (true {numbers_text(plant.theta)})",
        ),
        ("regressor", f"phi(x) = [{', '.join(to_text(r) for r in plant.regressor)}]"),
        (
            "plant",
            f"A = {numbers_text(plant.A)}, b = {numbers_text(plant.b)}, h(x) = {to_text(plant.h)}",
        ),
        (
            "reference",
            f"Am = {numbers_text(design.reference.Am)}, bm = {numbers_text(design.reference.bm)}",
        ),
        ("command", f"r(t) = {to_text(design.reference.command)}"),
        ("gains", f"kx* = {numbers_text(design.gains.kx)}, kr* = {design.gains.kr:g}"),
        ("control", f"u = {terms_text(design.control_law_terms())}"),
        *_run_rows(design),
    ]
    if plant.is_direct:
        gains = (
            "gains",
            f"ideal kx* = {numbers_text(design.gains.kx)}, kr* = {design.gains.kr:g} (adapted)",
        )
        rows = rows[:2] + _direct_rows(design) + [gains if r[0] == "gains" else r for r in rows[5:]]
    return rows


def _run_rows(design: Design) -> list[tuple[str, str]]:
    """The law and simulation rows."""
    simulation = design.simulation
    return [
        ("law", f"{design.law.describe()}, Gamma = {numbers_text(design.gamma)}"),
        (
            "simulation",
            f"dt = {simulation.dt:g}, t_final = {simulation.t_final:g}, "
            f"method = {simulation.method}",
        ),
    ]


def _input_rows(design: Design) -> list[tuple[str, str]]:
    """Several inputs: :func:`design_rows` with the inputs, ``Lambda``, the matrices and one
    control law per input."""
    plant = design.plant
    gains = ", ".join(
        f"{g} (true {v:g}, sign {'+' if s > 0 else '-'})" if g is not None else "1 (known)"
        for g, v, s in zip(
            plant.input_gains,
            np.atleast_1d(plant.Lambda),
            np.atleast_1d(plant.gain_sign),
            strict=True,
        )
    )
    theta = plant.theta.reshape(plant.n_inputs, -1)[:, : plant.n_theta].T
    phi = ", ".join(to_text(r) for r in plant.regressor[: plant.n_theta]) or "none"
    command = ", ".join(to_text(c) for c in design.reference.command)
    inputs = ", ".join(u.name for u in plant.inputs)
    title = f"{design.name}" + (f" — {design.title}" if design.title else "")
    out = [
        ("scenario", title),
        ("states", f"x = [{', '.join(plant.state_names)}], inputs u = [{inputs}]"),
        (
            "parameters",
            f"[{', '.join(plant.plant_parameter_names)}] "
            f"(true {numbers_text(plant.parameter_values)})",
        ),
        ("input gain", f"Lambda = diag({gains}), B = {numbers_text(plant.b)}"),
        (
            "adapts",
            f"{', '.join(plant.adapted)}; Phi = [{phi}], ideal Theta* = {numbers_text(theta)}",
        ),
        ("plant", f"A = {numbers_text(plant.A)} (true), h = [{', '.join(map(to_text, plant.h))}]"),
        (
            "reference",
            f"Am = {numbers_text(design.reference.Am)}, Bm = {numbers_text(design.reference.bm)}",
        ),
        ("command", f"r(t) = [{command}]"),
        (
            "gains",
            f"ideal Kx* = {numbers_text(design.gains.kx)}, Kr* = {numbers_text(design.gains.kr)} "
            "(adapted)",
        ),
    ]
    out += [
        ("control", f"{u} = {terms_text(design.control_law_terms(j))}")
        for j, u in enumerate(plant.inputs)
    ]
    return out + _run_rows(design)


def _direct_rows(design: Design) -> list[tuple[str, str]]:
    """The direct form's rows: the plant's parameters, the unknown input gain, what adapts."""
    plant = design.plant
    _, start, stop = plant.block("theta")
    theta = plant.theta[start:stop]
    names = ", ".join(plant.theta_names)
    return [
        (
            "parameters",
            f"[{', '.join(plant.plant_parameter_names)}] "
            f"(true {numbers_text(plant.parameter_values)})",
        ),
        (
            "input gain",
            f"Lambda = {plant.input_gain} (true {plant.Lambda:g}, sign "
            f"{'+' if plant.gain_sign > 0 else '-'}), B = {numbers_text(plant.b)}",
        ),
        (
            "adapts",
            f"{', '.join(plant.adapted)}; Theta = [{names}] (ideal {numbers_text(theta)}), "
            f"regressor [Phi; -x; -r] = [{', '.join(to_text(r) for r in plant.regressor)}]",
        ),
        (
            "plant",
            f"A = {numbers_text(plant.A)} (true), h(x, t) = {to_text(plant.h)}",
        ),
    ]


def design_card(design: Design) -> str:
    """The design as ``certify`` prints it: :func:`design_rows` in two aligned columns."""
    return "\n".join(f"{label:<{LABEL_WIDTH}}{text}" for label, text in design_rows(design))


def _cell(text: str) -> str:
    """Markdown table cell text: pipes (``|x|``) escaped, so they do not split the cell."""
    return text.replace("|", "\\|")


def design_markdown(design: Design) -> str:
    """:func:`design_rows` as a Markdown table (what a notebook shows for a Design)."""
    rows = design_rows(design)
    lines = [f"**Design** {rows[0][1]}", "", "| | |", "|---|---|"]
    lines += [f"| {label} | {_cell(text)} |" for label, text in rows[1:]]
    return "\n".join(lines)
