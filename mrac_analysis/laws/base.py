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

Everything else a law is, it declares on its class (see :class:`AdaptiveLaw`): its options as
:class:`~mrac_analysis.laws.options.Option` specs, from which validation, :meth:`~AdaptiveLaw.pack`,
:meth:`~AdaptiveLaw.settings` and the documentation derive; the options a comparison uses; the
options under which it is the gradient law; what makes it non-smooth; its update in sympy for the
report; its guarantee and reference.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .._typing import ArrayLike, Float1D
from ..exceptions import ScenarioError
from ..validation import printable
from ._kernels import no_filter, no_post_step
from .options import Option, require_nonnegative, require_positive, validation_order

if TYPE_CHECKING:
    import sympy

    from ..design import Design
    from ..matched_plant import MatchedPlant
    from ..reference import ReferenceModel

__all__ = [
    "AdaptiveLaw",
    "LawSymbols",
    "exact",
    "no_post_step",
    "require_nonnegative",
    "require_positive",
]


class AdaptiveLaw(ABC):
    """Base class of adaptive laws.

    A subclass sets the class attributes below and :meth:`rate`; the constructor (keyword-only)
    validates the options from :attr:`option_specs`, :meth:`from_options` rejects keys that are
    none of them. Register it with :func:`mrac_analysis.laws.register_law`.

    Attributes
    ----------
    name : str
        Registry key used in scenario files (``[adaptation] law = "..."``).
    option_specs : tuple of Option
        The ``[adaptation]`` options this law accepts beside the common ones, declared once.
    options : tuple of str
        Their names, in declaration order (derived from :attr:`option_specs`).
    guarantee : str
        What the law guarantees, in one sentence, for documentation and reports.
    reference : str
        Where the law and its proof come from.
    comparison : Mapping
        The options the robust-variants comparison uses when the scenario gives none (see
        :meth:`comparison_options`).
    compared : bool
        Whether the comparison runs the law when neither the caller nor the scenario lists laws.
    update : callable
        The numba-compatible update function (see module docstring).
    post_step : callable
        The numba-compatible post-step projection (see module docstring).
    filters : bool
        The law has a continuous state of its own, one entry per estimate (``ctx.filtered``),
        integrated by RK4 with the plant from :attr:`filter_rate` (the MIT rule's sensitivity
        filters); such a law runs with ``method = "rk4"`` only.
    filter_rate : callable
        ``filter_rate(ctx, out)`` writes the derivative of ``ctx.filtered`` (numba-compatible).
    direct_only : bool
        The law is defined for the direct form only (an unknown input gain, adaptive kx, kr).
    """

    name: ClassVar[str]
    option_specs: ClassVar[tuple[Option, ...]] = ()
    options: ClassVar[tuple[str, ...]] = ()
    guarantee: ClassVar[str] = ""
    reference: ClassVar[str] = ""
    comparison: ClassVar[Mapping[str, Any]] = MappingProxyType({})
    compared: ClassVar[bool] = True
    update: ClassVar[Callable[..., None]]
    post_step: ClassVar[Callable[..., None]] = staticmethod(no_post_step)
    filters: ClassVar[bool] = False
    filter_rate: ClassVar[Callable[..., None]] = staticmethod(no_filter)
    direct_only: ClassVar[bool] = False
    _order: ClassVar[tuple[Option, ...]] = ()

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls.options = tuple(spec.name for spec in cls.option_specs)
        cls._order = validation_order(cls.option_specs)

    def __init__(self, **options: Any) -> None:
        unknown = sorted(set(options) - set(self.options))
        if unknown:
            if not self.options:
                raise TypeError(f"law '{self.name}' takes no options, got {unknown}")
            raise TypeError(
                f"law '{self.name}' got unexpected options {unknown} "
                f"(its options: {', '.join(self.options)})"
            )
        self.check_combination(options)
        values: dict[str, Any] = {}
        self._given: dict[str, Any] = {}
        for spec in self._order:
            values[spec.name] = spec.resolve(options, values, self.name)
            if options.get(spec.name) is not None:
                self._given[spec.name] = spec.setting(values[spec.name])
        for key, value in values.items():
            setattr(self, key, value)

    @classmethod
    def check_combination(cls, given: Mapping[str, Any]) -> None:
        """Reject a combination of given options before any is validated (default: none)."""
        return None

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

    @classmethod
    def comparison_options(cls, design: Design) -> dict[str, Any]:
        """Options of the law in a comparison on ``design`` when the scenario gives none."""
        return dict(cls.comparison)

    @classmethod
    def bound_defaults(
        cls, given: Mapping[str, Any], box: Callable[[], tuple[Float1D, Float1D] | None]
    ) -> dict[str, Any]:
        """Options the law takes from the declared parameter bounds when the scenario gives
        none: ``box()`` is the ideal estimate's box (:mod:`mrac_analysis.estimate_bounds`,
        widened to contain the initial estimate) or None. Default: nothing."""
        return {}

    @classmethod
    def examples(cls, n_parameters: int) -> tuple[dict[str, Any], ...]:
        """Valid option sets that together reach every branch of the update (docs, tests)."""
        return (dict(cls.comparison),)

    @classmethod
    def gradient_options(cls, n_parameters: int) -> tuple[dict[str, Any], ...]:
        """Option sets under which the law performs the gradient law's floating-point operations
        (its modification switched off); empty when there are none."""
        return ()

    def for_plant(
        self, plant: MatchedPlant, reference: ReferenceModel | None = None
    ) -> AdaptiveLaw:
        """The law as it runs on ``plant`` (the structure analysis' result) with the reference
        model ``reference``: a law that needs the plant's known part (concurrent learning:
        ``A``, ``b``, or ``Am``, ``bm`` in the direct form) returns a copy bound to it, or
        raises :class:`ScenarioError` for a plant it cannot run on. Default: ``self``."""
        return self

    def pack(self, n_parameters: int) -> Float1D:
        """The law's options as the float vector handed to :attr:`update`: every option in
        declaration order (absent: 0, flags 0 or 1, a choice its index, a vector its entries)."""
        values = [v for spec in self.option_specs for v in spec.packed(getattr(self, spec.name))]
        return np.array(values, dtype=np.float64)

    def state_size(self, n_states: int, n_parameters: int) -> int:
        """Length of the law's own state (``ctx.state``); 0 (none) by default."""
        return 0

    def initial_state(self, n_states: int, n_parameters: int) -> Float1D:
        """The law's own state at ``t = 0`` (zeros of :meth:`state_size` by default)."""
        return np.zeros(self.state_size(n_states, n_parameters), dtype=np.float64)

    def settings(self) -> dict[str, Any]:
        """The law's options as given, validated (for tables, reports and JSON)."""
        return dict(self._given)

    def kink(self) -> str | None:
        """What makes the closed loop non-smooth under this law (e.g. ``"the hard dead zone"``),
        or None for a smooth update; an RK4 order study reads it."""
        return None

    def check_initial(self, theta0: ArrayLike) -> None:
        """Raise :class:`ScenarioError` unless the law accepts the initial estimate (default:
        any)."""
        return None

    @abstractmethod
    def rate(self, s: LawSymbols) -> sympy.Matrix:
        """``thetahat_dot`` as a sympy column in the symbols ``s``: the equation :attr:`update`
        computes, for the report (:func:`mrac_analysis.equations.adaptive_law`)."""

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


def exact(value: float) -> sympy.Expr:
    """An option value as an exact sympy number, for :meth:`AdaptiveLaw.rate`."""
    from ..structure import exact_number

    return exact_number(float(value))


@dataclass(frozen=True)
class LawSymbols:
    """What a law's :meth:`~AdaptiveLaw.rate` is written in (symbols or expressions).

    Attributes
    ----------
    theta_hat, phi, e : sympy.Matrix
        Columns of the estimate, the regressor and the tracking error.
    sigma : sympy.Expr
        The adaptation signal ``e^T P b``.
    gamma : sympy.Matrix
        The adaptation gain.
    """

    theta_hat: sympy.Matrix
    phi: sympy.Matrix
    sigma: sympy.Expr
    gamma: sympy.Matrix
    e: sympy.Matrix

    def gradient(self) -> sympy.Matrix:
        """``Gamma phi sigma``, the lesson's gradient rate (section 5, boxed)."""
        return (self.gamma * self.phi) * self.sigma
