"""Compare two runs stored in the seed programs' CSV schema, column by column."""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .exceptions import ScenarioError
from .io import read_bounded

__all__ = ["CsvComparison", "compare_csv", "read_run_csv"]


MAX_LINE_CHARS = 1 << 20
"""Longest CSV line accepted (a run's line is a few hundred characters)."""
MAX_STREAM_BYTES = 64 << 20
"""Largest CSV accepted from a pipe or device, which is read whole (files stream)."""


def _lines(path: Path) -> Iterator[str]:
    """The file's lines, each at most :data:`MAX_LINE_CHARS` long (so that a file without line
    breaks, or a device such as /dev/zero, cannot exhaust memory)."""
    if path.is_file():
        with path.open(newline="", encoding="utf-8") as handle:
            while line := handle.readline(MAX_LINE_CHARS + 1):
                yield line
        return
    try:
        raw = read_bounded(path, MAX_STREAM_BYTES)
    except TimeoutError as exc:
        raise ScenarioError(
            f"{path}: not a regular file, and it sent no complete CSV ({exc.strerror}); "
            "is anything writing to it?"
        ) from None
    if len(raw) > MAX_STREAM_BYTES:
        raise ScenarioError(
            f"{path}: more than {MAX_STREAM_BYTES:,} bytes from a pipe or device; write the run "
            "to a file first"
        )
    yield from raw.decode("utf-8").splitlines(keepends=True)


def _checked(path: Path, lines: Iterable[str]) -> Iterator[str]:
    for number, line in enumerate(lines, start=1):
        if len(line) > MAX_LINE_CHARS:
            raise ScenarioError(
                f"{path}:{number}: line longer than {MAX_LINE_CHARS:,} characters; is it a CSV "
                "run file?"
            )
        yield line


def read_run_csv(path: str | Path) -> tuple[list[str], np.ndarray]:
    """Read a header and numeric rows; errors name the file, line and column."""
    path = Path(path)
    reader = csv.reader(_checked(path, _lines(path)))
    try:
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise ScenarioError(f"{path}: empty file, expected a CSV header") from None
        rows = []
        for row in reader:
            line = reader.line_num
            if not row:
                continue
            if len(row) != len(header):
                raise ScenarioError(f"{path}:{line}: {len(row)} fields, header has {len(header)}")
            try:
                rows.append([float(v) for v in row])
            except ValueError:
                bad = next(v for v in row if not _is_float(v))
                raise ScenarioError(f"{path}:{line}: not a number: {bad!r}") from None
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such file") from None
    except UnicodeDecodeError:
        raise ScenarioError(f"{path}: not UTF-8 text") from None
    except IsADirectoryError:
        raise ScenarioError(f"{path}: is a directory, not a CSV file") from None
    except PermissionError:
        raise ScenarioError(f"{path}: permission denied") from None
    except csv.Error as exc:
        raise ScenarioError(f"{path}:{reader.line_num}: not a CSV run file: {exc}") from None
    if not rows:
        raise ScenarioError(f"{path}: no data rows")
    return header, np.array(rows, dtype=float)


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


@dataclass(frozen=True)
class CsvComparison:
    """Per-column maximum absolute difference of two runs."""

    columns: tuple[str, ...]
    max_abs_difference: tuple[float, ...]
    atol: float
    rows: int

    @property
    def within_tolerance(self) -> bool:
        """True when every column differs by at most ``atol`` (NaN counts as a failure)."""
        return all(d <= self.atol for d in self.max_abs_difference)

    @property
    def worst(self) -> tuple[str, float]:
        """The column with the largest difference."""
        index = int(
            np.nanargmax(
                np.where(np.isnan(self.max_abs_difference), np.inf, self.max_abs_difference)
            )
        )
        return self.columns[index], self.max_abs_difference[index]

    def __str__(self) -> str:
        width = max(len(c) for c in self.columns)
        lines = [f"{'column':<{width}}  max |a - b|"]
        for c, d in zip(self.columns, self.max_abs_difference, strict=True):
            flag = "" if d <= self.atol else "   over tolerance"
            lines.append(f"{c:<{width}}  {d:.3e}{flag}")
        verdict = "within" if self.within_tolerance else "NOT within"
        lines.append(f"{self.rows} rows, {verdict} atol = {self.atol:g}")
        return "\n".join(lines)


def compare_csv(a: str | Path, b: str | Path, *, atol: float = 1e-9) -> CsvComparison:
    """Compare two CSV runs with the same header and number of rows."""
    if not (isinstance(atol, (int, float)) and math.isfinite(atol) and atol >= 0):
        raise ScenarioError(f"--atol: expected a finite number >= 0, got {atol!r}")
    header_a, data_a = read_run_csv(a)
    header_b, data_b = read_run_csv(b)
    if header_a != header_b:
        raise ScenarioError(f"{b}: columns {header_b} differ from {a}: {header_a}")
    if data_a.shape != data_b.shape:
        raise ScenarioError(f"{b}: {data_b.shape[0]} rows but {a} has {data_a.shape[0]}")
    diff = np.abs(data_a - data_b).max(axis=0)
    return CsvComparison(
        columns=tuple(header_a),
        max_abs_difference=tuple(float(d) for d in diff),
        atol=float(atol),
        rows=int(data_a.shape[0]),
    )
