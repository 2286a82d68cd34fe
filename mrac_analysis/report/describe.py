"""What a page ran, in one line: the scenario, its plant, disturbance, command and gains.

Every page of a report carries :func:`run_description` of the design it shows (a page whose
runs differ in one setting names it as ``varied``), so a page about another scenario, or about
settings other than the scenario's, says so on its face. The text is the scenario's own (the
expressions as written), not re-derived.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from ..experiments.gain_sweep import gamma_label
from ..experiments.runs import command_text
from ..scenario_direct import input_gamma
from .style import number

if TYPE_CHECKING:
    from ..design import Design

__all__ = ["disturbance_text", "plant_text", "run_description", "without_problem_numbers"]

_PROBLEM = re.compile(r"\s*\([Pp]roblem \d+\)|,\s*[Pp]roblem \d+")


def without_problem_numbers(text: str) -> str:
    """``text`` without the lesson's problem numbers where the library's own explanations cite
    them (``"(lesson section 6, problem 5)"`` becomes ``"(lesson section 6)"``, ``" (problem
    7)"`` goes): a report on any scenario but the lesson's is not about the lesson's problems."""
    return _PROBLEM.sub("", text)


def _expressions(values: object) -> list[str]:
    if isinstance(values, str) or not isinstance(values, Sequence):
        return []
    return [str(v) for v in values]


def plant_text(design: Design) -> str:
    """``x1' = x2, x2' = theta1*sin(x1) + ... with theta = [1.2, -0.4]``, as the scenario wrote
    the equations."""
    plant = design.plant
    written = _expressions(design.document.get("plant", {}).get("equations"))
    equations = written if len(written) == plant.n_states else [str(e) for e in plant.equations]
    states = [str(s) for s in plant.states]
    rows = ", ".join(f"{x}' = {rhs}" for x, rhs in zip(states, equations, strict=True))
    values = ", ".join(
        f"{name} = {value:g}"
        for name, value in zip(plant.plant_parameter_names, plant.parameter_values, strict=True)
    )
    return f"{rows} ({values})"


def disturbance_text(design: Design) -> str:
    """The scenario's ``[uncertainty]`` and actuator limit in words, ``"none"`` without them."""
    table: Mapping[str, Any] = design.document.get("uncertainty", {}) or {}
    parts: list[str] = []
    if design.uncertainty.matched != 0:
        parts.append(f"matched d = {table.get('matched', design.uncertainty.matched)}")
    if any(term != 0 for term in design.uncertainty.unmatched):
        terms = _expressions(table.get("unmatched")) or [
            str(t) for t in design.uncertainty.unmatched
        ]
        parts.append("unmatched [" + ", ".join(terms) + "]")
    noise = design.uncertainty.noise
    if noise is not None:
        parts.append(f"measurement noise std {number(noise.std.tolist())} (seed {noise.seed})")
    if design.actuator.limit is not None:
        parts.append(f"actuator |u| <= {design.actuator.limit:g} ({design.actuator.mode})")
    return "; ".join(parts) if parts else "none"


def run_description(design: Design, *, varied: str = "") -> str:
    """What a page ran: ``design``'s scenario, plant, disturbance, command, law and gains,
    initial state and integrator, and ``varied`` (what changes between its runs)."""
    settings = design.simulation
    integrator = f"{settings.method} dt = {settings.dt:g} s" + (
        f", Ts = {settings.sample_period:g} s" if settings.sample_period is not None else ""
    )
    text = (
        f"Ran on scenario {design.name}: plant {plant_text(design)}; disturbance "
        f"{disturbance_text(design)}; command r = {command_text(design)}; law "
        f"{design.law.describe()}, Gamma = {gamma_label(input_gamma(design.plant, design.gamma))}"
        f"{' (each input)' if design.plant.n_inputs > 1 else ''}; x(0) = "
        f"{number(design.initial_state.tolist(), 6)}, {integrator}, t_final = "
        f"{settings.t_final:g} s."
    )
    if varied:
        text += f" Varied between runs: {varied}."
    return text
