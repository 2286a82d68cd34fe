"""The matched plant: what the structure analysis produces, with the symbolic helpers both forms
use (:mod:`mrac_analysis.structure` for a known input gain, :mod:`mrac_analysis.structure_direct`
for an unknown one)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Literal

import numpy as np
import sympy

from ._typing import Float1D, Float2D
from .exceptions import StructureError

__all__ = ["MatchedPlant", "as_float", "exact_number", "is_zero", "same_function"]


@dataclass(frozen=True, eq=False)
class MatchedPlant:
    """A plant in the lesson's matched, linear-in-the-parameters form.

    ``xdot = A x + b [u + h(x) + theta^T phi(x)]`` (lesson section 3, with the known matched
    nonlinearity ``h`` cancelled by the control law).

    Attributes
    ----------
    states, parameters : tuple of sympy.Symbol
        State and unknown-parameter symbols, in declaration order.
    input : sympy.Symbol
        The control input symbol.
    equations : tuple of sympy.Expr
        The right-hand sides as declared (the truth the simulation integrates).
    A : ndarray, shape (n, n)
        Known linear part.
    b : ndarray, shape (n,)
        Constant input vector.
    h : sympy.Expr
        Known matched nonlinearity (zero for the lesson), including constant offsets.
    regressor : tuple of sympy.Expr
        ``phi(x)``, one entry per parameter, scaled so the parameter vector is the declared one.
    theta : ndarray, shape (p,)
        True parameter values (used by the plant only; hidden from the controller).
    """

    states: tuple[sympy.Symbol, ...]
    input: sympy.Symbol
    parameters: tuple[sympy.Symbol, ...]
    equations: tuple[sympy.Expr, ...]
    A: Float2D
    b: Float1D
    h: sympy.Expr
    regressor: tuple[sympy.Expr, ...]
    theta: Float1D
    notes: tuple[str, ...] = field(default=())
    form: Literal["known-gain", "direct"] = "known-gain"
    declared_parameters: tuple[sympy.Symbol, ...] = ()
    declared_values: Float1D | None = None
    input_gain: sympy.Symbol | None = None
    Lambda: float | Float1D = 1.0
    gain_sign: float | Float1D = 1.0
    blocks: tuple[tuple[str, int, int], ...] = ()
    unknown_A: np.ndarray | None = None
    bounds: tuple[tuple[float, float], ...] = ()
    symbolic_A: tuple[tuple[sympy.Expr, ...], ...] = ()
    symbolic_theta: tuple[sympy.Expr, ...] = ()
    inputs: tuple[sympy.Symbol, ...] = ()
    input_gains: tuple[sympy.Symbol | None, ...] = ()

    def __post_init__(self) -> None:
        if not self.blocks:
            object.__setattr__(self, "blocks", (("theta", 0, len(self.parameters)),))
        if not self.inputs:
            object.__setattr__(self, "inputs", (self.input,))
        if not self.input_gains:
            object.__setattr__(self, "input_gains", (self.input_gain,))

    @property
    def n_inputs(self) -> int:
        """Number of inputs ``m``. With several (the direct form of
        :mod:`mrac_analysis.structure_inputs`) ``b`` is ``B`` (``n x m``), ``Lambda`` and
        ``gain_sign`` hold one entry per input, ``h`` is the column of the ``m`` known terms,
        ``regressor`` is the shared ``omega = [Phi; -x; -r]`` and ``parameters`` / ``theta``
        are the ``m`` channels' estimates ``[Theta_j; kx_j; kr_j]`` one after the other (the
        ``blocks`` give one channel's layout)."""
        return len(self.inputs)

    @property
    def is_direct(self) -> bool:
        """Whether the input gain is unknown and ``kx``, ``kr`` adapt (the direct form)."""
        return self.form == "direct"

    def block(self, name: str) -> tuple[str, int, int]:
        """``(name, start, stop)`` of the estimate block ``name`` (``theta``, ``kx``, ``kr``)."""
        for block in self.blocks:
            if block[0] == name:
                return block
        raise KeyError(f"the {self.form} form has no estimate block {name!r}")

    @property
    def adapted(self) -> tuple[str, ...]:
        """The adapted blocks: ``theta`` (when ``Phi`` is not empty), ``kx``, ``kr``."""
        return tuple(name for name, start, stop in self.blocks if stop > start)

    @property
    def n_theta(self) -> int:
        """Number of ``Theta`` entries (the nonlinear regressor ``Phi``)."""
        _, start, stop = self.block("theta")
        return stop - start

    @property
    def theta_names(self) -> tuple[str, ...]:
        """Names of the ``Theta`` entries."""
        _, start, stop = self.block("theta")
        return self.parameter_names[start:stop]

    @property
    def plant_parameters(self) -> tuple[sympy.Symbol, ...]:
        """The declared parameters, which the plant's equations use (in the known-gain form the
        estimate's own symbols)."""
        return self.declared_parameters if self.is_direct else self.parameters

    @property
    def parameter_values(self) -> Float1D:
        """The declared parameters' true values, the plant's (the known-gain form: ``theta``)."""
        if self.is_direct and self.declared_values is not None:
            return self.declared_values
        return self.theta

    @property
    def plant_parameter_names(self) -> tuple[str, ...]:
        """The declared parameters (the plant's, which its equations use), in order."""
        return tuple(s.name for s in self.plant_parameters)

    @property
    def input_column(self) -> Float1D:
        """The true input column ``B Lambda`` (``b`` for a known gain)."""
        return self.b * self.Lambda if self.is_direct else self.b

    @property
    def sigma_direction(self) -> Float1D:
        """``B sgn(Lambda)``: ``sigma = e^T P B sgn(Lambda)`` (``b`` for a known gain)."""
        return self.b * self.gain_sign if self.is_direct else self.b

    @property
    def channel_width(self) -> int:
        """Length of one input's estimate, which the law acts on (``len(regressor)``; the whole
        estimate with one input)."""
        return len(self.regressor)

    @property
    def regressor_names(self) -> tuple[str, ...]:
        """Names of the regressor's entries: the estimate's (one input), or one input's with its
        suffix removed (``Theta1``, ``kx_x1``, ``kr_r1`` with several)."""
        if self.n_inputs == 1:
            return self.parameter_names
        suffix = f"_{self.inputs[0].name}"
        return tuple(name[: -len(suffix)] for name in self.parameter_names[: self.channel_width])

    @property
    def n_states(self) -> int:
        """Number of states ``n``."""
        return len(self.states)

    @property
    def n_parameters(self) -> int:
        """Number of unknown parameters ``p``."""
        return len(self.parameters)

    @property
    def state_names(self) -> tuple[str, ...]:
        """State names as declared."""
        return tuple(s.name for s in self.states)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Parameter names as declared."""
        return tuple(s.name for s in self.parameters)

    def uncertainty(self) -> sympy.Expr:
        """``theta^T phi(x)`` with the estimate's symbols (the lesson's Delta(x); in the direct
        form ``Theta^T Phi - kx^T x - kr r``)."""
        return sympy.Add(*(th * ph for th, ph in zip(self.parameters, self.regressor, strict=True)))

    def __str__(self) -> str:
        from .expressions.printing import to_text

        lines = [
            f"states      x = [{', '.join(self.state_names)}], input {self.input}",
            f"parameters  theta = [{', '.join(self.parameter_names)}] (true {self.theta.tolist()})",
            f"regressor   phi(x) = [{', '.join(to_text(r) for r in self.regressor)}]",
            f"A = {self.A.tolist()}",
            f"b = {self.b.tolist()}",
            f"h(x) = {to_text(self.h)}",
        ]
        if self.is_direct:
            lines[1:3] = [
                f"parameters  [{', '.join(self.plant_parameter_names)}] "
                f"(true {self.parameter_values.tolist()})",
                f"input gain  Lambda = {self.input_gain} (true {self.Lambda:g}, sign "
                f"{'+' if self.gain_sign > 0 else '-'}), input column B Lambda",
                f"adapted     {', '.join(self.adapted)}; regressor [Phi; -x; -r] = "
                f"[{', '.join(to_text(r) for r in self.regressor)}]",
            ]
            lines[4:6] = [
                f"A = {self.A.tolist()} (true; unknown entries absorbed by kx)",
                f"B = {self.b.tolist()}",
            ]
        return "\n".join(lines)


def as_float(value: sympy.Expr, what: str) -> float:
    if value.free_symbols:
        raise StructureError(f"{what} depends on {sorted(map(str, value.free_symbols))}")
    out = complex(sympy.N(value, 17))
    if out.imag != 0 or not np.isfinite(out.real):
        raise StructureError(f"{what} is not a finite real number: {value}")
    return out.real


def exact_number(value: float) -> sympy.Expr:
    """A float as an exact sympy number (1.0 -> 1, 0.5 -> 1/2), without string parsing."""
    fraction = Fraction(value).limit_denominator(10**12)
    if float(fraction) == value:
        return sympy.Rational(fraction.numerator, fraction.denominator)
    return sympy.Float(value)


def is_zero(expr: sympy.Expr, symbols: Sequence[sympy.Symbol]) -> bool:
    """Whether ``expr`` vanishes identically: expanded exactly, else probed numerically.

    ``sympy.simplify`` would settle identities such as ``sin^2 + cos^2 - 1`` too, but its cost
    grows steeply with the number of terms (a 40-term sum took seconds); an expansion plus
    evaluation at fixed pseudo-random points is cheap and decides every case met in practice.
    """
    expanded = sympy.expand(expr)
    if expanded == 0:
        return True
    free = sorted(expanded.free_symbols, key=str)
    if any(s not in symbols for s in free):
        return False
    rng = np.random.default_rng(20261214)
    for _ in range(6):
        point = {
            s: sympy.Float(float(v))
            for s, v in zip(free, rng.uniform(-1.7, 1.9, len(free)), strict=True)
        }
        value = complex(expanded.evalf(30, subs=point))
        if not abs(value) <= 1e-12:
            return False
    return True


def same_function(
    candidates: Sequence[tuple[int, sympy.Expr]], symbols: Sequence[sympy.Symbol]
) -> sympy.Expr | None:
    """The common value of ``candidates`` if they are all equal, else None."""
    first = candidates[0][1]
    for _, other in candidates[1:]:
        if not is_zero(other - first, symbols):
            return None
    return first
