"""A sweep's CSV, written as its chunks finish, and the journal that lets it resume.

The rows go, chunk after chunk in plan order, to ``FILE.partial`` beside the target (the file
``FILE`` leads to when it is a symbolic link); when the last chunk is written the partial file is
renamed over the target, so a failed or killed sweep leaves an earlier ``FILE`` intact. Beside
it, ``FILE.partial.json`` (the journal) records the sweep's identity (scenario digest, seed,
grid, draws, columns, package version) and how many rows and bytes of the partial file are
complete; it is rewritten atomically after the data are fsynced, at most every
:data:`JOURNAL_INTERVAL_S` and when the sweep stops, and removed with the rename. A resumed
sweep checks the identity, cuts the partial file back to the journal's length (a chunk written
after the last journal update is computed again) and continues from the next run.

A device, a named pipe or ``/dev/stdout`` is written in place as the rows come, with no partial
file and no journal: such a sweep cannot resume.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from typing import Any

from ..exceptions import ScenarioError
from ..io import (
    open_output_stream,
    publish_file,
    read_bounded,
    replaced_file,
    write_text_atomically,
)

__all__ = ["JOURNAL_INTERVAL_S", "Progress", "SweepOutput", "journal_path", "resumed"]

PARTIAL_SUFFIX = ".partial"
JOURNAL_SUFFIX = ".partial.json"
JOURNAL_FORMAT = "mrac-analysis sweep journal 1"
JOURNAL_INTERVAL_S = 1.0
"""Longest time between two journal updates while a sweep writes (the work a kill can lose)."""
_MAX_JOURNAL_BYTES = 1 << 20


@dataclass(frozen=True)
class Progress:
    """What a partial file holds: complete rows, their bytes (header included), their counts."""

    rows: int = 0
    size: int = 0
    ok: int = 0

    def add(self, rows: int, size: int, ok: int) -> Progress:
        return Progress(self.rows + rows, self.size + size, self.ok + ok)


def journal_path(out: str | os.PathLike[str]) -> tuple[str, str] | None:
    """``(partial file, journal)`` of a sweep writing to ``out``; None for a device or pipe."""
    target = replaced_file(out)
    return None if target is None else (target + PARTIAL_SUFFIX, target + JOURNAL_SUFFIX)


def resumed(out: str | os.PathLike[str], identity: dict[str, Any]) -> Progress:
    """What an earlier run of the same sweep left in ``out``'s partial file (nothing: start).

    Raises
    ------
    ScenarioError
        ``out`` is a device or pipe; the journal is unreadable, belongs to another sweep (naming
        a field that differs) or describes more than the partial file holds.
    """
    paths = journal_path(out)
    if paths is None:
        raise ScenarioError(
            f"{os.fspath(out)}: a device or pipe cannot resume a sweep; write it to a file"
        )
    partial, journal = paths
    if not os.path.lexists(journal):
        return Progress()
    try:
        record = json.loads(read_bounded(journal, _MAX_JOURNAL_BYTES))
        if record.get("format") != JOURNAL_FORMAT:
            raise ValueError("not a sweep journal")
        done = Progress(int(record["rows"]), int(record["bytes"]), int(record["ok"]))
        before = record["identity"]
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ScenarioError(
            f"{journal}: unreadable sweep journal ({exc}); remove it to start over"
        ) from None
    expected = _normal(identity)
    for key in [*expected, *(key for key in before if key not in expected)]:
        if before.get(key) != expected.get(key):
            raise ScenarioError(
                f"{partial}: another sweep's partial file ({key} was {_short(before.get(key))}, "
                f"now {_short(expected.get(key))}); give that sweep's arguments, or remove it "
                "to start over"
            )
    try:
        size = os.stat(partial).st_size
    except FileNotFoundError:
        return Progress()  # killed between the final rename and the journal's removal
    except OSError as exc:
        raise ScenarioError(f"{partial}: {exc.strerror or exc}") from None
    if size < done.size or done.rows > expected["runs"]:
        raise ScenarioError(
            f"{partial}: holds less than its journal {journal} records; remove both to start over"
        )
    return done


def _normal(identity: dict[str, Any]) -> dict[str, Any]:
    """``identity`` as it reads back from JSON (tuples become lists, odd values their repr)."""
    result: dict[str, Any] = json.loads(json.dumps(identity, default=repr))
    return result


def _short(value: Any) -> str:
    text = json.dumps(value)
    return text if len(text) <= 60 else text[:57] + "..."


class SweepOutput:
    """The CSV of a running sweep: ``append`` each chunk's rows, then ``finish`` or ``close``."""

    def __init__(
        self,
        out: str | os.PathLike[str],
        identity: dict[str, Any],
        header: bytes,
        done: Progress | None = None,
    ) -> None:
        self._out = out
        self._identity = _normal(identity)
        self._paths = journal_path(out)
        self._written = done or Progress()
        self._journalled = -1
        self._last = 0.0
        if self._paths is None:
            self._fd, self._close_fd = open_output_stream(out)
            self._write(header)
            self._written = Progress(0, len(header), 0)
            return
        partial, _ = self._paths
        self._close_fd = True
        try:
            if done is not None and done.size > 0:
                self._fd = os.open(partial, os.O_WRONLY | os.O_CLOEXEC)
                os.ftruncate(self._fd, done.size)
                os.lseek(self._fd, done.size, os.SEEK_SET)
            else:
                self._fd = os.open(
                    partial, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC, 0o666
                )
                self._write(header)
                self._written = Progress(0, len(header), 0)
        except OSError as exc:
            raise OSError(exc.errno, exc.strerror, partial) from None
        self._journal(force=True)

    @property
    def written(self) -> Progress:
        return self._written

    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            view = view[os.write(self._fd, view) :]

    def append(self, data: bytes, rows: int, ok: int) -> None:
        """Write the complete rows of one chunk (the next in plan order)."""
        self._write(data)
        self._written = self._written.add(rows, len(data), ok)
        self._journal()

    def _journal(self, *, force: bool = False) -> None:
        if self._paths is None or self._fd < 0 or self._journalled == self._written.rows:
            return
        now = time.monotonic()
        if not force and now - self._last < JOURNAL_INTERVAL_S:
            return
        os.fsync(self._fd)  # the rows the journal counts are on disk before it says so
        record = {
            "format": JOURNAL_FORMAT,
            "identity": self._identity,
            "rows": self._written.rows,
            "bytes": self._written.size,
            "ok": self._written.ok,
        }
        write_text_atomically(self._paths[1], json.dumps(record, indent=1) + "\n")
        self._journalled = self._written.rows
        self._last = now

    def finish(self) -> None:
        """The sweep is complete: the partial file becomes the target, the journal goes."""
        self._close()
        if self._paths is not None:
            partial, journal = self._paths
            publish_file(partial, self._out)
            os.unlink(journal)

    def close(self) -> None:
        """The sweep stopped early: what is written stays, recorded in the journal."""
        try:
            self._journal(force=True)
        finally:
            self._close()

    def _close(self) -> None:
        if self._fd >= 0 and self._close_fd:
            os.close(self._fd)
        self._fd = -1
