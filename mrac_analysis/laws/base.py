"""The contract every adaptive law fulfils.

A law is a small immutable object holding its validated options (``sigma``, ``bound``, ...) and two
plain, numba-compatible functions written once and used by every simulation path, both over a
context ``ctx`` (:data:`~mrac_analysis.laws._kernels.LawContext`: ``t, x, r, u, e, sigma, phi,
theta_hat, state, gamma, params, step``):

``update(ctx, out)``
    writes ``thetahat_dot`` into ``out``. ``ctx.sigma`` is the scalar ``e^T P b`` of the lesson
    (section 5), ``ctx.gamma`` the adaptation-gain matrix, ``ctx.params`` the float vector from
    :meth:`AdaptiveLaw.pack`, ``ctx.state`` the law's own state (read-only here).
``post_step(ctx)``
    runs after each estimator step: may change ``ctx.theta_hat`` in place (an exact projection)
    and the law's own ``ctx.state`` (its discrete-time update); a no-op for most laws.

A law with a state of its own declares its length (:meth:`AdaptiveLaw.state_size`) and initial
value (:meth:`AdaptiveLaw.initial_state`); the kernel allocates it and passes it in ``ctx``.

The simulation kernel generator imports these two functions by module and name and compiles them
with numba, so the law's equation exists in exactly one place.
"""

from __future__ import annotations

import math
from abc import ABC
from collections.abc import Callable, Mapping
from typing import Any, ClassVar

import numpy as np

from .._typing import Float1D
from ..exceptions import ScenarioError
from ..validation import describe, printable, quote
from ._kernels import no_post_step

__all__ = ["AdaptiveLaw", "no_post_step", "require_nonnegative", "require_positive"]


def _number(name: str, value: Any, law: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ScenarioError(
            f"adaptation.{name}: law '{law}' expects a number, got {describe(value)}"
        )
    try:
        out = float(value)
    except OverflowError:
        out = math.inf
    if not math.isfinite(out):
        raise ScenarioError(
            f"adaptation.{name}: must be finite for law '{law}', got {quote(value)}"
        )
    return out


def require_nonnegative(name: str, value: Any, law: str) -> float:
    """Validate a finite number ``>= 0``; the error names ``adaptation.<name>``."""
    out = _number(name, value, law)
    if out < 0:
        raise ScenarioError(f"adaptation.{name}: must be >= 0 for law '{law}', got {quote(value)}")
    return out


def require_positive(name: str, value: Any, law: str) -> float:
    """Validate a finite number ``> 0``; the error names ``adaptation.<name>``."""
    out = _number(name, value, law)
    if out <= 0:
        raise ScenarioError(f"adaptation.{name}: must be > 0 for law '{law}', got {quote(value)}")
    return out


class AdaptiveLaw(ABC):
    """Base class of adaptive laws.

    Subclasses set the class attributes below, validate their options in ``__init__`` (keyword-only,
    unknown options rejected by :meth:`from_options`), and implement :meth:`pack`.

    Attributes
    ----------
    name : str
        Registry key used in scenario files (``[adaptation] law = "..."``).
    options : tuple of str
        The ``[adaptation]`` keys this law accepts beside the common ones.
    guarantee : str
        What the law guarantees, in one sentence, for documentation and reports.
    reference : str
        Where the law and its proof come from.
    update : callable
        The numba-compatible update function (see module docstring).
    post_step : callable
        The numba-compatible post-step projection (see module docstring).
    """

    name: ClassVar[str]
    options: ClassVar[tuple[str, ...]] = ()
    guarantee: ClassVar[str] = ""
    reference: ClassVar[str] = ""
    update: ClassVar[Callable[..., None]]
    post_step: ClassVar[Callable[..., None]] = staticmethod(no_post_step)

    @classmethod
    def from_options(cls, options: Mapping[str, Any], *, key: str = "adaptation") -> AdaptiveLaw:
        """Build the law from scenario options, rejecting keys that belong to no option."""
        unknown = sorted(set(options) - set(cls.options))
        if unknown:
            accepted = ", ".join(cls.options) if cls.options else "none"
            raise ScenarioError(
                f"{key}.{printable(str(unknown[0]), limit=80)}: not an option of law "
                f"'{cls.name}' (its options: {accepted})"
            )
        return cls(**dict(options))

    def pack(self, n_parameters: int) -> Float1D:
        """The law's options as the float vector handed to :attr:`update` (empty by default)."""
        return np.zeros(0, dtype=np.float64)

    def state_size(self, n_states: int, n_parameters: int) -> int:
        """Length of the law's own state (``ctx.state``); 0 (none) by default."""
        return 0

    def initial_state(self, n_states: int, n_parameters: int) -> Float1D:
        """The law's own state at ``t = 0`` (zeros of :meth:`state_size` by default)."""
        return np.zeros(self.state_size(n_states, n_parameters), dtype=np.float64)

    def settings(self) -> dict[str, Any]:
        """The law's options as given (for tables, reports and JSON)."""
        return {}

    def describe(self) -> str:
        """``name(option=value, ...)`` for tables."""
        opts = ", ".join(f"{k}={v}" for k, v in self.settings().items())
        return f"{self.name}({opts})" if opts else self.name

    def __repr__(self) -> str:
        return f"<AdaptiveLaw {self.describe()}>"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, AdaptiveLaw) or type(self) is not type(other):
            return False
        return self.settings() == other.settings()

    def __hash__(self) -> int:
        return hash((type(self).__name__, tuple(sorted(map(str, self.settings().items())))))
