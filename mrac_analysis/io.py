"""File input and output that cannot hurt: bounded reads, writes that never corrupt a target.

Every file the library writes goes through :func:`write_bytes_atomically` (a CSV, the kernel
cache, the report's files), which decides by what the target is:

* a new path or a regular file is replaced atomically: the data goes to a short-named
  temporary file in the same directory (``.tmp-XXXXXXXX``), is fsynced, and is renamed over the
  target, so an interrupted or failed write leaves the previous file (or nothing) and the
  replaced file keeps its permission bits (and owner and group where the process may set them);
* a symbolic link stays a link: the file it resolves to is written (atomically, as above),
  created if the link dangles, the way ``open()`` would;
* a device, a named pipe, a socket or a descriptor of this process (``/dev/stdout``,
  ``/dev/fd/N``) is written through in place, never replaced.

Reads are bounded in size, and in time for anything that is not a regular file (a named pipe
nobody writes to would otherwise block forever).
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import select
import stat
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from .exceptions import ScenarioError
from .validation import unprintable_character

__all__ = [
    "check_output_file",
    "directory_for_name",
    "open_output_stream",
    "publish_file",
    "read_bounded",
    "replaced_file",
    "text_or_file",
    "write_bytes_atomically",
    "write_text_atomically",
]

STREAM_WAIT_S = 10.0
"""How long :func:`read_bounded` waits for a pipe, terminal or device to deliver its text, and
:func:`write_bytes_atomically` for a reader to open a named pipe it writes to."""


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


TEMPORARY_PREFIX = ".tmp-"
"""Start of the temporary name beside a file being replaced (8 random characters follow), short
so that a target whose name is near the filesystem's limit (255 bytes) can still be written."""

_MAX_LINKS = 40  # as Linux's own limit on symbolic links followed in one lookup
_DESCRIPTOR_DIRECTORY = re.compile(r"/proc/(\d+)(?:/task/\d+)?/fd")


def _default_mode() -> int:
    """Permissions a plain ``open()`` would give a new file (0o666 less the umask)."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


@dataclass(frozen=True)
class _Target:
    """What a write to a path reaches once its symbolic links are followed."""

    path: str
    """The file to write: the path itself, or where its chain of links ends."""
    kind: str
    """``new``, ``regular``, ``stream`` (written through) or ``descriptor`` (ours, by number)."""
    info: os.stat_result | None = None
    descriptor: int = -1


def _descriptor_link(path: str) -> tuple[bool, int] | None:
    """``(ours, N)`` when ``path`` is ``/proc/PID/fd/N`` (also reached as ``/dev/fd/N`` or
    ``/proc/self/fd/N``): a magic link to an open descriptor, not a path to rename over."""
    name = os.path.basename(path)
    if not name.isdigit():
        return None
    match = _DESCRIPTOR_DIRECTORY.fullmatch(os.path.realpath(os.path.dirname(path) or "."))
    if match is None:
        return None
    return int(match.group(1)) == os.getpid(), int(name)


def _resolve(path: str) -> _Target:
    """Follow ``path``'s chain of symbolic links (only the last component's: the directories
    on the way are the kernel's business) to the file a write must reach."""
    current = path
    for _ in range(_MAX_LINKS):
        try:
            info = os.lstat(current)
        except FileNotFoundError:
            return _Target(current, "new")
        if not stat.S_ISLNK(info.st_mode):
            break
        descriptor = _descriptor_link(current)
        if descriptor is not None:
            ours, number = descriptor
            return _Target(current, "descriptor", descriptor=number) if ours else _stream(current)
        current = os.path.join(os.path.dirname(current), os.readlink(current))
    else:
        raise OSError(errno.ELOOP, os.strerror(errno.ELOOP), path)
    if stat.S_ISDIR(info.st_mode):
        raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), path)
    if stat.S_ISREG(info.st_mode):
        return _Target(current, "regular", info)
    return _Target(current, "stream", info)


def _stream(path: str) -> _Target:
    info = os.stat(path)
    if stat.S_ISDIR(info.st_mode):
        raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), path)
    return _Target(path, "stream", info)


def _named(exc: OSError, path: str, target: str) -> OSError:
    """``exc`` naming the path the caller gave (a full disk names no file at all; a temporary
    or resolved name means nothing to the user), and the link's target when there is one."""
    reason = exc.strerror or str(exc)
    if target != path and os.path.abspath(target) != os.path.abspath(path):
        reason = f"{reason} (writing {target}, where the link leads)"
    return OSError(exc.errno, reason, path)


def _check_path(path: str) -> None:
    if "\0" in path:
        raise ValueError(f"{path!r}: a path cannot contain a NUL character")


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        written = os.write(fd, view)
        view = view[written:]


def _flush_standard_streams(descriptor: int) -> None:
    """What Python holds in its own buffers for stdout or stderr comes first."""
    if descriptor in (1, 2):
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(AttributeError, OSError, ValueError):
                stream.flush()


def _write_through(target: _Target, data: bytes) -> None:
    if target.kind == "descriptor":
        _flush_standard_streams(target.descriptor)
        _write_all(target.descriptor, data)
        return
    fd = _open_for_writing(target)
    try:
        _write_all(fd, data)
    finally:
        os.close(fd)


def _open_for_writing(target: _Target) -> int:
    """Open a device or named pipe to write in place; a pipe nobody has open for reading is
    waited for (up to :data:`STREAM_WAIT_S`), not forever as shell redirection would."""
    flags = os.O_WRONLY | os.O_NOCTTY | getattr(os, "O_CLOEXEC", 0)
    if target.info is None or not stat.S_ISFIFO(target.info.st_mode):
        return os.open(target.path, flags)
    deadline = time.monotonic() + STREAM_WAIT_S
    while True:
        try:
            fd = os.open(target.path, flags | os.O_NONBLOCK)
        except OSError as exc:
            if exc.errno != errno.ENXIO:  # ENXIO: no reader yet
                raise
            if time.monotonic() >= deadline:
                raise TimeoutError(
                    errno.ETIMEDOUT,
                    f"a named pipe that nothing opened for reading within {STREAM_WAIT_S:g} s",
                    target.path,
                ) from None
            time.sleep(0.05)
            continue
        os.set_blocking(fd, True)
        return fd


def _fsync_directory(directory: str) -> None:
    """Make a rename in ``directory`` durable (where directories can be opened and synced)."""
    with contextlib.suppress(OSError):
        fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _adopt_mode(fd: int, info: os.stat_result | None) -> None:
    """The permission bits (owner, group where allowed) of the replaced file, or ``open()``'s."""
    if info is None:
        mode = _default_mode()
    else:
        mode = stat.S_IMODE(info.st_mode) & 0o777
        owner = (info.st_uid, info.st_gid)
        if hasattr(os, "fchown") and owner != (os.getuid(), os.getgid()):
            with contextlib.suppress(OSError):  # only root may give a file away
                os.fchown(fd, *owner)
    os.fchmod(fd, mode)


def _replace(target: _Target, data: bytes) -> None:
    directory = os.path.dirname(target.path) or "."
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=TEMPORARY_PREFIX, suffix="")
    try:
        _adopt_mode(fd, target.info)
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, target.path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    _fsync_directory(directory)


def write_bytes_atomically(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` without ever leaving it half-written or changing its kind.

    A new path or a regular file is replaced atomically (temporary file in the same directory,
    fsync, rename), keeping the replaced file's permission bits; a new file gets those of a
    plain ``open()`` (``mkstemp``'s 0600 is for secrets). A symbolic link is followed and its
    target written the same way (created if the link dangles). A device, FIFO, socket or
    ``/dev/stdout`` is written through in place.

    Raises
    ------
    OSError
        ``filename`` is ``path`` as given, whatever failed (a full disk, a read-only or missing
        directory, the temporary file); ``IsADirectoryError`` for a directory.
    ValueError
        ``path`` contains a NUL character.
    """
    text = os.fspath(path)
    _check_path(text)
    target = _Target(text, "new")
    try:
        target = _resolve(text)
        if target.kind in ("new", "regular"):
            _replace(target, data)
        else:
            _write_through(target, data)
    except OSError as exc:
        if exc.errno is None:
            raise
        raise _named(exc, text, target.path) from exc


def replaced_file(path: str | os.PathLike[str]) -> str | None:
    """The file a write to ``path`` replaces by renaming (``path``, or where its links lead),
    or None when ``path`` is written in place (device, named pipe, socket, ``/dev/stdout``):
    :func:`write_bytes_atomically`'s rules for a streaming writer; its ``OSError`` likewise."""
    text = os.fspath(path)
    _check_path(text)
    try:
        target = _resolve(text)
    except OSError as exc:  # a lookup's error always has its errno
        raise _named(exc, text, text) from exc
    return target.path if target.kind in ("new", "regular") else None


def open_output_stream(path: str | os.PathLike[str]) -> tuple[int, bool]:
    """Open what :func:`replaced_file` says is written in place: ``(descriptor, close_it)``,
    ``close_it`` False for this process's own descriptor (``/dev/stdout``, ``/dev/fd/N``)."""
    text = os.fspath(path)
    target = _Target(text, "new")
    try:
        target = _resolve(text)
        if target.kind == "descriptor":
            _flush_standard_streams(target.descriptor)
            return target.descriptor, False
        return _open_for_writing(target), True
    except OSError as exc:
        if exc.errno is None:
            raise
        raise _named(exc, text, target.path) from exc


def publish_file(written: str | os.PathLike[str], path: str | os.PathLike[str]) -> None:
    """Rename the finished ``written`` (beside the file ``path`` leads to) over it as
    :func:`write_bytes_atomically` replaces: permission bits kept, fsync, rename, fsync."""
    text = os.fspath(path)
    target = _Target(text, "new")
    try:
        target = _resolve(text)
        fd = os.open(written, os.O_RDONLY)
        try:
            _adopt_mode(fd, target.info)
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(written, target.path)
    except OSError as exc:
        if exc.errno is None:
            raise
        raise _named(exc, text, target.path) from exc
    _fsync_directory(os.path.dirname(target.path) or ".")


def write_text_atomically(path: str | os.PathLike[str], text: str) -> None:
    """UTF-8 text version of :func:`write_bytes_atomically`."""
    write_bytes_atomically(path, text.encode("utf-8"))


def check_output_file(path: str | os.PathLike[str]) -> None:
    """Fail early, before a long run, when ``path`` cannot take an output file.

    Follows ``path`` as :func:`write_bytes_atomically` will and, where that will rename, creates
    and removes a temporary file in the target's directory: a read-only filesystem, a missing
    directory or a refused permission is reported now, naming ``path``.

    Raises
    ------
    ScenarioError
        ``path`` is a directory, its directory does not exist, or it contains a NUL character.
    OSError
        The directory cannot be written (``filename`` is ``path``).
    """
    text = os.fspath(path)
    if "\0" in text:
        raise ScenarioError(f"{text!r}: an output path cannot contain a NUL character")
    try:
        target = _resolve(text)
    except IsADirectoryError:
        raise ScenarioError(f"{text}: is a directory; give a file name") from None
    except OSError as exc:
        raise _named(exc, text, text) from exc
    if target.kind not in ("new", "regular"):
        return
    directory = os.path.dirname(target.path) or "."
    if not os.path.isdir(directory):
        where = directory if target.path == text else f"{directory} (where the link leads)"
        raise ScenarioError(f"{text}: output directory {where} does not exist")
    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=TEMPORARY_PREFIX, suffix="")
    except OSError as exc:
        raise _named(exc, text, target.path) from exc
    os.close(fd)
    os.unlink(tmp)


_UNSAFE_LABEL = re.compile(r"[/\\]")
NAME_MAX_BYTES = 255
"""The longest file name (in UTF-8 bytes) most filesystems accept."""


def directory_for_name(name: str, root: str | os.PathLike[str] = "reports") -> Path:
    """``root/name``: the directory a scenario's name selects (``report`` without ``--out``).

    A name is a label, never a path: it must be one plain directory name, so that whatever name
    reaches here (from a file, or a Design built in Python) the result is a child of ``root``.

    Raises
    ------
    ScenarioError
        ``name`` is empty, starts with ``.`` (``.``, ``..``, hidden), contains ``/`` or ``\\``,
        a control or other non-printable character (NUL, newline, ...), or is longer than 255
        UTF-8 bytes.
    """
    problem = None
    if not isinstance(name, str) or not name:
        problem = "it is empty"
    elif _UNSAFE_LABEL.search(name):
        problem = "it contains a path separator"
    elif (found := unprintable_character(name)) is not None:
        # The same rule as every label when a scenario loads (validation.as_text).
        problem = f"it contains the unprintable character {found[1]} at position {found[0]}"
    elif name.startswith("."):
        problem = "it starts with '.'"
    elif len(name.encode("utf-8", "surrogatepass")) > NAME_MAX_BYTES:
        problem = f"it is longer than {NAME_MAX_BYTES} bytes"
    if problem is not None:
        raise ScenarioError(
            f"name: {name!r} cannot be used as the directory {Path(root)}/<name>: {problem}; "
            "a name is a label, not a path (use letters, digits, spaces, '-', '_', not starting "
            "with '.'), or give the output directory (--out DIR)"
        )
    return Path(root) / name


def text_or_file(text: str, path: str | Path | None) -> str | None:
    """Return ``text`` when ``path`` is None, else write it atomically and return None.

    The convention of every ``to_csv(path=None)`` in the library.
    """
    if path is None:
        return text
    write_text_atomically(path, text)
    return None
