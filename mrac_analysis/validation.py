"""Small validators used at the boundary (scenario loading and public constructors).

Each raises :class:`~mrac_analysis.exceptions.ScenarioError` whose message names the key, what was
expected and what was received (harold's ``_assert_*`` style).
"""

from __future__ import annotations

import math
import unicodedata
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from ._typing import Float1D, Float2D
from .exceptions import ScenarioError

if TYPE_CHECKING:
    from .design import SimulationSettings

__all__ = [
    "as_matrix",
    "as_number",
    "as_positive_definite",
    "as_text",
    "as_vector",
    "describe",
    "expression_text",
    "printable",
    "quote",
    "required",
    "string",
    "unprintable_character",
    "validate_pe_window",
]

_UNPRINTABLE_CATEGORIES = frozenset({"Cc", "Cf", "Cs", "Zl", "Zp"})
"""Control and format characters, surrogates, line and paragraph separators: characters that
end a line, reorder or hide text, or cannot be encoded as UTF-8 (CSV, JSON, PDF)."""


def quote(value: Any, limit: int = 60) -> str:
    """``repr(value)`` for an error message, shortened to ``limit`` characters."""
    try:
        text = repr(value)
    except ValueError:  # an int beyond sys.get_int_max_str_digits()
        if not isinstance(value, int):
            raise
        text = f"<{_digits(value)}-digit integer>"
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    return text


def describe(value: Any) -> str:
    """Short description of a received value for error messages."""
    return f"{quote(value)} ({type(value).__name__})"


def unprintable_character(text: str) -> tuple[int, str] | None:
    """``(position, description)`` of the first control or format character of ``text``, or None.

    Positions count from 1; the description names the code point (``U+0000``) and its Unicode
    name when it has one.
    """
    for position, char in enumerate(text, start=1):
        if unicodedata.category(char) in _UNPRINTABLE_CATEGORIES:
            name = unicodedata.name(char, "")
            return position, f"U+{ord(char):04X}" + (f" ({name})" if name else "")
    return None


def printable(text: str, *, limit: int | None = None) -> str:
    """``text`` for a one-line message: as it is when printable, else its ``repr`` (escapes).

    ``limit`` shortens longer text to that many characters, ending in ``...``.
    """
    if unprintable_character(text) is not None:
        text = repr(text)
    if limit is not None and len(text) > limit:
        text = text[: max(limit - 3, 0)] + "..."
    return text


def as_text(value: Any, *, key: str, max_length: int, allow_empty: bool = False) -> str:
    """A label (a name, a title): a string of printable characters, at most ``max_length`` long.

    Labels are shown in figures, written to CSV and JSON and printed, so control characters
    (NUL, newlines, tabs, escape sequences), format characters (bidirectional overrides,
    zero-width characters) and unpaired surrogates are refused, naming the first one.
    """
    if not isinstance(value, str):
        raise ScenarioError(f"{key}: expected a string, got {describe(value)}")
    if not allow_empty and not value.strip():
        raise ScenarioError(f"{key}: must not be empty")
    if len(value) > max_length:
        raise ScenarioError(f"{key}: {len(value):,} characters, more than the {max_length} allowed")
    found = unprintable_character(value)
    if found is not None:
        position, what = found
        raise ScenarioError(
            f"{key}: {printable(value, limit=60)} contains the unprintable character {what} at "
            f"position {position}; control, format and line-separator characters are not allowed"
        )
    return value


def _digits(value: int) -> int:
    """Decimal digits of ``value`` (within one), without converting it to a string."""
    return int(abs(value).bit_length() * math.log10(2)) + 1


def _is_number(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))


def as_number(value: Any, *, key: str, positive: bool = False, nonnegative: bool = False) -> float:
    """A finite real number (optionally ``> 0`` or ``>= 0``)."""
    if not _is_number(value):
        raise ScenarioError(f"{key}: expected a number, got {describe(value)}")
    try:
        out = float(value)
    except OverflowError:  # TOML integers have no size limit
        raise ScenarioError(
            f"{key}: expected a finite number, got a {_digits(value)}-digit integer, beyond the "
            "float range (about 1.8e308)"
        ) from None
    if not math.isfinite(out):
        raise ScenarioError(f"{key}: expected a finite number, got {value!r}")
    if positive and out <= 0:
        raise ScenarioError(f"{key}: must be > 0, got {value!r}")
    if nonnegative and out < 0:
        raise ScenarioError(f"{key}: must be >= 0, got {value!r}")
    return out


def as_vector(value: Any, *, key: str, length: int | None = None) -> Float1D:
    """A one-dimensional finite float vector (of ``length`` entries when given)."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (int, float)) and not isinstance(value, bool) and length == 1:
        value = [value]
    if not isinstance(value, (list, tuple)):
        raise ScenarioError(f"{key}: expected a list of numbers, got {describe(value)}")
    # Before the entries: a hostile list may be millions long.
    if length is not None and len(value) != length:
        raise ScenarioError(f"{key}: expected {length} entries, got {len(value)}")
    out = np.empty(len(value))
    for i, item in enumerate(value):
        out[i] = as_number(item, key=f"{key}[{i}]")
    if out.shape[0] == 0:
        raise ScenarioError(f"{key}: must not be empty")
    return out


def as_matrix(value: Any, *, key: str, shape: tuple[int, int] | None = None) -> Float2D:
    """A two-dimensional finite float matrix given as a list of rows."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, (list, tuple)) or not value:
        raise ScenarioError(f"{key}: expected a non-empty list of rows, got {describe(value)}")
    rows = [as_vector(row, key=f"{key}[{i}]") for i, row in enumerate(value)]
    widths = {r.shape[0] for r in rows}
    if len(widths) != 1:
        raise ScenarioError(f"{key}: rows have different lengths {[r.shape[0] for r in rows]}")
    out = np.vstack(rows)
    if shape is not None and out.shape != shape:
        raise ScenarioError(f"{key}: expected shape {shape}, got {out.shape}")
    return out


def as_positive_definite(
    value: Any, *, key: str, size: int, allow_diagonal: bool = True
) -> tuple[Float2D, str | None]:
    """A symmetric positive-definite matrix, from a full matrix or a list of diagonal entries.

    Matrices asymmetric only at rounding level (relative ``1e-12``) are symmetrised; the returned
    note says so. Returns ``(matrix, note)``.
    """
    if (
        allow_diagonal
        and isinstance(value, (list, tuple))
        and value
        and all(_is_number(v) for v in value)
    ):
        diag = as_vector(value, key=key, length=size)
        matrix = np.diag(diag)
    elif _is_number(value) and allow_diagonal:
        matrix = np.eye(size) * as_number(value, key=key)
    else:
        matrix = as_matrix(value, key=key, shape=(size, size))
    note = None
    asym = float(np.abs(matrix - matrix.T).max())
    scale = max(float(np.abs(matrix).max()), np.finfo(float).tiny)
    if asym > 1e-12 * scale:
        raise ScenarioError(f"{key}: must be symmetric; largest |M - M^T| entry is {asym:.3g}")
    if asym > 0:
        matrix = 0.5 * (matrix + matrix.T)
        note = f"{key} was symmetric only to {asym:.1e}; symmetrised as (M + M^T)/2"
    eig = np.linalg.eigvalsh(matrix)
    if eig[0] <= 0:
        raise ScenarioError(
            f"{key}: must be positive definite; its smallest eigenvalue is {eig[0]:.6g}"
        )
    return matrix, note


def required(table: str, value: Mapping[str, Any], key: str) -> Any:
    if key not in value:
        raise ScenarioError(f"{table}.{key}: required key is missing")
    return value[key]


def string(value: Any, *, key: str) -> str:
    if not isinstance(value, str):
        raise ScenarioError(f"{key}: expected a string, got {describe(value)}")
    return value


def expression_text(value: Any, *, key: str) -> str:
    """Expressions are strings; plain numbers are accepted and written as their repr."""
    if isinstance(value, bool):
        raise ScenarioError(f"{key}: expected an expression string, got {describe(value)}")
    if isinstance(value, (int, float)):
        return repr(as_number(value, key=key))
    return string(value, key=key)


def validate_pe_window(
    value: Any, *, key: str, simulation: SimulationSettings | None = None
) -> float | None:
    """``None`` (scan window lengths automatically) or a window length in seconds.

    The length is a finite number > 0; given the ``simulation`` settings, it must also lie
    between one recorded step (``dt * record_every``) and the horizon ``t_final``: a longer
    window holds no complete window, a shorter one at most one sample.
    """
    if value is None:
        return None
    window = as_number(value, key=key, positive=True)
    if simulation is not None:
        horizon = simulation.t_final
        step = min(simulation.dt * simulation.record_every, horizon)
        valid = f"give a window length in [{step:g}, {horizon:g}] s"
        if window > horizon:
            raise ScenarioError(
                f"{key}: {window:g} s is longer than the horizon simulation.t_final = "
                f"{horizon:g} s; {valid}"
            )
        if window < step:
            raise ScenarioError(
                f"{key}: {window:g} s is shorter than one recorded step (simulation.dt * "
                f"record_every = {step:g} s); {valid}"
            )
    return window
