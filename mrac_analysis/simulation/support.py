"""What the compiled closed loop supports, checked before a kernel is generated or packed."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..exceptions import ScenarioError

if TYPE_CHECKING:
    from ..design import Design

__all__ = ["check_several_inputs"]


def check_several_inputs(design: Design) -> None:
    """ScenarioError (exit 2), naming the key, for what the closed loop of several inputs does
    not do yet: a law with filters or a state of its own."""
    plant = design.plant
    if plant.n_inputs == 1:
        return
    names = ", ".join(u.name for u in plant.inputs)
    what = f"with {plant.n_inputs} inputs ({names})"
    law = design.law
    if law.filters or law.state_size(plant.n_states, plant.channel_width):
        raise ScenarioError(
            f"adaptation.law: {what} each input's estimate runs the law on its own, which "
            f"law '{law.name}' (filters or a state of its own) does not support yet; use "
            "gradient, sigma, emod, projection, deadzone or normalized"
        )
