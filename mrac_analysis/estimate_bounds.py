"""The box the ideal estimate lies in, from the bounds the designer declared on the parameters.

A scenario may declare ``name = { value = v, min = lo, max = hi }``: what is known before any
data. When every parameter is bounded on both sides, the ideal estimate lies in a box that
follows from them alone, without the true values: the projection law's default set and the
variants comparison's projection use it (issue 13; before, the radius came from the true
``theta``, which a real user does not know).

For a known input gain the estimate is the parameter vector, so the box is the declared one. In
the direct form the ideal ``Theta*`` entries are ``p``, ``p / Lambda`` or ``1 / Lambda`` and
``kx*``, ``kr*`` solve ``A(p) + B Lambda kx*^T = Am``, ``B Lambda kr* = bm`` with ``A`` affine in
each parameter; each entry is monotone in each parameter separately (``Lambda`` has a known
sign), so its extremes over the box are attained at the box's corners, which are evaluated
exactly (at most :data:`MAX_CORNERS`).
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from ._typing import Float1D
from .matched_plant import MatchedPlant
from .reference import ReferenceModel, ideal_gains

__all__ = ["MAX_CORNERS", "design_box", "estimate_bounds", "ideal_estimate"]

MAX_CORNERS = 4096
"""Most corners of the parameter box evaluated (12 bounded parameters); beyond, no default."""


def ideal_estimate(plant: MatchedPlant, reference: ReferenceModel, values: Float1D) -> Float1D:
    """The ideal estimate for the plant's parameters ``values`` (declared order): ``values``
    itself for a known gain, ``[Theta*; kx*; kr*]`` in the direct form."""
    if not plant.is_direct:
        return np.asarray(values, dtype=np.float64)
    point = dict(zip(plant.plant_parameters, (float(v) for v in values), strict=True))
    A = np.array([[float(entry.subs(point)) for entry in row] for row in plant.symbolic_A])
    if plant.n_inputs > 1:
        return _inputs_estimate(plant, reference, point, A)
    assert plant.input_gain is not None
    column = plant.b * point[plant.input_gain]
    gains = ideal_gains(A, column, reference)
    theta = [float(expr.subs(point)) for expr in plant.symbolic_theta]
    return np.array([*theta, *gains.kx, gains.kr], dtype=np.float64)


def estimate_bounds(
    plant: MatchedPlant, reference: ReferenceModel
) -> tuple[Float1D, Float1D] | None:
    """``(lower, upper)`` of the ideal estimate over the declared parameter box, or None when a
    parameter is unbounded on a side (or the box has more than :data:`MAX_CORNERS` corners);
    with several inputs the hull of the inputs' boxes (a law's options have one input's length,
    shared by every input's block)."""
    bounds = plant.bounds
    if not bounds or not all(np.isfinite(lo) and np.isfinite(hi) for lo, hi in bounds):
        return None
    if not plant.is_direct:
        return (
            np.array([lo for lo, _ in bounds], dtype=np.float64),
            np.array([hi for _, hi in bounds], dtype=np.float64),
        )
    if 2 ** len(bounds) > MAX_CORNERS:
        return None
    corners = np.array(
        [ideal_estimate(plant, reference, np.array(c)) for c in itertools.product(*bounds)]
    )
    if plant.n_inputs > 1:
        corners = corners.reshape(-1, plant.channel_width)  # every input's block alike
    return corners.min(axis=0), corners.max(axis=0)


def design_box(
    plant: MatchedPlant, reference: ReferenceModel, initial: Float1D
) -> tuple[Float1D, Float1D] | None:
    """:func:`estimate_bounds` widened to contain the ``initial`` estimate (a projection's set
    must contain it), or None."""
    found = estimate_bounds(plant, reference)
    if found is None:
        return None
    start = np.asarray(initial, dtype=np.float64).reshape(-1, found[0].shape[0])
    return np.minimum(found[0], start.min(axis=0)), np.maximum(found[1], start.max(axis=0))


def _inputs_estimate(
    plant: MatchedPlant, reference: ReferenceModel, point: dict[Any, float], A: Any
) -> Float1D:
    """Several inputs: every input's ideal block ``[Theta*_j; Kx*[:, j]; Kr*[:, j]]``."""
    from .structure_inputs import matching_gains

    gains = np.array([1.0 if g is None else point[g] for g in plant.input_gains])
    Kx, Kr = matching_gains(A, plant.b * gains, reference.Am, reference.bm)
    k = plant.n_theta
    theta = np.array([float(expr.subs(point)) for expr in plant.symbolic_theta])
    blocks = [
        np.concatenate([theta[j * k : (j + 1) * k], Kx[:, j], Kr[:, j]])
        for j in range(plant.n_inputs)
    ]
    return np.concatenate(blocks).astype(np.float64)
