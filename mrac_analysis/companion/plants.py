"""Problems 1 and 6 of lesson section 14, answered by the structure analysis itself.

Each builds the problem's plant as a scenario edit of the lesson (the same reference model,
command and gains; only ``[plant]`` changes) and lets
:func:`~mrac_analysis.structure.analyse_structure` decompose it, exactly as ``load_scenario``
would: problem 1's plant decomposes into ``theta`` and ``phi(x)``, problem 6's is refused, and the
refusal's text is the library's own error message.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import sympy

from ..exceptions import StructureError, UnmatchedUncertaintyError
from ..expressions import to_mathtext
from ..expressions.parse import parse_expression
from ..expressions.printing import to_text
from ..scenario_build import design_with
from .answer import LESSON_REGRESSOR, AnswerLine, ProblemAnswer

if TYPE_CHECKING:
    from ..design import Design

__all__ = [
    "PROBLEM_1_PLANT",
    "PROBLEM_6_GUIDANCE",
    "PROBLEM_6_PLANT",
    "regressor_problem",
    "unmatched_problem",
]

PROBLEM_1_PLANT: Mapping[str, object] = {
    "plant.parameters": {"a": 1.0, "b": 1.0},
    "plant.equations": ["x2", "-a*sin(x1) - b*x2*abs(x2) + u"],
}
"""Problem 1's plant as an edit of the lesson. ``a`` and ``b`` are unknown; the analysis needs
values for them (the simulation's truth), which change ``theta``'s value, never ``phi``."""

PROBLEM_6_EQUATIONS: tuple[str, ...] = ("x2 + theta*sin(x1)", "u")
"""Problem 6's equations, ``x1dot = x2 + theta sin x1``, ``x2dot = u``."""

PROBLEM_6_PLANT: Mapping[str, object] = {
    "plant.parameters": {"theta": 1.0},
    "plant.equations": list(PROBLEM_6_EQUATIONS),
}
"""Problem 6's unmatched plant as an edit of the lesson."""

PROBLEM_6_GUIDANCE = (
    "What handles it: a recursive design that treats x2 as a virtual control for x1 (adaptive "
    "backstepping, Kanellakopoulos, Kokotovic & Morse 1991; Krstic et al. 1992), a coordinate "
    "change that moves the uncertainty into the input's equation, or another structure-specific "
    "controller."
)
"""The one sentence of problem 6 that is guidance rather than a computation."""


def _parsed(text: str, names: Sequence[sympy.Symbol]) -> sympy.Expr:
    return parse_expression(text, key="companion", symbols={s.name: s for s in names})


def regressor_problem(design: Design) -> ProblemAnswer:
    """Problem 1: ``theta`` and ``phi(x)`` of ``x2dot = -a sin x1 - b x2|x2| + u``, as the
    structure analysis returns them, compared with the lesson's solution as expressions
    (``theta^T phi``) and entry by entry."""
    variant = design_with(design, dict(PROBLEM_1_PLANT))
    plant = variant.plant
    symbols = (*plant.states, *plant.parameters)
    product = sum(
        (th * phi for th, phi in zip(plant.parameters, plant.regressor, strict=True)), sympy.S.Zero
    )
    stated = [(_parsed(th, symbols), _parsed(phi, symbols)) for th, phi in LESSON_REGRESSOR]
    stated_product = sum((th * phi for th, phi in stated), sympy.S.Zero)
    same_product = sympy.simplify(product - stated_product) == 0
    same_entries = [th for th, _ in stated] == list(plant.parameters) and all(
        sympy.simplify(phi - want) == 0
        for phi, (_, want) in zip(plant.regressor, stated, strict=True)
    )
    theta = ", ".join(to_text(th) for th in plant.parameters)
    phi = ", ".join(to_text(p) for p in plant.regressor)
    A = "[" + "; ".join(" ".join(f"{v:g}" for v in row) for row in plant.A) + "]"
    b = "[" + " ".join(f"{v:g}" for v in plant.b) + "]"
    theta_math = r",\ ".join(to_mathtext(th) for th in plant.parameters)
    phi_math = r",\ ".join(to_mathtext(p) for p in plant.regressor)
    lines = (
        AnswerLine(
            f"structure analysis of x2dot = {to_text(plant.equations[1])}:",
            rf"structure analysis of $\dot{{x}}_2 = {to_mathtext(plant.equations[1])}$:",
        ),
        AnswerLine(
            f"theta = [{theta}]^T,  phi(x) = [{phi}]^T",
            rf"$\theta = [{theta_math}]^T,\ \ \phi(x) = [{phi_math}]^T$",
        ),
        AnswerLine(
            f"theta^T phi = {to_text(product)};  A = {A}, b = {b}, h(x) = {to_text(plant.h)}: "
            "matched (every term acts through b)",
            rf"$\theta^T\phi = {to_mathtext(product)}$;   A = {A},  b = {b},  "
            f"h(x) = {to_text(plant.h)}: matched (every term acts through b)",
        ),
    )
    agrees = same_product and same_entries
    check = (
        "theta^T phi - (-a sin x1 - b x2|x2|) simplifies to 0 and theta, phi are the lesson's "
        "[a, b], [-sin x1, -x2|x2|] entry by entry"
        if agrees
        else "the analysis' theta^T phi "
        + ("is" if same_product else "is not")
        + " the lesson's, its entries "
        + ("are" if same_entries else "are not")
        + " (the analysis' sign convention: phi_i is the coefficient of theta_i)"
    )
    return ProblemAnswer(
        1,
        lines,
        check,
        agrees,
        {"theta": plant.parameters, "phi": plant.regressor, "product": product, "plant": plant},
    )


def unmatched_problem(design: Design) -> ProblemAnswer:
    """Problem 6: the structure analysis refuses ``x1dot = x2 + theta sin x1, x2dot = u``; the
    answer is its own error message, the directions it compared, and what would handle it."""
    try:
        design_with(design, dict(PROBLEM_6_PLANT))
    except StructureError as exc:
        error: StructureError | None = exc
    else:
        error = None
    states = design.plant.states
    theta, u = sympy.Symbol("theta"), sympy.Symbol("u")
    symbols = (*states, theta, u)
    equations = [_parsed(f, symbols) for f in PROBLEM_6_EQUATIONS]
    uncertainty = [sympy.diff(f, theta) for f in equations]
    control = [sympy.diff(f, u) for f in equations]
    parallel = sympy.Matrix([uncertainty, control]).rank(simplify=True) < 2
    refused = isinstance(error, UnmatchedUncertaintyError)
    lines = [
        AnswerLine(
            "the structure analysis "
            + (f"refuses it ({type(error).__name__}):" if error else "accepts it")
        ),
    ]
    if error is not None:
        lines.append(AnswerLine(f'"{error}"'))
    lines.append(
        AnswerLine(
            "direction of the uncertainty df/dtheta = ["
            + ", ".join(to_text(v) for v in uncertainty)
            + "]^T, of the input df/du = ["
            + ", ".join(to_text(v) for v in control)
            + "]^T: "
            + ("parallel" if parallel else "not parallel, so no u can cancel theta sin x1"),
            r"direction of the uncertainty $\partial f/\partial\theta = ["
            + r",\ ".join(to_mathtext(v) for v in uncertainty)
            + r"]^T$, of the input $\partial f/\partial u = ["
            + r",\ ".join(to_mathtext(v) for v in control)
            + "]^T$: "
            + ("parallel" if parallel else "not parallel, so no u can cancel theta sin x1"),
        )
    )
    lines.append(AnswerLine(PROBLEM_6_GUIDANCE))
    agrees = refused and not parallel
    check = (
        "refused as unmatched, naming the row dx1/dt the input does not reach: the lesson's "
        "answer (the uncertainty acts in the first equation, the control in the second)"
        if agrees
        else "the analysis did not refuse the plant as unmatched"
    )
    return ProblemAnswer(
        6,
        tuple(lines),
        check,
        agrees,
        {"error": error, "uncertainty_direction": uncertainty, "input_direction": control},
    )
