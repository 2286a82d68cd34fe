"""The design's view of a plant with several inputs: :func:`as_matched_plant` turns the analysis
of :mod:`mrac_analysis.structure_inputs` into the :class:`~mrac_analysis.matched_plant.MatchedPlant`
the design, the kernel and the certificates use (``MatchedPlant.n_inputs`` describes the layout).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np
import sympy

from ._typing import Float2D
from .matched_plant import MatchedPlant
from .structure_direct import COMMAND

if TYPE_CHECKING:
    from .structure_inputs import Bounds, MultiInputPlant

__all__ = ["as_matched_plant", "command_symbols", "with_ideal_input_gains"]


def command_symbols(m: int) -> tuple[sympy.Symbol, ...]:
    """The command symbols of the regressor ``[Phi; -x; -r]``: ``r`` for one input
    (:data:`~mrac_analysis.structure_direct.COMMAND`), ``r1 .. rm`` for several."""
    if m == 1:
        return (COMMAND,)
    return tuple(sympy.Symbol(f"r{k + 1}", real=True, finite=True) for k in range(m))


def as_matched_plant(
    analysis: MultiInputPlant,
    equations: Sequence[sympy.Expr],
    parameters: Mapping[sympy.Symbol, float],
    bounds: Bounds,
) -> MatchedPlant:
    """The design's view of ``analysis`` (see :attr:`MatchedPlant.n_inputs`): the estimate of
    channel ``j`` is ``[Theta_j; kx_j; kr_j]`` on ``omega = [Phi; -x; -r]``, the channels one
    after the other; the ``kx``, ``kr`` blocks are zero until :func:`with_ideal_input_gains`."""
    xs, us = analysis.states, analysis.inputs
    n, m, k = len(xs), len(us), len(analysis.Phi)
    rs = command_symbols(m)
    names: list[sympy.Symbol] = []
    ideal: list[float] = []
    symbolic: list[sympy.Expr] = []
    for j, u in enumerate(us):
        names += [sympy.Symbol(f"Theta{q + 1}_{u}", real=True) for q in range(k)]
        names += [sympy.Symbol(f"kx_{x}_{u}", real=True) for x in xs]
        names += [sympy.Symbol(f"kr_{r}_{u}", real=True) for r in rs]
        ideal += [*analysis.Theta[:, j].tolist(), *([0.0] * (n + m))]
        symbolic += [row[j] for row in analysis.Theta_symbolic]
    thetas = tuple(parameters)
    return MatchedPlant(
        states=xs,
        input=us[0],
        parameters=tuple(names),
        equations=tuple(equations),
        A=analysis.A,
        b=analysis.B,
        h=sympy.ImmutableMatrix(list(analysis.h)),
        regressor=(*analysis.Phi, *(-x for x in xs), *(-r for r in rs)),
        theta=np.array(ideal, dtype=np.float64),
        form="direct",
        declared_parameters=thetas,
        declared_values=np.array([float(parameters[p]) for p in thetas], dtype=np.float64),
        input_gain=None,
        Lambda=analysis.Lambda,
        gain_sign=analysis.signs,
        blocks=(("theta", 0, k), ("kx", k, k + n), ("kr", k + n, k + n + m)),
        unknown_A=analysis.unknown_A,
        bounds=tuple(bounds.get(p, (-np.inf, np.inf)) for p in thetas),
        symbolic_A=analysis.A_symbolic,
        symbolic_theta=tuple(symbolic),
        inputs=us,
        input_gains=analysis.gains,
    )


def with_ideal_input_gains(plant: MatchedPlant, Kx: Float2D, Kr: Float2D) -> MatchedPlant:
    """``plant`` (several inputs) with ``Kx*[:, j]``, ``Kr*[:, j]`` in channel ``j``'s blocks."""
    import dataclasses

    theta = np.array(plant.theta, dtype=np.float64)
    width = plant.n_parameters // plant.n_inputs
    _, x0, x1 = plant.block("kx")
    _, r0, r1 = plant.block("kr")
    for j in range(plant.n_inputs):
        theta[j * width + x0 : j * width + x1] = Kx[:, j]
        theta[j * width + r0 : j * width + r1] = Kr[:, j]
    return dataclasses.replace(plant, theta=theta)
