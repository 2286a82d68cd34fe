"""File input and output that cannot hurt: bounded reads, atomic writes.

Writes go to a temporary file that is renamed over the target, so a failed or interrupted
write never leaves a half-written file. Reads are bounded in size, and in time for anything
that is not a regular file (a named pipe nobody writes to would otherwise block forever).
"""

from __future__ import annotations

import contextlib
import os
import select
import stat
import tempfile
import time
from pathlib import Path

__all__ = ["read_bounded", "text_or_file", "write_bytes_atomically", "write_text_atomically"]

STREAM_WAIT_S = 10.0
"""How long :func:`read_bounded` waits for a pipe, terminal or device to deliver its text."""


def read_bounded(path: str | os.PathLike[str], limit: int, *, wait: float | None = None) -> bytes:
    """Up to ``limit + 1`` bytes of ``path`` (so that the caller can tell "too large").

    A regular file is read directly. Anything else (a named pipe, ``/dev/fd/N`` from a shell's
    process substitution, a terminal, a device) is read without blocking, through ``select``,
    until end of file, ``limit + 1`` bytes, or ``wait`` seconds (default
    :data:`STREAM_WAIT_S`), whichever comes first.

    Raises
    ------
    FileNotFoundError, IsADirectoryError, PermissionError, OSError
        As ``open`` would, with ``filename`` set.
    TimeoutError
        A stream did not reach end of file within ``wait`` seconds (``filename`` set; nothing
        was writing to the pipe, or the writer never closed it).
    """
    info = os.stat(path)
    if stat.S_ISDIR(info.st_mode):
        raise IsADirectoryError(21, "Is a directory", os.fspath(path))
    if stat.S_ISREG(info.st_mode) or os.name == "nt":
        with open(path, "rb") as handle:
            return handle.read(limit + 1)
    timeout = STREAM_WAIT_S if wait is None else wait
    deadline = time.monotonic() + timeout
    chunks: list[bytes] = []
    size = 0
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    try:
        while size <= limit:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError(110, f"no end of file within {timeout:g} s", os.fspath(path))
            ready, _, _ = select.select([fd], [], [], remaining)
            if not ready:
                continue
            try:
                chunk = os.read(fd, limit + 1 - size)
            except BlockingIOError:
                continue
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    finally:
        os.close(fd)
    return b"".join(chunks)


def _default_mode() -> int:
    """Permissions a plain ``open()`` would give a new file (0o666 less the umask)."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def write_bytes_atomically(path: Path, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path``, fsync, then rename over ``path``.

    The file gets the permissions of a plain ``open()`` (``mkstemp``'s 0600 is for secrets).
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        if exc.errno is None:
            raise
        # Name the file asked for, not the temporary one (a read-only or missing directory).
        raise OSError(exc.errno, exc.strerror, str(path)) from exc
    try:
        os.fchmod(fd, _default_mode())
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and exc.errno is not None:
            # A full disk raises without any file name; say which output failed.
            raise OSError(exc.errno, exc.strerror, str(path)) from exc
        raise


def write_text_atomically(path: Path, text: str) -> None:
    """UTF-8 text version of :func:`write_bytes_atomically`."""
    write_bytes_atomically(path, text.encode("utf-8"))


def text_or_file(text: str, path: str | Path | None) -> str | None:
    """Return ``text`` when ``path`` is None, else write it atomically and return None.

    The convention of every ``to_csv(path=None)`` in the library.
    """
    if path is None:
        return text
    write_text_atomically(Path(path), text)
    return None
