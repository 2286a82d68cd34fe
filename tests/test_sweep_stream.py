"""Streamed sweeps (issue 16): rows written as chunks finish, byte-identical to the table; the
journal and ``--resume`` (an injected failure, a killed process); odd outputs; progress bar."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from mrac_analysis.cli import main
from mrac_analysis.exceptions import ScenarioError
from mrac_analysis.scenario import design_with
from mrac_analysis.sweep import executors, runner, sweep
from tests.guards import hang_guard

SHORT = {"simulation.t_final": 1.0}
MC = {
    "vary": {"plant.parameters.theta1": "normal(1.2, 0.3)", "adaptation.gamma": "uniform(1, 50)"},
    "runs": 24,
    "seed": 5,
}


@pytest.fixture(scope="module")
def short(lesson):
    return design_with(lesson, SHORT)


@pytest.fixture(scope="module")
def expected(short):
    """Today's file: the in-memory table's CSV, in one piece."""
    return sweep(short, **MC, jobs=1).to_csv().encode()


REAL_RUN_PARTS = executors.run_parts


class Counting:
    """``executors.run_parts`` counting the runs it computes, failing after ``fail_after`` calls."""

    def __init__(self, fail_after: int | None = None) -> None:
        self.runs = 0
        self.calls = 0
        self.fail_after = fail_after
        self.real = REAL_RUN_PARTS

    def __call__(self, parts, threads=None):
        if self.fail_after is not None and self.calls == self.fail_after:
            raise RuntimeError("injected failure")
        self.calls += 1
        self.runs += sum(len(batch.z0) for _, batch in parts)
        return self.real(parts, threads)


def test_streamed_file_equals_the_table_whatever_the_chunks(short, expected, tmp_path):
    for chunk_size in (1, 5, None):
        out = tmp_path / f"runs-{chunk_size}.csv"
        table = sweep(short, **MC, jobs=2, chunk_size=chunk_size, out=out, keep_rows=False)
        assert out.read_bytes() == expected
        assert table.rows == () and table.meta["runs"] == 24 and table.meta["ok"] == 24
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "runs-1.csv",
        "runs-5.csv",
        "runs-None.csv",
    ]


def test_chunks_mixing_kernels_stay_in_plan_order(short, tmp_path):
    """A grid over the command puts runs of two kernels in one chunk: rows in plan order."""
    kwargs = {
        "grid": {"command.r": ["0", "sin(t)"], "adaptation.gamma": [2.0, 8.0, 20.0]},
        "jobs": 1,
    }
    whole = sweep(short, **kwargs, chunk_size=1).to_csv()
    sweep(short, **kwargs, chunk_size=4, out=tmp_path / "mixed.csv", keep_rows=False)
    assert (tmp_path / "mixed.csv").read_text() == whole
    assert [line.split(",")[0] for line in whole.splitlines()[1:]] == ["0"] * 3 + ["sin(t)"] * 3


def test_an_injected_failure_then_resume_recomputes_no_finished_chunk(
    short, expected, tmp_path, monkeypatch
):
    out = tmp_path / "runs.csv"
    out.write_text("earlier results\n")
    failing = Counting(fail_after=3)
    monkeypatch.setattr(executors, "run_parts", failing)
    with pytest.raises(RuntimeError, match="injected failure"):
        sweep(short, **MC, jobs=1, chunk_size=5, out=out, keep_rows=False)
    assert out.read_text() == "earlier results\n"  # a failed run leaves earlier results intact
    journal = json.loads((tmp_path / "runs.csv.partial.json").read_text())
    assert journal["rows"] == 15 and failing.runs == 15
    assert (tmp_path / "runs.csv.partial").read_bytes() == expected[: journal["bytes"]]

    resuming = Counting()
    monkeypatch.setattr(executors, "run_parts", resuming)
    calls = []
    table = sweep(
        short,
        **MC,
        jobs=1,
        chunk_size=4,  # another chunking: the results do not depend on it
        out=out,
        resume=True,
        keep_rows=False,
        progress=lambda done, total: calls.append(done),
    )
    assert resuming.runs == 24 - 15  # the finished chunks are not run again
    assert calls == [15, 19, 23, 24]
    assert out.read_bytes() == expected
    assert table.meta["ok"] == 24
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs.csv"]


def test_a_row_written_after_the_journal_is_cut_and_recomputed(short, expected, tmp_path):
    out = tmp_path / "runs.csv"
    (tmp_path / "runs.csv.partial").write_bytes(expected[: expected.index(b"\n") + 1])
    sweep(short, **MC, jobs=1, chunk_size=6, out=out, keep_rows=False)
    # An interrupted sweep's journal, as a kill between a write and its journal update leaves:
    # the journal counts 6 rows, the file holds 6 rows and a half-written seventh.
    lines = expected.splitlines(keepends=True)
    record = {
        "format": "mrac-analysis sweep journal 1",
        "identity": _identity_of(short, tmp_path),
        "rows": 6,
        "bytes": len(b"".join(lines[:7])),
        "ok": 6,
    }
    (tmp_path / "runs.csv.partial").write_bytes(b"".join(lines[:7]) + lines[7][:10])
    (tmp_path / "runs.csv.partial.json").write_text(json.dumps(record))
    out.unlink()
    sweep(short, **MC, jobs=1, out=out, resume=True, keep_rows=False)
    assert out.read_bytes() == expected


def _identity_of(short, tmp_path):
    """The identity a sweep of MC records (read back from an interrupted sweep's journal)."""
    probe = tmp_path / "probe.csv"
    failing = Counting(fail_after=0)
    executors.run_parts = failing
    try:
        with pytest.raises(RuntimeError):
            sweep(short, **MC, jobs=1, out=probe, keep_rows=False)
    finally:
        executors.run_parts = REAL_RUN_PARTS
    identity = json.loads((tmp_path / "probe.csv.partial.json").read_text())["identity"]
    for name in ("probe.csv.partial", "probe.csv.partial.json"):
        (tmp_path / name).unlink()
    return identity


@pytest.mark.parametrize(
    ("change", "field"),
    [({"seed": 6}, "seed"), ({"runs": 25}, "runs_per_point"), ({"design": SHORT}, "")],
)
def test_resume_refuses_another_sweeps_partial_file(short, tmp_path, monkeypatch, change, field):
    out = tmp_path / "runs.csv"
    monkeypatch.setattr(executors, "run_parts", Counting(fail_after=1))
    with pytest.raises(RuntimeError):
        sweep(short, **MC, jobs=1, chunk_size=5, out=out, keep_rows=False)
    kwargs = {**MC, **{k: v for k, v in change.items() if k != "design"}}
    design = design_with(short, {"simulation.t_final": 0.5}) if "design" in change else short
    with pytest.raises(ScenarioError) as info:
        sweep(design, **kwargs, jobs=1, out=out, resume=True, keep_rows=False)
    text = str(info.value)
    assert "\n" not in text and "another sweep's partial file" in text
    assert f"({field or 'scenario_hash'} was" in text


def test_cli_resume_mismatch_is_one_line_exit_2(tmp_path, capsys, monkeypatch):
    out = tmp_path / "mc.csv"
    argv = ["sweep", "--grid", "simulation.t_final=0.5", "--vary"]
    argv += ["plant.parameters.theta1=uniform(1,1.4)", "--runs", "6", "--quiet", "--jobs", "1"]
    monkeypatch.setattr(executors, "run_parts", Counting(fail_after=1))
    with pytest.raises(RuntimeError):
        main(["--debug", *argv, "--chunk-size", "2", "--seed", "1", "--out", str(out)])
    capsys.readouterr()
    assert main([*argv, "--seed", "2", "--out", str(out), "--resume"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith(f"mrac-analysis: error: {out}.partial: another sweep's partial file")
    assert "(seed was 1, now 2)" in err
    monkeypatch.setattr(executors, "run_parts", REAL_RUN_PARTS)
    assert main([*argv, "--seed", "1", "--out", str(out), "--resume"]) == 0
    assert "6 runs, 6 ok, 0 non-finite; saved to" in capsys.readouterr().out
    assert main([*argv, "--seed", "1", "--resume"]) == 2
    assert "--resume: continues the sweep written to --out" in capsys.readouterr().err


def test_resume_without_a_partial_file_starts_over(short, expected, tmp_path):
    out = tmp_path / "runs.csv"
    sweep(short, **MC, jobs=2, out=out, resume=True, keep_rows=False)
    assert out.read_bytes() == expected


def test_resume_argument_errors(short, tmp_path):
    with pytest.raises(ScenarioError, match=r"^resume: continues the sweep written to out"):
        sweep(short, **MC, resume=True, keep_rows=False)
    with pytest.raises(ScenarioError, match=r"^resume: .*pass keep_rows=False"):
        sweep(short, **MC, out=tmp_path / "x.csv", resume=True)
    bad = tmp_path / "bad.csv"
    (tmp_path / "bad.csv.partial").write_text("x\n")
    (tmp_path / "bad.csv.partial.json").write_text("{not json")
    with pytest.raises(ScenarioError, match=r"bad.csv.partial.json: unreadable sweep journal"):
        sweep(short, **MC, out=bad, resume=True, keep_rows=False)


def test_an_unwritable_partial_file_is_an_error_naming_it(short, tmp_path):
    """Provoked without permissions (the suite runs as root): the partial name is a directory."""
    out = tmp_path / "runs.csv"
    (tmp_path / "runs.csv.partial").mkdir()
    with pytest.raises(IsADirectoryError) as info:
        sweep(short, **MC, jobs=1, out=out, keep_rows=False)
    assert info.value.filename == f"{out}.partial"
    assert not out.exists()


def test_a_symlink_output_stays_a_link(short, expected, tmp_path):
    real = tmp_path / "data" / "runs.csv"
    real.parent.mkdir()
    link = tmp_path / "link.csv"
    link.symlink_to(real)
    sweep(short, **MC, jobs=1, chunk_size=7, out=link, keep_rows=False)
    assert link.is_symlink() and real.read_bytes() == expected
    assert sorted(p.name for p in real.parent.iterdir()) == ["runs.csv"]


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="named pipes")
def test_a_named_pipe_is_streamed_in_place(short, expected, tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    received = bytearray()

    def read() -> None:
        with open(fifo, "rb") as handle:
            received.extend(handle.read())

    reader = threading.Thread(target=read)
    reader.start()
    with hang_guard():
        sweep(short, **MC, jobs=1, chunk_size=5, out=fifo, keep_rows=False)
        reader.join()
    assert bytes(received) == expected
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe"]
    with pytest.raises(ScenarioError, match="a device or pipe cannot resume a sweep"):
        sweep(short, **MC, out=fifo, resume=True, keep_rows=False)


def test_a_streamed_sweep_holds_a_bounded_number_of_runs(short, tmp_path, monkeypatch):
    """The memory limit counts the runs held at once: all of them when the table is returned,
    the kept and in-flight ones when the rows stream (here 40 + 2 x 10 of 300)."""
    monkeypatch.setattr(runner, "KEEP_RUNS", 40)
    # 300 held runs need about 2.5 MiB (8 KiB + the matrices each); 60 about 0.5 MiB.
    tight = design_with(short, {"simulation.t_final": 0.1, "simulation.max_memory_gib": 0.001})
    vary = {"plant.parameters.theta1": "uniform(1, 1.4)"}
    with pytest.raises(ScenarioError, match="300 planned runs need about"):
        sweep(tight, vary=vary, runs=300, chunk_size=10)
    counting = Counting()
    monkeypatch.setattr(executors, "run_parts", counting)
    out = tmp_path / "big.csv"
    sweep(tight, vary=vary, runs=300, jobs=1, chunk_size=10, out=out, keep_rows=False)
    assert counting.runs == 300
    roomy = design_with(short, {"simulation.t_final": 0.1})
    whole = sweep(roomy, vary=vary, runs=300, jobs=1).to_csv()
    assert out.read_text() == whole  # runs prepared again past the kept ones are the same


# --- a killed process ------------------------------------------------------------------------


@pytest.mark.slow
def test_a_killed_sweep_resumes_to_the_uninterrupted_file(tmp_path, monkeypatch):
    out = tmp_path / "mc.csv"
    argv = ["sweep", "--vary", "plant.parameters.theta1=uniform(1,1.4)", "--runs", "1000"]
    argv += ["--seed", "4", "--jobs", "1", "--chunk-size", "25", "--quiet"]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    journal = tmp_path / "mc.csv.partial.json"
    process = subprocess.Popen(
        [sys.executable, "-m", "mrac_analysis", *argv, "--out", str(out)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        with hang_guard():
            rows = 0
            while rows == 0 and process.poll() is None:
                time.sleep(0.05)
                if journal.exists():
                    rows = json.loads(journal.read_text() or "{}").get("rows", 0)
        assert process.poll() is None, "the sweep ended before it could be killed"
        process.send_signal(signal.SIGKILL)
    finally:
        process.wait()
    assert not out.exists()
    done = json.loads(journal.read_text())["rows"]
    assert 0 < done < 1000
    counting = Counting()
    monkeypatch.setattr(executors, "run_parts", counting)
    assert main([*argv, "--out", str(out), "--resume"]) == 0
    assert counting.runs == 1000 - done
    monkeypatch.setattr(executors, "run_parts", REAL_RUN_PARTS)
    assert main([*argv, "--out", str(tmp_path / "whole.csv")]) == 0
    assert out.read_bytes() == (tmp_path / "whole.csv").read_bytes()


# --- the progress bar ------------------------------------------------------------------------


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar_only_on_a_terminal(tmp_path, monkeypatch, capsys):
    pytest.importorskip("tqdm")
    argv = ["sweep", "--grid", "simulation.t_final=0.2", "--grid", "adaptation.gamma=2,4,8"]
    argv += ["--jobs", "1", "--chunk-size", "1", "--out", str(tmp_path / "g.csv")]
    assert main(argv) == 0
    assert capsys.readouterr().err == ""  # stderr is not a terminal under pytest
    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    assert main(argv) == 0
    assert "sweep: 100%" in terminal.getvalue() and "3/3" in terminal.getvalue()
    quiet = _Terminal()
    monkeypatch.setattr(sys, "stderr", quiet)
    assert main([*argv, "--quiet"]) == 0
    assert quiet.getvalue() == ""
