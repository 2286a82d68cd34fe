"""What every certificate shares: a re-checked verdict, a margin and a readable summary."""

from __future__ import annotations

import math
from abc import ABC
from dataclasses import dataclass, fields
from fractions import Fraction
from typing import Any

import numpy as np

__all__ = ["Certificate", "to_jsonable"]


def to_jsonable(value: Any) -> Any:
    """Convert numpy arrays, scalars, fractions and nested containers to JSON-ready values.

    Non-finite floats become ``None`` (JSON has no NaN); fractions become strings ``"29/24"``.
    """
    if isinstance(value, np.ndarray):
        return [to_jsonable(v) for v in value.tolist()]
    if isinstance(value, (np.floating, float)):
        f = float(value)
        return f if math.isfinite(f) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.bool_,)):
        return bool(value)
    if isinstance(value, Fraction):
        return str(value)
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    return value


@dataclass(frozen=True, kw_only=True)
class Certificate(ABC):
    """Base of every certificate.

    A certificate is never a bare boolean: it says what was checked, by whom (``method``), with what
    margin, and whether an independent re-check in numpy confirmed it (``verified``).

    Attributes
    ----------
    verified : bool
        True only when the claim was confirmed by an independent numerical check with a margin
        above numerical resolution.
    checked : str
        The claim, in words (for instance ``"Am^T P + P Am + Q = 0 with P > 0"``).
    margin : float
        How far inside the claim the evidence is (its meaning is stated by each certificate).
    method : str
        How the evidence was produced (``"cvxpy/CLARABEL"``, ...).
    notes : tuple of str
        Anything the reader should know (symmetrised inputs, inaccurate solves, conditioning).
    """

    verified: bool
    checked: str
    margin: float
    method: str
    notes: tuple[str, ...] = ()

    @property
    def title(self) -> str:
        """Short human name of the certificate, in one style for all: the class name with
        ``Certificate`` as a word (``LMICertificate`` -> ``LMI certificate``); override for
        another."""
        name = type(self).__name__
        stem = name.removesuffix("Certificate")
        return f"{stem} certificate" if stem and stem != name else name

    def details(self) -> dict[str, Any]:
        """Certificate-specific fields, JSON-ready after :func:`to_jsonable`: the subclass's own
        dataclass fields, in their order (override to convert or add one)."""
        shared = {field.name for field in fields(Certificate)}
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name not in shared}

    def to_dict(self) -> dict[str, Any]:
        """All fields as a JSON-ready dictionary."""
        base: dict[str, Any] = {
            "verified": self.verified,
            "checked": self.checked,
            "margin": self.margin,
            "method": self.method,
            "notes": list(self.notes),
        }
        base.update(self.details())
        return to_jsonable(base)

    def __str__(self) -> str:
        verdict = "VERIFIED" if self.verified else "NOT VERIFIED"
        lines = [
            f"{self.title}: {verdict}",
            f"  checked: {self.checked}",
            f"  method:  {self.method}",
            f"  margin:  {self.margin:.6g}",
        ]
        lines += [f"  note:    {n}" for n in self.notes]
        return "\n".join(lines)

    def _repr_markdown_(self) -> str:
        """How a notebook shows a certificate: its verdict as a heading line, then the rows of
        its text (:meth:`__str__`) as they print."""
        heading, *rows = str(self).splitlines()
        body = "\n".join(row.removeprefix("  ") for row in rows)
        return f"**{heading}**\n\n```text\n{body}\n```"
