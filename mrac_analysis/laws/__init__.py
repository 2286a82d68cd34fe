"""Adaptive laws: one small type per file, registered here by name.

Adding a law is one new file and one line in :data:`LAWS`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ..exceptions import ScenarioError
from ..schema import suggestion
from .base import AdaptiveLaw
from .deadzone import DeadZone
from .emod import EModification
from .gradient import Gradient
from .normalized import Normalized
from .projection import Projection
from .sigma import SigmaModification

__all__ = [
    "LAWS",
    "AdaptiveLaw",
    "DeadZone",
    "EModification",
    "Gradient",
    "Normalized",
    "Projection",
    "SigmaModification",
    "law_from_options",
]

LAWS: dict[str, type[AdaptiveLaw]] = {
    Gradient.name: Gradient,
    Projection.name: Projection,
    SigmaModification.name: SigmaModification,
    EModification.name: EModification,
    DeadZone.name: DeadZone,
    Normalized.name: Normalized,
}
"""Registered adaptive laws by scenario name."""


def law_from_options(
    name: str, options: Mapping[str, Any], *, key: str = "adaptation"
) -> AdaptiveLaw:
    """Look up law ``name`` and build it from its ``[adaptation]`` options."""
    try:
        cls = LAWS[name]
    except KeyError:
        hint = suggestion(name, LAWS, style="()")
        raise ScenarioError(
            f"{key}.law: unknown adaptive law {name!r}{hint}; valid: {', '.join(LAWS)}"
        ) from None
    return cls.from_options(options, key=key)
