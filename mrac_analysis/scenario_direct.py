"""The ``[adaptation]`` keys of the direct form: ``gamma_x``, ``gamma_r``, ``initial_kx``,
``initial_kr`` (issue 13; Lavretsky & Wise 2013, ch. 9-10).

The direct form's estimate is ``[Theta; kx; kr]`` with the block-diagonal gain
``blockdiag(Gamma_theta, Gamma_x, Gamma_r)`` (:mod:`mrac_analysis.structure_direct`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.linalg

from ._typing import Float1D, Float2D
from .exceptions import ScenarioError
from .structure import MatchedPlant
from .validation import as_matrix, as_number, as_positive_definite, as_vector

__all__ = ["DIRECT_KEYS", "direct_adaptation", "gamma_changes", "input_gamma"]

DIRECT_KEYS = ("gamma_x", "gamma_r", "initial_kx", "initial_kr")
"""The ``[adaptation]`` keys only a direct design takes."""


def _scalar_or_list(value: Any, *, key: str) -> Any:
    """One input: a number stands for the 1-vector (or 1x1 matrix) ``[value]``."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return [as_number(value, key=key)]
    return value


def direct_adaptation(
    table: Mapping[str, Any], plant: MatchedPlant, notes: list[str]
) -> tuple[Float2D, Float1D]:
    """The direct form's ``Gamma = blockdiag(Gamma_theta, Gamma_x, Gamma_r)`` and initial
    estimate ``[Theta(0); kx(0); kr(0)]`` from the ``[adaptation]`` table (notes appended)."""
    n, p_theta, m = plant.n_states, plant.n_theta, plant.n_inputs
    blocks = []
    if p_theta:
        if "gamma" not in table:
            raise ScenarioError(
                f"adaptation.gamma: required: the plant has {p_theta} nonlinear terms Theta^T "
                f"Phi (Phi = {[str(phi) for phi in plant.regressor[:p_theta]]}) to adapt"
            )
        gamma, note = as_positive_definite(table["gamma"], key="adaptation.gamma", size=p_theta)
        blocks.append(gamma)
        if note:
            notes.append(note)
    elif "gamma" in table:
        raise ScenarioError(
            "adaptation.gamma: the plant has no nonlinear term Theta^T Phi to adapt (only kx and "
            "kr adapt here); remove gamma, or use gamma_x and gamma_r"
        )
    for key, size, what in (("gamma_x", n, "kx, the state gain"), ("gamma_r", m, "kr")):
        if key not in table:
            raise ScenarioError(
                f"adaptation.{key}: required: the input gain "
                f"{', '.join(str(g) for g in plant.input_gains if g is not None)} is unknown, so "
                f"{what} adapts (give {size} positive entries, its diagonal, or the matrix)"
            )
        value = _scalar_or_list(table[key], key=f"adaptation.{key}")
        matrix, note = as_positive_definite(value, key=f"adaptation.{key}", size=size)
        blocks.append(matrix)
        if note:
            notes.append(note)
    gamma_full = scipy.linalg.block_diag(*blocks)
    if m > 1:
        return _initial_channels(table, plant, np.kron(np.eye(m), gamma_full))
    theta0 = np.zeros(0)
    if p_theta or table.get("initial_estimate", []) != []:
        theta0 = as_vector(
            table.get("initial_estimate", [0.0] * p_theta),
            key="adaptation.initial_estimate",
            length=p_theta,
        )
    kx0 = as_vector(table.get("initial_kx", [0.0] * n), key="adaptation.initial_kx", length=n)
    kr0 = as_vector(
        _scalar_or_list(table.get("initial_kr", 0.0), key="adaptation.initial_kr"),
        key="adaptation.initial_kr",
        length=1,
    )
    return np.asarray(gamma_full, dtype=np.float64), np.concatenate([theta0, kx0, kr0])


def _initial_channels(
    table: Mapping[str, Any], plant: MatchedPlant, gamma: Float2D
) -> tuple[Float2D, Float1D]:
    """Several inputs: the gain of the ``m`` channels ``[Theta_j; kx_j; kr_j]`` (one
    ``blockdiag(Gamma_theta, Gamma_x, Gamma_r)`` each) and their initial estimates, from
    ``initial_estimate`` (``k x m``), ``initial_kx`` (``n x m``) and ``initial_kr`` (``m x m``),
    column ``j`` for input ``j``; zeros by default."""
    n, k, m = plant.n_states, plant.n_theta, plant.n_inputs
    parts = []
    for key, rows in (("initial_estimate", k), ("initial_kx", n), ("initial_kr", m)):
        if key not in table:
            parts.append(np.zeros((rows, m)))
            continue
        matrix = as_matrix(table[key], key=f"adaptation.{key}") if rows else np.zeros((0, m))
        if matrix.shape != (rows, m):
            raise ScenarioError(
                f"adaptation.{key}: must be {rows} x {m} (one column per input), got shape "
                f"{matrix.shape}"
            )
        parts.append(matrix)
    stacked = np.vstack(parts)
    return np.asarray(gamma, dtype=np.float64), stacked.T.reshape(-1).astype(np.float64)


def gamma_changes(plant: MatchedPlant, gamma: Float2D) -> dict[str, Any]:
    """The ``[adaptation]`` edits that give a design the whole estimate's gain ``gamma``:
    ``adaptation.gamma`` for a known input gain; its diagonal blocks ``gamma`` (when ``Phi`` is
    not empty), ``gamma_x`` and ``gamma_r`` in the direct form (which has no cross terms
    between blocks: ScenarioError for a ``gamma`` that has some)."""
    matrix = np.asarray(gamma, dtype=np.float64)
    if not plant.is_direct:
        return {"adaptation.gamma": matrix.tolist()}
    keys = {"theta": "adaptation.gamma", "kx": "adaptation.gamma_x", "kr": "adaptation.gamma_r"}
    if plant.n_inputs > 1:
        # Several inputs: every input's block has the same gain, Gamma = kron(I_m, Gamma_1).
        w = plant.channel_width
        one = matrix[:w, :w]
        if matrix.shape != (w * plant.n_inputs,) * 2 or np.any(
            matrix != np.kron(np.eye(plant.n_inputs), one)
        ):
            raise ScenarioError(
                "adaptation.gamma: with several inputs every input's estimate has the same "
                "gain blockdiag(Gamma_theta, Gamma_x, Gamma_r); this gain differs between inputs"
            )
        matrix = one
    changes: dict[str, Any] = {}
    covered = np.zeros(matrix.shape, dtype=bool)
    for name, start, stop in plant.blocks:
        if stop > start:
            changes[keys[name]] = matrix[start:stop, start:stop].tolist()
            covered[start:stop, start:stop] = True
    if np.any(matrix[~covered] != 0.0):
        raise ScenarioError(
            "adaptation.gamma: the direct form's gain is block diagonal, "
            "blockdiag(Gamma_theta, Gamma_x, Gamma_r); this gain couples the blocks"
        )
    return changes


def input_gamma(plant: MatchedPlant, gamma: Float2D) -> Float2D:
    """The gain one input's estimate adapts with: ``gamma`` itself with one input; its first
    block with several (every input's block has the same gain, ``kron(I_m, Gamma_1)``)."""
    if plant.n_inputs == 1:
        return gamma
    w = plant.channel_width
    return np.asarray(gamma)[:w, :w]
