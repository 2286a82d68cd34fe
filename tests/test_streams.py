"""Scenario and CSV inputs that are not regular files: pipes, FIFOs and devices.

A shell's process substitution (``mrac-analysis certify <(generate)``) hands the program a pipe,
which must work; a named pipe nobody writes to must fail within the stream wait (here cut to
0.3 s) instead of hanging; a device or a file without line breaks must not exhaust memory.
Every refusal is a ScenarioError naming the path (exit code 2 through the CLI).
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time
from pathlib import Path

import pytest
from scenario_docs import LESSON_TEXT

import mrac_analysis as ma
from mrac_analysis import io as mio
from mrac_analysis.cli import main
from mrac_analysis.compare import MAX_LINE_CHARS, MAX_STREAM_BYTES, read_run_csv
from mrac_analysis.exceptions import ScenarioError
from mrac_analysis.scenario import MAX_SCENARIO_BYTES

posix_only = pytest.mark.skipif(sys.platform == "win32", reason="FIFOs and /dev need POSIX")


@pytest.fixture
def short_wait(monkeypatch):
    monkeypatch.setattr(mio, "STREAM_WAIT_S", 0.3)
    return 0.3


def _feed(path: Path, data: bytes, delay: float = 0.05) -> threading.Thread:
    """Write ``data`` into the FIFO ``path`` from a thread (opening blocks until a reader)."""

    def writer() -> None:
        time.sleep(delay)
        # The reader closes its end once it has read past its limit: the rest is refused.
        with contextlib.suppress(BrokenPipeError), open(path, "wb") as handle:
            for start in range(0, len(data), 4096):  # in pieces, as a slow producer would
                handle.write(data[start : start + 4096])
                handle.flush()

    thread = threading.Thread(target=writer, daemon=True)
    thread.start()
    return thread


@posix_only
def test_a_scenario_arrives_through_a_named_pipe(tmp_path, short_wait):
    fifo = tmp_path / "scenario.toml"
    os.mkfifo(fifo)
    thread = _feed(fifo, LESSON_TEXT.encode())
    design = ma.load_scenario(fifo)
    thread.join(5)
    assert design.document == ma.load_scenario(LESSON_TEXT).document


@posix_only
def test_a_scenario_arrives_through_an_anonymous_pipe(short_wait):
    """What ``<(cat scenario.toml)`` gives: ``/dev/fd/N`` of a pipe."""
    read_end, write_end = os.pipe()
    try:
        os.write(write_end, LESSON_TEXT.encode())
        os.close(write_end)
        write_end = -1
        design = ma.load_scenario(f"/dev/fd/{read_end}")
    finally:
        os.close(read_end)
        if write_end >= 0:
            os.close(write_end)
    assert design.document == ma.load_scenario(LESSON_TEXT).document


@posix_only
def test_a_named_pipe_nobody_writes_to_fails_within_the_wait(tmp_path, short_wait, capsys):
    fifo = tmp_path / "nobody.toml"
    os.mkfifo(fifo)
    start = time.monotonic()
    with pytest.raises(ScenarioError) as caught:
        ma.load_scenario(fifo)
    elapsed = time.monotonic() - start
    message = str(caught.value)
    assert message.startswith(f"{fifo}: not a regular file, and it sent no complete scenario")
    assert "within 0.3 s" in message and "is anything writing to it?" in message
    # A guard against hanging, not a benchmark: the wait is 0.3 s, and waiting forever fails.
    assert elapsed < 120
    assert main(["certify", str(fifo)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(fifo) in err


@posix_only
def test_a_pipe_that_never_closes_fails_within_the_wait(tmp_path, short_wait):
    """A writer that sends part of a scenario and then stalls, keeping the pipe open."""
    fifo = tmp_path / "stalled.toml"
    os.mkfifo(fifo)
    opened = threading.Event()
    release = threading.Event()

    def writer() -> None:
        with open(fifo, "wb") as handle:
            handle.write(LESSON_TEXT[:100].encode())
            handle.flush()
            opened.set()
            release.wait(10)

    thread = threading.Thread(target=writer, daemon=True)
    thread.start()
    try:
        with pytest.raises(ScenarioError, match=r"no end of file within 0\.3 s"):
            ma.load_scenario(fifo)
    finally:
        release.set()
        thread.join(5)
    assert opened.is_set()


@posix_only
def test_an_oversized_stream_is_cut_at_the_limit(tmp_path, short_wait):
    fifo = tmp_path / "big.toml"
    os.mkfifo(fifo)
    _feed(fifo, b"#" * (MAX_SCENARIO_BYTES + 10_000))
    with pytest.raises(ScenarioError, match=f"larger than {MAX_SCENARIO_BYTES:,} bytes"):
        ma.load_scenario(fifo)


def test_read_bounded_reads_a_regular_file_up_to_one_past_the_limit(tmp_path):
    path = tmp_path / "f.bin"
    path.write_bytes(b"x" * 100)
    assert mio.read_bounded(path, 1000) == b"x" * 100
    assert mio.read_bounded(path, 10) == b"x" * 11
    with pytest.raises(IsADirectoryError):
        mio.read_bounded(tmp_path, 10)
    with pytest.raises(FileNotFoundError):
        mio.read_bounded(tmp_path / "missing", 10)


# --- CSV files given to ``compare`` ----------------------------------------------------------


def _refused(capsys, a: str, b: str, message: str) -> None:
    assert main(["compare", a, b]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert message in err, err


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="needs /dev/zero")
def test_compare_reads_a_device_only_up_to_the_stream_limit(capsys, reference_csv):
    _refused(
        capsys,
        "/dev/zero",
        str(reference_csv),
        f"/dev/zero: more than {MAX_STREAM_BYTES:,} bytes from a pipe or device",
    )


def test_compare_refuses_a_file_without_line_breaks(tmp_path, capsys, reference_csv):
    path = tmp_path / "one-line.csv"
    path.write_text("1," * MAX_LINE_CHARS)
    _refused(capsys, str(path), str(reference_csv), f"{path}:1: line longer than")


def test_compare_refuses_an_oversized_field_and_a_nul_byte(tmp_path, capsys, reference_csv):
    long_field = tmp_path / "field.csv"
    long_field.write_text("t\n" + "1" * 200_000 + "\n")
    _refused(capsys, str(long_field), str(reference_csv), f"{long_field}:2: not a CSV run file")
    nul = tmp_path / "nul.csv"
    nul.write_bytes(b"t,x\n1,\x002\n")
    _refused(capsys, str(nul), str(reference_csv), f"{nul}:2:")


@posix_only
def test_compare_reads_a_run_from_a_pipe(reference_csv, short_wait):
    header, rows = read_run_csv(reference_csv)
    read_end, write_end = os.pipe()
    data = Path(reference_csv).read_bytes()
    thread = threading.Thread(
        target=lambda: (os.write(write_end, data), os.close(write_end)), daemon=True
    )
    thread.start()
    try:
        piped_header, piped_rows = read_run_csv(f"/dev/fd/{read_end}")
    finally:
        thread.join(5)
        os.close(read_end)
    assert piped_header == header
    assert (piped_rows == rows).all()
