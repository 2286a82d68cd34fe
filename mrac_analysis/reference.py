"""Reference model ``xm_dot = Am xm + bm r`` and the ideal matching gains (lesson section 3)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import sympy

from ._typing import ArrayLike, Float1D, Float2D
from .exceptions import MatchingError, ReferenceModelError
from .validation import as_matrix, as_vector

if TYPE_CHECKING:
    import control

    from .command_table import CommandTable

__all__ = ["IdealGains", "ReferenceModel", "ideal_gains"]

# Relative tolerance of the matching equations: exact data (the lesson) satisfies them to rounding.
_MATCH_RTOL = 1e-10


@dataclass(frozen=True, eq=False)
class ReferenceModel:
    """A stable reference model ``xm_dot = Am xm + bm r`` with a symbolic command ``r(t)``.

    Parameters
    ----------
    Am : array_like, shape (n, n)
        Hurwitz state matrix.
    bm : array_like, shape (n,)
        Command input vector.
    command : sympy.Expr
        ``r(t)``, an expression in the time symbol ``t`` only (for a tabulated command, the
        placeholder ``table(t)``).
    initial_state : array_like, shape (n,), optional
        ``xm(0)``, zeros by default.
    table : CommandTable, optional
        The tabulated command (``[command] t``, ``r`` lists or a table file), which the kernel
        evaluates instead of ``command``; None for a formula.
    """

    Am: Float2D
    bm: Float1D | Float2D
    command: sympy.Expr | sympy.ImmutableMatrix
    initial_state: Float1D
    table: CommandTable | None = None

    @classmethod
    def create(
        cls,
        Am: ArrayLike,
        bm: ArrayLike,
        command: sympy.Expr,
        *,
        initial_state: ArrayLike | None = None,
        key: str = "reference_model",
        n_states: int | None = None,
        table: CommandTable | None = None,
        n_inputs: int = 1,
    ) -> ReferenceModel:
        """Validate and build; raises :class:`ReferenceModelError` for a non-Hurwitz ``Am``.

        ``n_states``, when given, is the plant's order, which ``Am`` must match; ``table`` is a
        tabulated command (then ``command`` is its placeholder). With ``n_inputs > 1``, ``bm``
        is the ``n x m`` matrix ``Bm`` and ``command`` the column of the ``m`` commands.
        """
        A = as_matrix(Am, key=f"{key}.A")
        n = A.shape[0]
        if A.shape != (n, n):
            raise ReferenceModelError(f"{key}.A: must be square, got shape {A.shape}")
        if n_states is not None and n != n_states:
            raise ReferenceModelError(f"{key}.A: is {n}x{n} but the plant has {n_states} states")
        if n_inputs > 1:
            b = as_matrix(bm, key=f"{key}.B")
            if b.shape != (n, n_inputs):
                raise ReferenceModelError(
                    f"{key}.B: must be {n} x {n_inputs} (one column per input), got shape {b.shape}"
                )
        else:
            b = as_vector(_one_column(bm, key=f"{key}.B"), key=f"{key}.B", length=n)
        x0 = (
            np.zeros(n)
            if initial_state is None
            else as_vector(initial_state, key=f"{key}.initial_state", length=n)
        )
        eigenvalues = np.linalg.eigvals(A)
        if not np.all(eigenvalues.real < 0):
            listed = ", ".join(f"{complex(v):.6g}" for v in eigenvalues)
            raise ReferenceModelError(
                f"{key}.A: the reference model must be Hurwitz (all eigenvalues with negative real "
                f"part); its eigenvalues are {listed}"
            )
        return cls(Am=A, bm=b, command=command, initial_state=x0, table=table)

    @property
    def n_states(self) -> int:
        """Order ``n`` of the reference model."""
        return int(self.Am.shape[0])

    @property
    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of ``Am``."""
        return np.linalg.eigvals(self.Am)

    def state_space(self) -> control.StateSpace:
        """The model as a ``control.StateSpace`` with the full state as output."""
        import control  # lazy: costs about a second

        n = self.n_states
        B = self.bm.reshape(n, -1)
        return control.ss(self.Am, B, np.eye(n), np.zeros((n, B.shape[1])))

    @classmethod
    def from_state_space(cls, system: Any, command: sympy.Expr, **kwargs: Any) -> ReferenceModel:
        """Build from a ``control.StateSpace`` (its ``A`` and single-input ``B``)."""
        B = np.asarray(system.B, dtype=float)
        if B.ndim != 2 or B.shape[1] != 1:
            raise ReferenceModelError(
                f"reference_model: expected one input, got B of shape {B.shape}"
            )
        return cls.create(np.asarray(system.A, dtype=float), B[:, 0], command, **kwargs)


def _one_column(value: Any, *, key: str) -> Any:
    """``B`` given as an ``n x 1`` matrix (``[[0], [4]]``) as its column; a vector unchanged."""
    if isinstance(value, np.ndarray) and value.ndim == 2 and value.shape[1] == 1:
        return value[:, 0]
    if (
        isinstance(value, (list, tuple))
        and value
        and all(isinstance(row, (list, tuple)) for row in value)
    ):
        widths = {len(row) for row in value}
        if widths != {1}:
            raise ReferenceModelError(
                f"{key}: an n x m matrix must have one column per input; this plant has one "
                f"input, got rows of {sorted(widths)} entries"
            )
        return [row[0] for row in value]
    return value


@dataclass(frozen=True)
class IdealGains:
    """Ideal gains solving ``A + b kx^T = Am`` and ``b kr = bm`` (lesson section 3); with
    several inputs ``Kx*`` (``n x m``) and ``Kr*`` (``m x m``) of ``A + B Lambda Kx^T = Am``,
    ``B Lambda Kr^T = Bm``."""

    kx: Float1D | Float2D
    kr: float | Float2D


def ideal_gains(A: Float2D, b: Float1D, model: ReferenceModel) -> IdealGains:
    """Solve the matching equations in the least-squares sense and check they hold exactly.

    Raises
    ------
    MatchingError
        Naming the rows of ``A + b kx^T = Am`` or ``b kr = bm`` that cannot hold.
    """
    bb = float(b @ b)
    kx = (b @ (model.Am - A)) / bb
    kr = float(b @ model.bm) / bb
    scale = max(1.0, float(np.abs(model.Am).max()), float(np.abs(A).max()))
    residual_x = A + np.outer(b, kx) - model.Am
    bad_x = [i for i in range(A.shape[0]) if np.abs(residual_x[i]).max() > _MATCH_RTOL * scale]
    if bad_x:
        rows = ", ".join(
            f"row {i}: A+b kx^T gives {(A + np.outer(b, kx))[i].tolist()} but Am has "
            f"{model.Am[i].tolist()}"
            for i in bad_x
        )
        raise MatchingError(
            "reference_model.A: no kx solves A + b kx^T = Am (the reference model must differ from "
            f"the plant only in the rows the input reaches); {rows}"
        )
    residual_r = b * kr - model.bm
    bscale = max(1.0, float(np.abs(model.bm).max()))
    bad_r = [i for i in range(b.shape[0]) if abs(residual_r[i]) > _MATCH_RTOL * bscale]
    if bad_r:
        rows = ", ".join(f"row {i}: b kr = {b[i] * kr:.6g}, bm = {model.bm[i]:.6g}" for i in bad_r)
        raise MatchingError(f"reference_model.B: no kr solves b kr = bm; {rows}")
    return IdealGains(kx=kx, kr=kr)
