"""The report directory: its layout of links into version directories, its lock, and the one
rename that installs a new report.

Output layout (``OUT`` is ``out_dir``)::

    OUT/report.pdf         -> .current/report.pdf      (and trajectory.csv, summary.csv,
    OUT/.current           -> .v-1a2b3c4d               certificates.json likewise)
    OUT/.v-1a2b3c4d/       the four files of one complete run

A run writes a new ``OUT/.v-*`` directory (inside OUT, so the final rename never crosses a
filesystem, and OUT may be a mount point) and switches to it by renaming one new ``.current``
link over the old one: the whole report changes in one atomic step, and an interrupted or failed
run, or one killed at any moment, leaves the previous report. Versions no link points to are
removed once the switch is made, and by the next run after a kill. The directory itself is
locked (``flock`` on its descriptor; no lock file), which serialises concurrent runs into it.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import os
import re
import secrets
import shutil
import stat
from collections.abc import Iterator
from pathlib import Path

from ..exceptions import ScenarioError

__all__ = [
    "CURRENT_NAME",
    "REPORT_FILES",
    "VERSION_PATTERN",
    "check_directory",
    "current_version",
    "locked",
    "new_version",
    "remove_if_empty",
    "remove_stale",
    "report_contents",
    "switch",
    "users_error",
]

REPORT_FILES: tuple[str, ...] = (
    "report.pdf",
    "trajectory.csv",
    "summary.csv",
    "certificates.json",
)
"""The files a report writes into its directory."""

LOCK_NAME = ".lock"
"""The lock file of older versions (now the directory itself is locked); removed when found."""
CURRENT_NAME = ".current"
"""``OUT/.current``: link to the version directory holding the installed report."""
VERSION_PREFIX = ".v-"
LINK_PREFIX = ".link-"
VERSION_PATTERN = re.compile(r"\.v-[0-9a-f]{8}")
"""Names of version directories."""
LINK_PATTERN = re.compile(r"\.link-[0-9a-f]{8}")


@contextlib.contextmanager
def locked(out_dir: Path) -> Iterator[None]:
    """Hold an exclusive ``flock`` on the directory ``out_dir`` itself (created if needed).

    Locking the directory's own descriptor leaves no lock file behind and opens nothing inside
    the directory, so nothing planted there (a ``.lock`` symlink) can be followed.
    """
    while True:
        try:
            out_dir.mkdir(parents=True, exist_ok=True)
            fd = os.open(out_dir, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
        except OSError as exc:
            raise _named(exc, out_dir) from exc
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            # Another run may have removed the directory while we waited: lock the live one.
            try:
                live = os.stat(out_dir)
                mine = os.fstat(fd)
                same = (live.st_dev, live.st_ino) == (mine.st_dev, mine.st_ino)
            except FileNotFoundError:
                same = False
        except BaseException:
            os.close(fd)
            raise
        if same:
            break
        os.close(fd)
    try:
        yield
    finally:
        os.close(fd)


def _named(exc: OSError, path: Path) -> OSError:
    """``exc`` naming the directory the user gave, not a temporary or parent path."""
    if exc.errno is None:
        return exc
    return OSError(exc.errno, exc.strerror, str(path))


def users_error(exc: OSError, out_dir: Path) -> OSError:
    """``exc`` naming what the user knows: ``OUT/report.pdf`` for a file staged as
    ``OUT/.v-*/report.pdf`` (or its temporary), ``OUT`` for the layout's own links, a full
    disk that named no file at all; anything else (a scenario file read) is left as it is."""
    if exc.errno is None:
        return exc
    if exc.filename is None:
        return OSError(exc.errno, exc.strerror, str(out_dir))
    path = Path(os.fsdecode(exc.filename))
    if path.parent == out_dir and path.name.startswith("."):
        return OSError(exc.errno, exc.strerror, str(out_dir))
    if path.parent.parent == out_dir and VERSION_PATTERN.fullmatch(path.parent.name):
        name = path.name if path.name in REPORT_FILES else None
        return OSError(exc.errno, exc.strerror, str(out_dir / name) if name else str(out_dir))
    return exc


def check_directory(out_dir: Path) -> None:
    """Refuse, before anything runs, an output that cannot hold the report."""
    if "\0" in str(out_dir):
        raise ScenarioError(f"{str(out_dir)!r}: an output directory cannot contain a NUL character")
    if out_dir.exists() and not out_dir.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, "exists and is not a directory", str(out_dir))
    for parent in out_dir.parents:
        if parent.exists():
            if not parent.is_dir():
                raise NotADirectoryError(
                    errno.ENOTDIR, f"{parent} is not a directory", str(out_dir)
                )
            break
    if not out_dir.is_dir():
        return
    for name in REPORT_FILES:
        if (out_dir / name).is_dir() and not (out_dir / name).is_symlink():
            raise IsADirectoryError(errno.EISDIR, "is a directory", str(out_dir / name))
    current = out_dir / CURRENT_NAME
    if current.exists() and not current.is_symlink():
        raise FileExistsError(
            errno.EEXIST,
            "exists and is not the report's link to its current version; move it away",
            str(current),
        )


# Layout: OUT/report.pdf -> .current/report.pdf (and so on), OUT/.current -> .v-XXXXXXXX, the
# directory holding the four files of one complete run. A new report is written into a new
# .v-* directory and switched to by renaming one new .current link over the old one.


def _random_name(prefix: str) -> str:
    return f"{prefix}{secrets.token_hex(4)}"


def current_version(out_dir: Path) -> str | None:
    """The ``.v-*`` directory ``OUT/.current`` points to, if it is one of ours."""
    try:
        target = os.readlink(out_dir / CURRENT_NAME)
    except OSError:
        return None
    return target if VERSION_PATTERN.fullmatch(target) else None


def new_version(out_dir: Path) -> Path:
    """A new, empty ``OUT/.v-*`` directory: made before the long run, so that a read-only or
    otherwise unwritable OUT is reported at once (naming OUT, not the new directory)."""
    while True:
        version = out_dir / _random_name(VERSION_PREFIX)
        try:
            os.mkdir(version, 0o777)  # the umask decides, as for any directory a user makes
        except FileExistsError:
            continue
        except OSError as exc:
            raise _named(exc, out_dir) from exc
        return version


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    try:
        os.fsync(fd)
    except OSError as exc:
        if exc.errno not in (errno.EINVAL, errno.EROFS):  # a directory that cannot be synced
            raise
    finally:
        os.close(fd)


def _point(out_dir: Path, name: str, target: str) -> None:
    """Make ``OUT/name`` a symbolic link to ``target`` in one rename (never following what
    ``name`` was: a link planted there is replaced, not written through)."""
    temporary = out_dir / _random_name(LINK_PREFIX)
    os.symlink(target, temporary)
    try:
        os.replace(temporary, out_dir / name)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        raise


def _is_linked(out_dir: Path, name: str) -> bool:
    try:
        return os.readlink(out_dir / name) == f"{CURRENT_NAME}/{name}"
    except OSError:
        return False


def _adopt_plain_files(out_dir: Path) -> None:
    """Turn a directory written by an older version (four plain files) into the layout without
    changing what any name shows at any moment: the plain files are hard-linked (or copied)
    into a version of their own, ``.current`` points at it, and only then is each name
    replaced by its link, which shows the same bytes."""
    if current_version(out_dir) is None:
        version = new_version(out_dir)
        for name in REPORT_FILES:
            source = out_dir / name
            if not source.is_file() or source.is_symlink():
                continue
            try:
                os.link(source, version / name)
            except OSError:  # a filesystem without hard links
                shutil.copy2(source, version / name)
            _fsync(version / name)
        _fsync(version)
        _point(out_dir, CURRENT_NAME, version.name)
    for name in REPORT_FILES:
        if not _is_linked(out_dir, name):
            _point(out_dir, name, f"{CURRENT_NAME}/{name}")
    _fsync(out_dir)


def switch(out_dir: Path, version: Path) -> None:
    """Install the complete report in ``version``: the one rename that changes what OUT shows."""
    for name in REPORT_FILES:
        _fsync(version / name)
    _fsync(version)
    _adopt_plain_files(out_dir)
    _point(out_dir, CURRENT_NAME, version.name)
    _fsync(out_dir)


def remove_stale(out_dir: Path) -> None:
    """Remove what killed runs left: ``.v-*`` directories ``.current`` does not point to and
    temporary links. Called with the lock held, so no live run of ours is writing them."""
    current = current_version(out_dir)
    with os.scandir(out_dir) as entries:
        for entry in entries:
            if entry.name == current:
                continue
            if VERSION_PATTERN.fullmatch(entry.name) and entry.is_dir(follow_symlinks=False):
                shutil.rmtree(entry.path, ignore_errors=True)
            elif LINK_PATTERN.fullmatch(entry.name) and entry.is_symlink():
                with contextlib.suppress(OSError):
                    os.unlink(entry.path)
    _remove_legacy(out_dir)


def _remove_legacy(out_dir: Path) -> None:
    """Remove an older version's lock file and the staging directories it left beside OUT
    (``.OUT.tmp-*`` holding only report files), unless an older version is running there."""
    try:
        fd = os.open(out_dir / LOCK_NAME, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError:
        return  # none, or not a plain file: not ours to touch
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode) or info.st_size != 0:
            return
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            return  # an older version is writing this report now
        pattern = re.compile(rf"\.{re.escape(out_dir.name)}\.tmp-[a-z0-9_]{{8}}")
        with os.scandir(out_dir.parent) as entries:
            for entry in entries:
                if (
                    pattern.fullmatch(entry.name)
                    and entry.is_dir(follow_symlinks=False)
                    and all(_legacy_staged(name) for name in os.listdir(entry.path))
                ):
                    shutil.rmtree(entry.path, ignore_errors=True)
        with contextlib.suppress(OSError):
            os.unlink(out_dir / LOCK_NAME)
    except OSError:
        return
    finally:
        os.close(fd)


def _legacy_staged(name: str) -> bool:
    return name in REPORT_FILES or (
        name.endswith(".tmp") and any(name.startswith(f".{file}.") for file in REPORT_FILES)
    )


def report_contents(out_dir: str | os.PathLike[str]) -> tuple[str | None, ...]:
    """SHA-256 of what each of the report's names in ``out_dir`` shows (None when missing).

    Two equal answers mean the report a user opens has not changed, whatever the layout
    underneath (an older version's plain files, links into a version directory).
    """
    digests: list[str | None] = []
    for name in REPORT_FILES:
        path = Path(out_dir) / name
        try:
            info = path.stat()
            if stat.S_ISREG(info.st_mode):
                digests.append(hashlib.sha256(path.read_bytes()).hexdigest())
            else:  # a planted FIFO or device: never read (it could block), only identified
                digests.append(f"not a file: {info.st_mode:o} {info.st_dev}:{info.st_ino}")
        except (OSError, ValueError):
            digests.append(None)
    return tuple(digests)


def remove_if_empty(out_dir: Path) -> None:
    """Undo creating ``out_dir`` for a run that wrote nothing (while still holding the lock)."""
    with contextlib.suppress(OSError):
        out_dir.rmdir()
