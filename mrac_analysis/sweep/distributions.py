"""The distributions of a sweep's random keys (``uniform(a,b)``, ``normal(m,s)``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._typing import Float1D
from ..exceptions import ScenarioError

__all__ = ["DISTRIBUTIONS", "Distribution", "Normal", "Uniform"]


@dataclass(frozen=True)
class Distribution:
    """A distribution of one varied key; subclasses draw with :meth:`sample`."""

    def sample(self, rng: np.random.Generator, size: int) -> Float1D:
        """``size`` independent draws."""
        raise NotImplementedError


@dataclass(frozen=True)
class Uniform(Distribution):
    """Uniform on ``[low, high)``."""

    low: float
    high: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.low < self.high):
            raise ScenarioError(
                f"uniform({self.low!r}, {self.high!r}): needs finite bounds with low < high"
            )

    def sample(self, rng: np.random.Generator, size: int) -> Float1D:
        return rng.uniform(self.low, self.high, size)

    def __str__(self) -> str:
        return f"uniform({self.low!r}, {self.high!r})"


@dataclass(frozen=True)
class Normal(Distribution):
    """Normal with ``mean`` and standard deviation ``std > 0``."""

    mean: float
    std: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mean) and math.isfinite(self.std) and self.std > 0):
            raise ScenarioError(
                f"normal({self.mean!r}, {self.std!r}): needs a finite mean and a standard "
                "deviation > 0"
            )

    def sample(self, rng: np.random.Generator, size: int) -> Float1D:
        return rng.normal(self.mean, self.std, size)

    def __str__(self) -> str:
        return f"normal({self.mean!r}, {self.std!r})"


DISTRIBUTIONS: dict[str, type[Distribution]] = {"uniform": Uniform, "normal": Normal}
"""The distributions by the name a ``--vary`` value calls them."""
