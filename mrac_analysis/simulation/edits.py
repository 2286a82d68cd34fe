"""The fast path of sweeps: kernel inputs of an edited design without rebuilding it."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from ..design import Design
from ..laws import LAWS, law_from_options
from ..schema import check_key
from ..validation import as_number, as_positive_definite, as_vector
from .inputs import KernelInputs, kernel_inputs, own_array

__all__ = ["edited_inputs"]


def edited_inputs(
    design: Design, changes: Mapping[str, Any], base: KernelInputs | None = None
) -> KernelInputs | None:
    """Kernel inputs of ``design_with(design, changes)`` without rebuilding the design.

    The fast path of sweeps: keys that only change numbers the kernel takes as arguments —
    ``plant.parameters.<name>``, ``plant.initial_state``, ``reference_model.initial_state``,
    ``adaptation.gamma``, ``adaptation.initial_estimate``, the law's numeric options
    (``adaptation.sigma``, ``adaptation.bound``, ...) and ``actuator.limit`` — are validated
    with the same validators and messages as a scenario file and written into a copy of
    ``base`` (default :func:`kernel_inputs` of ``design``). The structure analysis, code
    generation and Lyapunov solve are skipped.

    Returns
    -------
    KernelInputs or None
        None when a key needs the full rebuild (any other key): use
        :func:`mrac_analysis.scenario.design_with`.

    Raises
    ------
    ScenarioError
        For an invalid value, naming the key.
    """
    plant = design.plant
    n, p = plant.n_states, plant.n_parameters
    inputs = kernel_inputs(design) if base is None else base
    theta = inputs.theta.copy()
    z0 = inputs.z0.copy()
    gamma = inputs.gamma
    limit = inputs.limit
    law_options = dict(design.law.settings())
    law_changed = False
    option_names = set(type(design.law).options)
    # The direct form's parameters determine the ideal gains and its adaptation keys fill
    # blocks of one estimate: those edits rebuild the design.
    direct_only = ("plant.initial_state", "reference_model.initial_state", "actuator.limit")
    for key, value in changes.items():
        if plant.is_direct and key not in direct_only:
            table, leaf = check_key(design.document, key, LAWS)
            if not (table == "adaptation" and leaf in option_names):
                return None
        # The schema reads the key (the same checks and messages as design_with); this maps
        # the keys that are kernel arguments to them.
        table, leaf = check_key(design.document, key, LAWS)
        if table == "plant.parameters" and leaf in plant.parameter_names:
            theta[plant.parameter_names.index(leaf)] = as_number(value, key=key)
        elif key == "plant.initial_state":
            z0[:n] = as_vector(value, key=key, length=n)
        elif key == "reference_model.initial_state":
            z0[n : 2 * n] = as_vector(value, key=key, length=n)
        elif key == "adaptation.initial_estimate":
            z0[2 * n :] = as_vector(value, key=key, length=p)
        elif key == "adaptation.gamma":
            gamma, _ = as_positive_definite(value, key=key, size=p)
        elif table == "adaptation" and leaf in option_names:
            law_options[leaf] = value
            law_changed = True
        elif key == "actuator.limit":
            limit = as_number(value, key=key, positive=True)
        else:
            return None
    law = law_from_options(design.law.name, law_options) if law_changed else design.law
    check_initial = getattr(law, "check_initial", None)
    if check_initial is not None:
        check_initial(z0[2 * n :])
    return replace(
        inputs,
        z0=z0,
        theta=theta,
        ideal=own_array(theta),
        gamma=own_array(gamma),
        law_params=np.ascontiguousarray(law.pack(plant.channel_width), dtype=np.float64),
        law_state0=own_array(law.initial_state(n, plant.channel_width)),
        limit=float(limit),
    )
