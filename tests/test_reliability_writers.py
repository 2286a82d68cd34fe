"""Where and how outputs are written (issue 11): names are labels, odd targets are written
through or followed, never replaced, the report changes in one rename, and a kill at any
moment leaves either the previous report or the new one, with nothing left over for long.

Reproducers (../shared/reliability/): name_abs_path.toml, name_rel_traversal.toml,
devnull_replaced.sh, out_file_replaced.sh, report_kill_between_renames.py,
report_sigterm_between_renames.py, report_out_is_mountpoint.sh, report_readonly_parent.sh,
report_lock_symlink.sh, report_sigkill_leaves_staging.sh.

Filesystem errors that root cannot be refused by permissions (a read-only filesystem, a full
disk, a mount point) are provoked in a private mount namespace (``unshare -m``) where this
machine allows one; the same logic is also checked with ``os`` functions that raise the errno.
Most report tests replace the experiments and the PDF renderer by quick stand-ins (the writing
under test does not depend on what the files hold); test_report.py renders real ones.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import hashlib
import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

import mrac_analysis as ma
from mrac_analysis import io as mio
from mrac_analysis.cli import main
from mrac_analysis.exceptions import ScenarioError
from mrac_analysis.report import (
    REPORT_FILES,
    ExperimentsConfig,
    build_report,
    run_experiments,
    staging,
)
from mrac_analysis.report import build as build_module
from mrac_analysis.scenario import scenario_text

posix_only = pytest.mark.skipif(sys.platform == "win32", reason="FIFOs, devices and flock")
LESSON_TEXT = scenario_text()[0]
SHORT_TEXT = LESSON_TEXT.replace("t_final = 20.0", "t_final = 1.0")
SUBPROCESS_SECONDS = 300.0
NOMINAL = ExperimentsConfig(run=("nominal",))


def _named(text: str, name: str) -> str:
    old = next(line for line in text.splitlines() if line.startswith("name = "))
    return text.replace(old, f"name = {json.dumps(name)}", 1)


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _listing(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir())


def _leftovers(out: Path) -> list[str]:
    """Everything in OUT but the four names, ``.current`` and the version it points to."""
    current = os.readlink(out / ".current") if (out / ".current").is_symlink() else None
    keep = {*REPORT_FILES, ".current", current}
    return sorted(name for name in os.listdir(out) if name not in keep)


# --------------------------------------------------------------------------- 1: name -> dir


@pytest.mark.parametrize(
    "name",
    [
        "/tmp/mrac-escape-abs",
        "../../../escape_rel",
        "a/b",
        "a\\b",
        "..",
        ".",
        ".hidden",
        "a\0b",
        "line\nbreak",
        "\x1b[31mred",
        "tab\there",
        "\u2028",
        "",
        "x" * 256,
        "é" * 128,  # 256 bytes in UTF-8
    ],
    ids=repr,
)
def test_a_name_that_is_not_one_plain_directory_name_is_refused(name):
    with pytest.raises(ScenarioError) as caught:
        mio.directory_for_name(name)
    message = str(caught.value)
    assert message.startswith("name: ") and "--out DIR" in message
    assert "\n" not in message and "\0" not in message


@pytest.mark.parametrize("name", ["lesson-18-2", "Lesson 18, problem 7 (gamma=8)", "é" * 127])
def test_a_plain_name_is_one_directory_below_reports(name):
    path = mio.directory_for_name(name)
    assert path == Path("reports") / name
    assert path.parent == Path("reports") and len(path.parts) == 2


@pytest.mark.parametrize("name", ["{escape}", "../escape", "../../escape"])
def test_report_without_out_never_writes_outside_reports(name, tmp_path, monkeypatch, capsys):
    work = tmp_path / "a" / "b" / "work"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    scenario = work / "scenario.toml"
    scenario.write_text(_named(SHORT_TEXT, name.format(escape=tmp_path / "escape")))
    code = main(["report", str(scenario), "--quiet", "--experiments", "nominal"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "name" in err, err
    assert _listing(work) == ["scenario.toml"]
    assert [p.name for p in tmp_path.rglob("*escape*")] == []


def test_build_report_from_python_checks_the_name_too(tmp_path, monkeypatch):
    """A Design built in Python never went through the scenario file's checks."""
    import dataclasses

    monkeypatch.chdir(tmp_path)
    design = dataclasses.replace(ma.load_scenario(SHORT_TEXT), name="../escape")
    with pytest.raises(ScenarioError, match=r"name: '\.\./escape'"):
        build_report(design, experiments=NOMINAL)
    assert _listing(tmp_path) == []


# --------------------------------------------------------------------------- 2: odd targets


@posix_only
def test_a_device_is_written_through_not_replaced(tmp_path):
    """devnull_replaced.sh: a character device of our own (1, 3 is /dev/null's number)."""
    device = tmp_path / "null"
    try:
        os.mknod(device, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
    except (PermissionError, OSError) as exc:
        pytest.skip(f"cannot make a device node here ({exc})")
    before = os.lstat(device)
    mio.write_text_atomically(device, "t,x1\n0,1\n")
    mio.check_output_file(device)
    after = os.lstat(device)
    assert stat.S_ISCHR(after.st_mode) and after.st_rdev == before.st_rdev
    assert after.st_ino == before.st_ino
    assert _listing(tmp_path) == ["null"]


@posix_only
def test_a_fifo_is_written_through_to_its_reader(tmp_path):
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    received: list[bytes] = []

    def reader() -> None:
        with open(fifo, "rb") as handle:
            received.append(handle.read())

    thread = threading.Thread(target=reader, daemon=True)
    thread.start()
    mio.write_bytes_atomically(fifo, b"x" * 200_000)  # more than a pipe buffer holds
    thread.join(10)
    assert received == [b"x" * 200_000]
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert _listing(tmp_path) == ["pipe.csv"]


@posix_only
def test_a_fifo_nobody_reads_fails_within_the_wait_naming_it(tmp_path, monkeypatch):
    monkeypatch.setattr(mio, "STREAM_WAIT_S", 0.2)
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    with pytest.raises(OSError) as caught:
        mio.write_text_atomically(fifo, "data")
    assert caught.value.filename == str(fifo)
    assert "nothing opened for reading within 0.2 s" in str(caught.value)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


@posix_only
def test_a_descriptor_path_writes_into_that_descriptor(tmp_path):
    read_end, write_end = os.pipe()
    try:
        mio.write_text_atomically(f"/dev/fd/{write_end}", "through the pipe\n")
        mio.check_output_file(f"/dev/fd/{write_end}")
        assert os.read(read_end, 100) == b"through the pipe\n"
    finally:
        os.close(read_end)
        os.close(write_end)


@posix_only
@pytest.mark.parametrize("stdout_kind", ["file", "pipe"])
def test_dev_stdout_is_the_stream_in_order_not_a_replaced_file(tmp_path, stdout_kind):
    """``simulate --out /dev/stdout > run.csv``: the shell's file keeps its inode, and what the
    program printed before and after lands around the data, in order."""
    script = (
        "import sys\n"
        "from mrac_analysis.io import write_text_atomically\n"
        "print('before')\n"
        "write_text_atomically('/dev/stdout', 'data\\n')\n"
        "print('after')\n"
    )
    command = [sys.executable, "-c", script]
    if stdout_kind == "pipe":
        done = subprocess.run(command, capture_output=True, timeout=SUBPROCESS_SECONDS)
        assert done.returncode == 0, done.stderr
        assert done.stdout == b"before\ndata\nafter\n"
        return
    target = tmp_path / "run.csv"
    with target.open("wb") as handle:
        inode = os.fstat(handle.fileno()).st_ino
        done = subprocess.run(command, stdout=handle, stderr=subprocess.PIPE, timeout=300)
    assert done.returncode == 0, done.stderr
    assert target.read_bytes() == b"before\ndata\nafter\n"
    assert target.stat().st_ino == inode
    assert _listing(tmp_path) == ["run.csv"]


def test_a_symlink_stays_a_link_and_its_target_keeps_its_mode(tmp_path):
    (tmp_path / "data").mkdir()
    target = tmp_path / "data" / "private.csv"
    target.write_text("secret\n")
    target.chmod(0o600)
    (tmp_path / "hop").symlink_to("data/private.csv")
    link = tmp_path / "link.csv"
    link.symlink_to("hop")  # a chain of two relative links
    mio.write_text_atomically(link, "new\n")
    assert link.is_symlink() and os.readlink(link) == "hop"
    assert (tmp_path / "hop").is_symlink()
    assert target.read_text() == "new\n"
    assert stat.S_IMODE(target.stat().st_mode) == 0o600
    assert _listing(tmp_path / "data") == ["private.csv"]


def test_a_replaced_file_keeps_its_mode_and_owner_and_a_new_one_gets_the_umask(tmp_path):
    existing = tmp_path / "group.csv"
    existing.write_text("old\n")
    existing.chmod(0o640)
    owner = None
    if os.geteuid() == 0:
        owner = (12345, 23456)
        os.chown(existing, *owner)
    mio.write_text_atomically(existing, "new\n")
    info = existing.stat()
    assert stat.S_IMODE(info.st_mode) == 0o640
    if owner is not None:
        assert (info.st_uid, info.st_gid) == owner
    umask = os.umask(0o027)
    try:
        mio.write_text_atomically(tmp_path / "fresh.csv", "x\n")
    finally:
        os.umask(umask)
    assert stat.S_IMODE((tmp_path / "fresh.csv").stat().st_mode) == 0o640


def test_a_dangling_symlink_creates_its_target_like_open_would(tmp_path):
    link = tmp_path / "link.csv"
    link.symlink_to("made.csv")
    mio.check_output_file(link)
    mio.write_text_atomically(link, "x\n")
    assert link.is_symlink() and (tmp_path / "made.csv").read_text() == "x\n"
    nowhere = tmp_path / "nowhere.csv"
    nowhere.symlink_to(tmp_path / "missing" / "made.csv")
    with pytest.raises(ScenarioError, match="does not exist"):
        mio.check_output_file(nowhere)
    with pytest.raises(FileNotFoundError) as caught:
        mio.write_text_atomically(nowhere, "x\n")
    assert caught.value.filename == str(nowhere)
    assert "where the link leads" in caught.value.strerror


def test_a_symlink_loop_and_a_directory_are_refused_naming_the_path(tmp_path):
    loop = tmp_path / "loop.csv"
    loop.symlink_to("loop.csv")
    with pytest.raises(OSError) as caught:
        mio.write_text_atomically(loop, "x")
    assert caught.value.errno == errno.ELOOP and caught.value.filename == str(loop)
    (tmp_path / "dir").mkdir()
    (tmp_path / "to-dir").symlink_to("dir")
    for path in (tmp_path / "dir", tmp_path / "to-dir"):
        with pytest.raises(IsADirectoryError):
            mio.write_text_atomically(path, "x")
        with pytest.raises(ScenarioError, match="is a directory"):
            mio.check_output_file(path)


def test_a_name_at_the_filesystem_limit_can_be_written(tmp_path):
    """out_file_replaced.sh: a 249-character name failed (the temporary name was longer)."""
    path = tmp_path / ("a" * 251 + ".csv")
    mio.check_output_file(path)
    mio.write_text_atomically(path, "x\n")
    assert path.read_text() == "x\n"
    assert len(mio.TEMPORARY_PREFIX) + 8 < 255


def test_nul_in_an_output_path_is_bad_input(tmp_path, capsys):
    with pytest.raises(ValueError, match="NUL"):
        mio.write_text_atomically(f"{tmp_path}/a\0b.csv", "x")
    # A usage error: argparse exits 2 itself (the path is refused while parsing).
    with pytest.raises(SystemExit) as exited:
        main(["simulate", "--out", f"{tmp_path}/a\0b.csv"])
    assert exited.value.code == 2
    assert "NUL" in capsys.readouterr().err
    assert _listing(tmp_path) == []


@pytest.mark.parametrize(
    "error",
    [errno.EROFS, errno.EACCES, errno.ENOSPC, errno.EDQUOT],
    ids=["read-only", "refused", "disk-full", "quota"],
)
def test_an_unwritable_directory_is_found_before_the_run_naming_the_output(
    tmp_path, monkeypatch, capsys, error
):
    """What a read-only filesystem does (also as root), with ``mkstemp`` refusing."""
    import mrac_analysis.simulation as simulation

    def refuse(*args: Any, **kwargs: Any) -> Any:
        raise OSError(error, os.strerror(error), f"{tmp_path}/.tmp-abcdefgh")

    def no_run(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("the run started before the output was checked")

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    monkeypatch.setattr(simulation, "simulate", no_run)
    out_csv = tmp_path / "run.csv"
    code = main(["simulate", "--out", str(out_csv)])
    assert code == 2
    assert capsys.readouterr().err == f"mrac-analysis: error: {out_csv}: {os.strerror(error)}\n"


@pytest.fixture(scope="module")
def short_scenario(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("scenario") / "short.toml"
    path.write_text(SHORT_TEXT)
    return path


@pytest.mark.parametrize(
    "command",
    [
        ["simulate"],
        ["sweep", "--grid", "adaptation.gamma=8", "--quiet", "--jobs", "1"],
        ["variants", "--laws", "gradient"],
    ],
    ids=lambda c: c[0],
)
def test_every_command_writes_through_links_and_keeps_modes(
    command, short_scenario, tmp_path, capsys
):
    (tmp_path / "data").mkdir()
    target = tmp_path / "data" / "private.csv"
    target.write_text("old\n")
    target.chmod(0o600)
    link = tmp_path / "out.csv"
    link.symlink_to(target)
    code = main([command[0], str(short_scenario), *command[1:], "--out", str(link)])
    capsys.readouterr()
    assert code == 0
    assert link.is_symlink()
    assert stat.S_IMODE(target.stat().st_mode) == 0o600
    header = target.read_text().splitlines()[0]
    assert header != "old" and "," in header
    assert _listing(tmp_path) == ["data", "out.csv"]
    assert _listing(tmp_path / "data") == ["private.csv"]


# --------------------------------------------------------------------------- the report


@pytest.fixture(scope="module")
def quick_results() -> Any:
    design = ma.load_scenario(SHORT_TEXT)
    return run_experiments(design, experiments=NOMINAL)


@pytest.fixture
def quick(monkeypatch, quick_results) -> Callable[[Path], Any]:
    """``build_report`` with the experiments done once and a stand-in PDF whose bytes differ
    from run to run (so an old and a new report can be told apart)."""
    runs = iter(range(1_000_000))

    def fake_pdf(path: Path, pages: Any, **kwargs: Any) -> list[str]:
        number = next(runs)
        with open(path, "wb") as handle:
            handle.write(f"%PDF-1.4 stand-in {number}\n".encode())
        return [title for title, _ in pages]

    monkeypatch.setattr(build_module, "run_experiments", lambda *a, **k: quick_results)
    monkeypatch.setattr(build_module, "write_pdf", fake_pdf)
    return lambda out: build_report(quick_results.design, out, experiments=NOMINAL)


def test_the_report_layout_is_four_links_into_one_version(quick, tmp_path):
    out = tmp_path / "out"
    result = quick(out)
    current = os.readlink(out / ".current")
    assert staging.VERSION_PATTERN.fullmatch(current)
    for name in REPORT_FILES:
        assert os.readlink(out / name) == f".current/{name}"
        assert (out / current / name).is_file()
        assert result.files[name] == out / name
    assert sorted(os.listdir(out)) == sorted([*REPORT_FILES, ".current", current])
    assert stat.S_IMODE((out / current).stat().st_mode) & 0o055 == 0o055  # others can read
    first = build_module.report_contents(out)
    quick(out)
    assert build_module.report_contents(out) != first
    assert _leftovers(out) == []  # the previous version was removed after the switch


def _plain_old_report(out: Path) -> tuple[str | None, ...]:
    out.mkdir(parents=True, exist_ok=True)
    for name in REPORT_FILES:
        (out / name).write_text(f"old {name}\n")
    return build_module.report_contents(out)


def test_an_older_versions_plain_files_and_lock_are_adopted(quick, tmp_path):
    out = tmp_path / "out"
    _plain_old_report(out)
    (out / ".lock").touch()
    stale = tmp_path / ".out.tmp-abc_1234"
    stale.mkdir()
    (stale / "report.pdf").write_text("partial")
    (stale / ".trajectory.csv.k3j_x9aa.tmp").write_text("partial")
    foreign = tmp_path / ".out.tmp-notours1"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    (out / "notes.txt").write_text("the user's own file")
    quick(out)
    assert not (out / ".lock").exists() and not stale.exists()
    assert (foreign / "notes.txt").read_text() == "mine"
    assert (out / "notes.txt").read_text() == "the user's own file"
    assert all((out / name).is_symlink() for name in REPORT_FILES)
    assert "old" not in (out / "summary.csv").read_text()
    assert _leftovers(out) == ["notes.txt"]


def test_a_planted_link_in_out_is_replaced_never_written_through(quick, tmp_path):
    outside = tmp_path / "outside.pdf"
    outside.write_text("someone else's file")
    out = tmp_path / "out"
    out.mkdir()
    (out / "report.pdf").symlink_to(outside)
    quick(out)
    assert outside.read_text() == "someone else's file"
    assert os.readlink(out / "report.pdf") == ".current/report.pdf"


@posix_only
def test_the_lock_is_the_directory_and_a_planted_lock_link_is_not_followed(quick, tmp_path):
    """report_lock_symlink.sh: OUT/.lock -> a path outside OUT was created (O_CREAT)."""
    out = tmp_path / "out"
    out.mkdir()
    victim = tmp_path / "created-outside-out-dir"
    (out / ".lock").symlink_to(victim)
    quick(out)
    assert not victim.exists() and not victim.is_symlink()
    assert (out / ".lock").is_symlink()  # not ours: left as it was
    fresh = tmp_path / "fresh"
    quick(fresh)
    assert not (fresh / ".lock").exists()


KILLED = 77


def _die_at(step: int, action: Callable[[], None]) -> int:
    """Run ``action`` in a forked child that ends with ``os._exit`` (no cleanup, no finally:
    what SIGKILL or a power cut does) just before its ``step``-th change to the filesystem.
    Returns the child's exit code: KILLED, or 0 when it finished first."""
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        try:
            count = 0
            for name in ("replace", "rename", "symlink", "link", "mkdir", "unlink", "rmdir"):
                real = getattr(os, name)

                def changed(*args: Any, _real: Any = real, **kwargs: Any) -> Any:
                    nonlocal count
                    count += 1
                    if count == step:
                        os._exit(KILLED)
                    return _real(*args, **kwargs)

                setattr(os, name, changed)
            action()
            os._exit(0)
        except BaseException:
            os._exit(3)
    _, status = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(status)


def _staged_version(out: Path, word: str) -> Path:
    version = staging.new_version(out)
    for name in REPORT_FILES:
        (version / name).write_text(f"{word} {name}\n")
    return version


def _new_contents(version: Path) -> tuple[str | None, ...]:
    return tuple(_digest((version / name).read_bytes()) for name in REPORT_FILES)


@posix_only
@pytest.mark.parametrize("previous", ["plain files", "links", "nothing"])
def test_a_kill_at_any_step_of_the_switch_leaves_the_old_or_the_new_report(tmp_path, previous):
    """report_kill_between_renames.py, at every step instead of after the first rename."""
    step = 0
    while True:
        step += 1
        out = tmp_path / f"out-{step}"
        out.mkdir()
        if previous == "plain files":
            old = _plain_old_report(out)
        elif previous == "links":
            staging.switch(out, _staged_version(out, "old"))
            old = build_module.report_contents(out)
        else:
            old = build_module.report_contents(out)
        staged = _staged_version(out, "new")
        new = _new_contents(staged)
        code = _die_at(step, lambda out=out, staged=staged: staging.switch(out, staged))
        assert code in (KILLED, 0)
        shown = build_module.report_contents(out)
        assert shown in (old, new), f"mixed report after a kill at step {step}"
        # The next run cleans up after the killed one, showing the same report.
        with staging.locked(out):
            staging.remove_stale(out)
        assert build_module.report_contents(out) == shown
        assert _leftovers(out) == []
        if code == 0:
            assert shown == new
            break
    assert step >= (3 if previous != "plain files" else 10)


def _interrupt_at(step: int, monkeypatch: pytest.MonkeyPatch) -> None:
    count = 0
    for name in ("replace", "symlink", "link", "mkdir"):
        real = getattr(os, name)

        def changed(*args: Any, _real: Any = real, **kwargs: Any) -> Any:
            nonlocal count
            count += 1
            if count == step:
                raise KeyboardInterrupt
            return _real(*args, **kwargs)

        monkeypatch.setattr(os, name, changed)


@pytest.mark.parametrize("previous", ["plain files", "links"])
def test_an_interrupt_at_any_step_leaves_one_whole_report_and_no_staging(
    quick, tmp_path, monkeypatch, previous
):
    """SIGTERM (raised as an exception, so cleanup runs) at every step of a run, including
    just after the switch: the report it installed must survive its own cleanup."""
    step = 0
    while True:
        step += 1
        out = tmp_path / f"out-{step}"
        old = _plain_old_report(out)
        if previous == "links":
            quick(out)
            old = build_module.report_contents(out)
        with monkeypatch.context() as patch:
            _interrupt_at(step, patch)
            try:
                quick(out)
                finished = True
            except KeyboardInterrupt:
                finished = False
        shown = build_module.report_contents(out)
        assert None not in shown, f"a name points nowhere after an interrupt at step {step}"
        assert shown == old or shown == build_module.report_contents(out)
        assert _leftovers(out) == [], step
        if shown == old:
            assert not finished
        if finished:
            break
    assert step > 3


def test_the_interrupted_message_says_what_is_true(quick, tmp_path, monkeypatch, capsys):
    """report_sigterm_between_renames.py: "unchanged" was printed over a half-new report."""
    import mrac_analysis.report as report_package

    out = tmp_path / "out"
    quick(out)
    real = report_package.build_report

    def terminated_before(*args: Any, **kwargs: Any) -> Any:
        raise SystemExit(128 + signal.SIGTERM)

    def terminated_after(*args: Any, **kwargs: Any) -> Any:
        real(*args, **kwargs)
        raise SystemExit(128 + signal.SIGTERM)

    for fake, message in [
        (terminated_before, f"terminated; {out} is unchanged"),
        (terminated_after, f"terminated after the new report was installed; {out} holds"),
    ]:
        monkeypatch.setattr(report_package, "build_report", fake)
        with pytest.raises(SystemExit):
            main(["report", "--out", str(out), "--quiet", "--experiments", "nominal"])
        assert message in capsys.readouterr().err


def test_stale_versions_are_removed_only_when_provably_ours(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    staging.switch(out, _staged_version(out, "current"))
    shown = build_module.report_contents(out)
    stale = _staged_version(out, "killed")
    (out / ".link-0123abcd").symlink_to(".current/report.pdf")
    (out / ".v-userdir").mkdir()  # not the pattern
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "keep.txt").write_text("keep")
    (out / ".v-89abcdef").symlink_to(elsewhere)  # the pattern, but a link: never followed
    with staging.locked(out):
        staging.remove_stale(out)
    assert not stale.exists() and not (out / ".link-0123abcd").is_symlink()
    assert (out / ".v-userdir").is_dir() and (elsewhere / "keep.txt").read_text() == "keep"
    assert build_module.report_contents(out) == shown


def test_a_read_only_output_directory_is_found_before_the_run(
    quick, tmp_path, monkeypatch, quick_results
):
    """report_readonly_parent.sh's other half, with ``mkdir`` refusing as a read-only
    filesystem does: the error names OUT, not a temporary directory, and nothing runs."""
    out = tmp_path / "out"
    out.mkdir()
    real_mkdir = os.mkdir

    def read_only(path: Any, *args: Any, **kwargs: Any) -> None:
        if Path(path).parent == out:
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))
        real_mkdir(path, *args, **kwargs)

    def no_run(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("the experiments ran before the directory was checked")

    monkeypatch.setattr(os, "mkdir", read_only)
    monkeypatch.setattr(build_module, "run_experiments", no_run)
    with pytest.raises(OSError) as caught:
        build_report(quick_results.design, out, experiments=NOMINAL)
    assert (caught.value.errno, caught.value.filename) == (errno.EROFS, str(out))


def test_a_full_disk_while_writing_names_the_report_file(quick, tmp_path, monkeypatch):
    out = tmp_path / "out"
    quick(out)
    before = build_module.report_contents(out)
    real_fdopen = os.fdopen

    class Full:
        def __init__(self, handle: Any) -> None:
            self.handle = handle

        def write(self, data: bytes) -> int:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

        def __getattr__(self, name: str) -> Any:
            return getattr(self.handle, name)

        def __enter__(self) -> Any:
            return self

        def __exit__(self, *exc: object) -> None:
            self.handle.close()

    monkeypatch.setattr(os, "fdopen", lambda fd, mode: Full(real_fdopen(fd, mode)))
    with pytest.raises(OSError) as caught:
        quick(out)
    assert caught.value.errno == errno.ENOSPC
    assert caught.value.filename == str(out / "trajectory.csv")
    assert build_module.report_contents(out) == before
    assert _leftovers(out) == []


@posix_only
def test_a_sigkilled_report_leaves_staging_that_the_next_run_removes(
    quick, short_scenario, tmp_path
):
    """report_sigkill_leaves_staging.sh: .OUT.tmp-* directories stayed beside OUT forever."""
    out = tmp_path / "out"
    quick(out)
    before = build_module.report_contents(out)
    process = subprocess.Popen(
        [
            *(sys.executable, "-m", "mrac_analysis", "report", str(short_scenario)),
            *("--out", str(out), "--quiet", "--experiments", "nominal"),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + SUBPROCESS_SECONDS
        while not _leftovers(out) and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert process.poll() is None, "the report finished before it could be killed"
    finally:
        process.kill()
        process.wait(SUBPROCESS_SECONDS)
    assert _leftovers(out) and all(name.startswith(".v-") for name in _leftovers(out))
    assert build_module.report_contents(out) == before
    assert _listing(tmp_path) == ["out"]  # nothing beside OUT
    quick(out)
    assert _leftovers(out) == []


# --------------------------------------------------------------------------- private mounts


@functools.lru_cache(maxsize=1)
def _no_private_mounts() -> str | None:
    """Why a private mount namespace with a tmpfs cannot be had here (None when it can)."""
    if not sys.platform.startswith("linux"):
        return "mount namespaces are Linux-only"
    if shutil.which("unshare") is None or shutil.which("mount") is None:
        return "unshare(1) or mount(8) is not installed"
    with tempfile.TemporaryDirectory() as directory:
        probe = subprocess.run(
            [
                *("unshare", "-m", "--propagation", "private", "sh", "-c"),
                f"mount -t tmpfs -o size=64k none {directory} && touch {directory}/x",
            ],
            capture_output=True,
            text=True,
            timeout=60,
        )
    if probe.returncode != 0:
        return f"unshare -m with a tmpfs is not permitted here: {probe.stderr.strip()}"
    return None


NAMESPACE_SCRIPT = textwrap.dedent(
    """
    import contextlib, io, json, os, stat, subprocess, sys
    from pathlib import Path
    from mrac_analysis.cli import main
    from mrac_analysis.report import build as build_module

    def fake_pdf(path, pages, **kwargs):
        Path(path).write_bytes(b"%PDF-1.4 stand-in " + os.urandom(8).hex().encode())
        return [title for title, _ in pages]

    build_module.write_pdf = fake_pdf
    root, scenario = Path(sys.argv[1]), sys.argv[2]

    def mount(*args):
        subprocess.run(["mount", *args], check=True)

    def cli(*args):
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = main(list(args))
        return [code, err.getvalue()]

    def report(out):
        return cli("report", scenario, "--out", str(out), "--quiet", "--experiments", "nominal")

    def listing(path):
        return sorted(os.listdir(path))

    result = {}
    # OUT is a mount point (report_out_is_mountpoint.sh).
    mounted = root / "mounted"
    mounted.mkdir()
    mount("-t", "tmpfs", "-o", "size=64m", "none", str(mounted))
    result["mountpoint"] = report(mounted) + [listing(mounted)]
    # OUT writable inside a read-only parent (report_readonly_parent.sh).
    parent = root / "parent"
    (parent / "out").mkdir(parents=True)
    mount("--bind", str(parent), str(parent))
    mount("-o", "remount,bind,ro", str(parent))
    mount("-t", "tmpfs", "-o", "size=64m", "none", str(parent / "out"))
    result["ro_parent"] = report(parent / "out") + [listing(parent / "out")]
    # OUT itself read-only: refused before the run, naming OUT.
    result["ro_out"] = report(parent) + [listing(parent)]
    # simulate --out into a read-only directory: refused before simulating.
    result["ro_simulate"] = cli("simulate", scenario, "--out", str(parent / "run.csv"))
    # A full disk: a previous small report stays, nothing is left over, the file is named.
    full = root / "full"
    full.mkdir()
    mount("-t", "tmpfs", "-o", "size=64k", "none", str(full))
    for name in build_module.REPORT_FILES:
        (full / name).write_text("old " + name)
    result["full_report"] = report(full) + [listing(full)]
    result["full_report_contents"] = [(full / n).read_text() for n in build_module.REPORT_FILES]
    (full / "run.csv").write_text("previous")
    result["full_simulate"] = cli("simulate", scenario, "--out", str(full / "run.csv"))
    result["full_simulate_after"] = [(full / "run.csv").read_text(), listing(full)]
    # A device node where /dev/null would be (devnull_replaced.sh), on a throw-away tmpfs.
    dev = root / "dev"
    dev.mkdir()
    mount("-t", "tmpfs", "none", str(dev))
    os.mknod(dev / "null", 0o666 | stat.S_IFCHR, os.makedev(1, 3))
    result["devnull"] = cli("simulate", scenario, "--out", str(dev / "null"))
    result["devnull_after"] = [stat.S_ISCHR(os.lstat(dev / "null").st_mode), listing(dev)]
    print(json.dumps(result))
    """
)


@pytest.mark.slow
@posix_only
def test_mount_points_read_only_filesystems_and_full_disks(short_scenario, tmp_path):
    reason = _no_private_mounts()
    if reason is not None:
        pytest.skip(reason)
    script = tmp_path / "namespace.py"
    script.write_text(NAMESPACE_SCRIPT)
    root = tmp_path / "root"
    root.mkdir()
    done = subprocess.run(
        [
            *("unshare", "-m", "--propagation", "private", sys.executable, str(script)),
            *(str(root), str(short_scenario)),
        ],
        capture_output=True,
        text=True,
        timeout=SUBPROCESS_SECONDS,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)},
    )
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.strip().splitlines()[-1])
    parent = root / "parent"
    code, err, names = result["mountpoint"]
    assert (code, err) == (0, "")
    assert set(REPORT_FILES) <= set(names)
    code, err, names = result["ro_parent"]
    assert (code, err) == (0, "")
    code, err, names = result["ro_out"]
    assert code == 2
    assert err == f"mrac-analysis: error: {parent}: Read-only file system\n"
    assert names == ["out"]
    code, err = result["ro_simulate"]
    assert (code, err) == (
        2,
        f"mrac-analysis: error: {parent / 'run.csv'}: Read-only file system\n",
    )
    code, err, names = result["full_report"]
    full = root / "full"
    assert code == 2
    assert err.startswith(f"mrac-analysis: error: {full}") and "No space left on device" in err
    assert sorted(names) == sorted(REPORT_FILES)  # nothing left over
    assert result["full_report_contents"] == [f"old {name}" for name in REPORT_FILES]
    code, err = result["full_simulate"]
    assert (code, err) == (
        2,
        f"mrac-analysis: error: {full / 'run.csv'}: No space left on device\n",
    )
    assert result["full_simulate_after"] == ["previous", sorted([*REPORT_FILES, "run.csv"])]
    code, err = result["devnull"]
    assert (code, err) == (0, "")
    assert result["devnull_after"] == [True, ["null"]]


# --------------------------------------------------------------------------- precompile


def _process_state(pid: int) -> str | None:
    """The state letter of ``pid`` from /proc (``Z`` for a zombie), None once it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    return text.rsplit(")", 1)[1].split()[0]


PARENT_SCRIPT = textwrap.dedent(
    """
    import subprocess, sys, time
    from mrac_analysis.simulation import precompile as pc
    stdin = int(sys.argv[1])
    worker = subprocess.Popen(pc._worker_command(), stdin=stdin, pass_fds=(stdin,))
    print(worker.pid, flush=True)
    time.sleep(600)
    """
)


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads process states in /proc")
@pytest.mark.parametrize("death_signal", [True, False], ids=["pdeathsig", "watchdog"])
def test_a_worker_ends_when_its_parent_is_killed(death_signal):
    """A worker blocked reading its jobs (this test holds the pipe open, so only the parent's
    death can end it) stops once its parent is SIGKILLed, instead of compiling on."""
    read_end, write_end = os.pipe()
    script = PARENT_SCRIPT
    if not death_signal:  # as if started from another thread: the watchdog thread alone
        script = script.replace("pc._worker_command()", "pc._worker_command()[:-1] + ['thread']")
    parent = subprocess.Popen(
        [sys.executable, "-c", script, str(read_end)],
        stdout=subprocess.PIPE,
        text=True,
        pass_fds=(read_end,),
    )
    os.close(read_end)
    try:
        assert parent.stdout is not None
        worker = int(parent.stdout.readline())
        assert _process_state(worker) not in (None, "Z")
        parent.kill()
        parent.wait(SUBPROCESS_SECONDS)
        # A guard against hanging, not a benchmark: the worker polls every 0.2 s.
        deadline = time.monotonic() + 60
        while _process_state(worker) not in (None, "Z") and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _process_state(worker) in (None, "Z"), "the worker outlived its parent"
    finally:
        os.close(write_end)
        with contextlib.suppress(ProcessLookupError):
            parent.kill()


def test_report_refuses_nul_in_out_as_bad_input(tmp_path, capsys):
    # Refused while parsing: argparse exits 2 itself.
    with pytest.raises(SystemExit) as exited:
        main(["report", "--out", f"{tmp_path}/a\0b", "--quiet", "--experiments", "nominal"])
    assert exited.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "NUL" in err
    assert _listing(tmp_path) == []


@posix_only
def test_a_planted_fifo_among_the_report_names_is_never_read_or_written(quick, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    os.mkfifo(out / "summary.csv")
    assert build_module.report_contents(out)[2].startswith("not a file")  # did not block
    quick(out)
    assert os.readlink(out / "summary.csv") == ".current/summary.csv"
