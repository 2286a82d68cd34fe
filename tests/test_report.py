"""The lesson report: files, PDF pages and text, CSV/JSON contents, atomic writes, exit codes.

The report is built once per module on the lesson scenario with a 10 s horizon (and a 40 s
robust-variants scenario); one full-length run is marked slow.
"""

from __future__ import annotations

import csv
import json
import math
import re
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import mrac_analysis as ma
from mrac_analysis.cli import main
from mrac_analysis.exceptions import NonFiniteSimulationError, ScenarioError
from mrac_analysis.experiments import excitation_study, gain_sweep
from mrac_analysis.experiments.sample_period import SamplePeriodStudy
from mrac_analysis.report import (
    REPORT_FILES,
    SUMMARY_COLUMNS,
    ExperimentsConfig,
    build_report,
    experiments_config,
    parse_experiments,
    staging,
    typeset,
)
from mrac_analysis.report import build as build_module
from mrac_analysis.report.pages import gain_sweep as gain_sweep_pages
from mrac_analysis.report.pages import nominal as nominal_pages
from mrac_analysis.report.pages import title as title_pages
from mrac_analysis.scenario import design_with, scenario_text

SHORT = 10.0
ISSUE_COLUMNS = (
    "experiment",
    "run",
    "law",
    "gamma",
    "dt",
    "peak_tracking_error",
    "final_tracking_error",
    "rms_tracking_error",
    "final_parameter_error",
    "pe_alpha",
    "peak_control",
    "max_theta_hat_norm",
    "drift_rate",
    "status",
)
SECTION_TITLES = (
    "Model-reference adaptive control report",
    "Certificates",
    "Tracking",
    "Parameters",
    "Tracking against parameter convergence",
    "Problem 7: adaptation-gain sweep",
    "Problem 5: zero command",
    "Sample-period study",
    "Robust adaptive-law variants",
    "Lesson companion: problems 1-4",
    "Lesson companion: problems 5-7",
    "Parameter convergence without PE",
    "Margins before hardware",
)
DIVERGING_GAMMA = 1e9  # RK4 at dt = 1e-3 leaves its stability region within a few steps


@pytest.fixture(scope="module")
def short_design(lesson: ma.Design) -> ma.Design:
    return design_with(lesson, {"simulation.t_final": SHORT})


@pytest.fixture(scope="module")
def short_variants(tmp_path_factory: pytest.TempPathFactory) -> Path:
    text, _ = scenario_text("robust-variants")
    assert "t_final = 400.0" in text
    path = tmp_path_factory.mktemp("scenarios") / "robust-variants-40s.toml"
    path.write_text(text.replace("t_final = 400.0", "t_final = 40.0"))
    return path


@pytest.fixture(scope="module")
def config(short_variants: Path) -> ExperimentsConfig:
    return ExperimentsConfig(variants_scenario=str(short_variants))


@pytest.fixture(scope="module")
def report(
    short_design: ma.Design, config: ExperimentsConfig, tmp_path_factory: pytest.TempPathFactory
) -> Any:
    out = tmp_path_factory.mktemp("report") / "lesson"
    return build_report(short_design, out, experiments=config)


def _pypdf() -> Any:
    """The optional ``pypdf``, or a skip of only the test that reads a PDF's text."""
    return pytest.importorskip("pypdf")


def _pdf_text(path: Path) -> list[str]:
    reader = _pypdf().PdfReader(str(path))
    return [page.extract_text() or "" for page in reader.pages]


def _read_csv(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with path.open(newline="") as handle:
        reader = csv.DictReader(handle)
        return list(reader.fieldnames or []), list(reader)


def _close(text: str, value: float) -> bool:
    if text in ("", "nan"):
        return math.isnan(value)
    return math.isclose(float(text), value, rel_tol=1e-13, abs_tol=1e-300)


def _snapshot(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir()) if p.is_file()}


def _leftovers(out: Path) -> list[Path]:
    """Staging left by a run: versions ``.current`` does not point to, temporary links, and the
    ``.OUT.tmp-*`` directories of older versions beside OUT."""
    current = (out / ".current").readlink().name if (out / ".current").is_symlink() else None
    inside = [] if not out.is_dir() else [p for p in out.iterdir() if p.name != current]
    return sorted(
        [p for p in inside if p.name.startswith((".v-", ".link-", ".tmp-"))]
        + list(out.parent.glob(f".{out.name}.tmp-*"))
    )


# --------------------------------------------------------------------------- the report


def test_report_writes_the_four_files_and_no_temporary_ones(report: Any) -> None:
    out = report.out_dir
    assert sorted(report.files) == sorted(REPORT_FILES)
    for name in REPORT_FILES:
        assert (out / name).is_file() and (out / name).stat().st_size > 0
        assert (out / name).stat().st_mode & 0o044, f"{name} is not readable by others"
    assert _leftovers(out) == []
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]
    assert "report.pdf" in str(report) and str(out) in str(report)


def test_pdf_has_the_pages_and_a_real_text_layer(report: Any) -> None:
    pages = _pdf_text(report.out_dir / "report.pdf")
    assert len(pages) == len(SECTION_TITLES) == len(report.pages)
    for text, title in zip(pages, SECTION_TITLES, strict=True):
        assert title in text
    assert "29/24" in pages[1] and "5/24" in pages[1] and "1/8" in pages[1]
    design = report.results.design
    assert design.scenario_hash[:32] in pages[0] and design.scenario_hash[32:] in pages[0]
    assert "numpy" in pages[0] and "matplotlib" in pages[0]
    assert "Observed orders of convergence" in pages[7]


def test_pdf_metadata_has_no_creation_date(report: Any) -> None:
    info = _pypdf().PdfReader(str(report.out_dir / "report.pdf")).metadata
    assert info is not None
    assert "/CreationDate" not in info
    assert info.title == f"MRAC report: {report.results.design.name}"


def test_summary_csv_has_the_issue_columns_and_one_row_per_run(report: Any) -> None:
    columns, rows = _read_csv(report.out_dir / "summary.csv")
    assert tuple(columns) == SUMMARY_COLUMNS
    assert set(ISSUE_COLUMNS) <= set(columns)
    experiments = [row["experiment"] for row in rows]
    tables = report.results.tables
    expected = ["nominal"] + [
        name
        for name in ("gain_sweep", "excitation", "sample_period", "variants")
        for _ in tables[name].rows
    ]
    assert experiments == expected
    assert all(row["status"] for row in rows)


def test_summary_numbers_agree_with_the_library(report: Any, short_design: ma.Design) -> None:
    _, rows = _read_csv(report.out_dir / "summary.csv")
    nominal = rows[0]
    metrics = ma.simulate(short_design).metrics().to_dict()
    for name, value in metrics.items():
        assert _close(nominal[name], value), name
    certificates = ma.certify(short_design)
    assert _close(nominal["pe_alpha"], certificates.excitation.alpha)
    assert nominal["gamma"] == "8 8" and nominal["law"] == "gradient"

    sweep = gain_sweep(short_design, keep_trajectories=False)
    sweep_rows = [row for row in rows if row["experiment"] == "gain_sweep"]
    assert [row["run"] for row in sweep_rows] == ["diag(2, 2)", "diag(8, 8)", "diag(30, 30)"]
    for text_row, row in zip(sweep_rows, sweep.rows, strict=True):
        for name in ("peak_tracking_error", "final_tracking_error", "peak_control"):
            assert _close(text_row[name], row[name]), name
    # Gamma = diag(8, 8) of the sweep is the nominal run.
    assert _close(sweep_rows[1]["final_tracking_error"], metrics["final_tracking_error"])

    study = excitation_study(short_design, keep_trajectories=False)
    excitation_rows = [row for row in rows if row["experiment"] == "excitation"]
    for text_row, row in zip(excitation_rows, study.rows, strict=True):
        assert _close(text_row["pe_alpha"], row["pe_alpha"])
        assert text_row["persistently_exciting"] == str(row["persistently_exciting"]).lower()


def test_trajectory_csv_is_the_nominal_run(report: Any, short_design: ma.Design) -> None:
    text = (report.out_dir / "trajectory.csv").read_text()
    assert text == ma.simulate(short_design).to_csv()
    assert text.splitlines()[0] == "t,x1,x2,xm1,xm2,e1,e2,theta_hat1,theta_hat2,u"


def test_certificates_json_is_certify_json(report: Any, short_design: ma.Design) -> None:
    written = json.loads((report.out_dir / "certificates.json").read_text())
    expected = json.loads(json.dumps(ma.certify(short_design).to_dict(), allow_nan=False))
    assert written.keys() == expected.keys()
    written.pop("versions")
    expected.pop("versions")
    assert _nested_close(written, expected)
    assert written["lyapunov"]["P_exact"] == [["29/24", "1/8"], ["1/8", "5/24"]]


def _nested_close(a: Any, b: Any) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_nested_close(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_nested_close(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float):
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
    return bool(a == b)


def test_excitation_rows_show_tracking_without_parameter_convergence(report: Any) -> None:
    table = report.results.tables["excitation"]
    nominal, zero = table.rows
    assert nominal["persistently_exciting"] is True
    assert zero["persistently_exciting"] is False
    assert zero["final_tracking_error"] < 1e-3 < zero["final_parameter_error"]
    assert zero["weakest_parameter_error"] > 0.1
    assert set(table.meta["certificates"]) == {"nominal", "zero"}


def test_page_five_sentence_is_computed_from_the_results(report: Any) -> None:
    results = report.results
    zero = results.tables["excitation"].rows[1]
    sentence = nominal_pages.convergence_sentence(
        results.nominal, results.certificates.excitation, zero
    )
    final_e = results.nominal.tracking_error_norm[-1]
    assert f"{final_e:.3g}" in sentence
    assert f"{zero['final_parameter_error']:.3g}" in sentence
    pages = _pdf_text(report.out_dir / "report.pdf")
    assert f"{final_e:.3g}" in pages[4]


# --------------------------------------------------------------------------- bad input, failures


def test_failed_sweep_point_is_marked_in_summary_and_pdf(
    short_design: ma.Design, tmp_path: Path
) -> None:
    config = ExperimentsConfig(
        run=("nominal", "gain_sweep"), gammas=((8, 8), (DIVERGING_GAMMA, DIVERGING_GAMMA))
    )
    result = build_report(short_design, tmp_path / "out", experiments=config)
    _, rows = _read_csv(tmp_path / "out" / "summary.csv")
    failed = [row for row in rows if row["status"] != "ok"]
    assert len(failed) == 1 and failed[0]["experiment"] == "gain_sweep"
    assert failed[0]["status"].startswith("non-finite at t=")
    assert failed[0]["peak_tracking_error"] == "nan"
    pages = _pdf_text(tmp_path / "out" / "report.pdf")
    assert len(pages) == 6
    assert "non-finite" in pages[5]
    assert result.failed_runs and "gain_sweep/" in result.failed_runs[0]


def test_nominal_nonfinite_writes_nothing(short_design: ma.Design, tmp_path: Path) -> None:
    bad = design_with(short_design, {"adaptation.gamma": [DIVERGING_GAMMA] * 2})
    with pytest.raises(NonFiniteSimulationError, match="non-finite"):
        build_report(bad, tmp_path / "out", experiments=["gain_sweep"])
    assert not (tmp_path / "out").exists()
    assert _leftovers(tmp_path / "out") == []


def test_cli_nominal_nonfinite_exits_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text, _ = scenario_text("lesson-18-2")
    scenario = tmp_path / "diverging.toml"
    scenario.write_text(
        text.replace("gamma = [8, 8]", f"gamma = [{DIVERGING_GAMMA}, {DIVERGING_GAMMA}]").replace(
            "t_final = 20.0", f"t_final = {SHORT}"
        )
    )
    out = tmp_path / "out"
    code = main(["report", str(scenario), "--out", str(out), "--quiet"])
    assert code == 1
    assert "non-finite" in capsys.readouterr().err
    assert not (out / "report.pdf").exists()


def test_cli_unwritable_output_directory_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    for out in (blocker, blocker / "report"):
        code = main(["report", "--out", str(out), "--quiet", "--experiments", "gain_sweep"])
        assert code == 2
        assert str(out) in capsys.readouterr().err


def test_cli_read_only_directory_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import os

    if os.geteuid() == 0:
        pytest.skip("root can write into read-only directories")
    parent = tmp_path / "ro"
    parent.mkdir()
    parent.chmod(0o500)
    try:
        code = main(["report", "--out", str(parent / "out"), "--quiet"])
    finally:
        parent.chmod(0o700)
    assert code == 2
    assert str(parent / "out") in capsys.readouterr().err


def test_cli_unknown_experiment_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["report", "--out", str(tmp_path), "--quiet", "--experiments", "gain_swep"])
    assert code == 2
    assert "did you mean 'gain_sweep'" in capsys.readouterr().err


def test_interrupted_run_leaves_the_previous_report(
    short_design: ma.Design, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "out"
    config = ExperimentsConfig(run=("nominal", "gain_sweep"))
    build_report(short_design, out, experiments=config)
    before = _snapshot(out)

    def interrupted(*args: Any, **kwargs: Any) -> Any:
        raise KeyboardInterrupt

    monkeypatch.setattr(gain_sweep_pages, "gain_sweep_page", interrupted)
    changed = design_with(short_design, {"adaptation.gamma": [9, 9]})
    with pytest.raises(KeyboardInterrupt):
        build_report(changed, out, experiments=config)
    assert _snapshot(out) == before
    assert _leftovers(out) == []


def test_failure_while_writing_leaves_the_previous_report(
    short_design: ma.Design, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "out"
    config = ExperimentsConfig(run=("nominal",))
    build_report(short_design, out, experiments=config)
    before = _snapshot(out)

    def disk_full(*args: Any, **kwargs: Any) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(build_module, "write_text_atomically", disk_full)
    with pytest.raises(OSError, match="No space"):
        build_report(short_design, out, experiments=config)
    assert _snapshot(out) == before
    assert _leftovers(out) == []


def test_concurrent_runs_are_serialised_by_the_lock(tmp_path: Path) -> None:
    out = tmp_path / "out"
    entered = threading.Event()

    def second() -> None:
        with staging.locked(out):
            entered.set()

    with staging.locked(out):
        worker = threading.Thread(target=second)
        worker.start()
        time.sleep(0.3)
        assert not entered.is_set()
    worker.join(timeout=10)
    assert entered.is_set()
    assert list(out.iterdir()) == []  # the directory itself is locked: no lock file


def test_progress_reports_every_step(short_design: ma.Design, tmp_path: Path) -> None:
    calls: list[tuple[str, int, int]] = []
    build_report(
        short_design,
        tmp_path / "out",
        experiments=ExperimentsConfig(run=("nominal", "gain_sweep")),
        progress=lambda label, done, total: calls.append((label, done, total)),
    )
    done = [c[1] for c in calls]
    assert done == sorted(done)
    assert calls[-1][1] == calls[-1][2] == calls[0][2]
    assert any(label.startswith("page: ") for label, _, _ in calls)


# --------------------------------------------------------------------------- [experiments]


def test_experiments_table_defaults_to_everything() -> None:
    config = parse_experiments(None, n_parameters=2)
    assert config.run == (
        "nominal",
        "gain_sweep",
        "excitation",
        "sample_period",
        "variants",
        "companion",
        "concurrent_learning",
        "margins",
    )
    assert config.gammas == ((2, 2), (8, 8), (30, 30))
    assert dict(config.commands) == {"zero": "0"}


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"gain_sweep": {"gamas": [[2, 2]]}}, r"experiments\.gain_sweep\.gamas.*'gammas'"),
        ({"gain_sweep": {"gammas": [[2, 2], [8, -1]]}}, r"experiments\.gain_sweep\.gammas\[1\]"),
        ({"run": ["gain_sweep", "variant"]}, r"experiments\.run\[1\].*'variants'"),
        ({"excitaton": {}}, r"experiments\.excitaton.*'excitation'"),
        ({"excitation": {"pe_window": -1}}, r"experiments\.excitation\.pe_window"),
        ({"excitation": {"commands": {"nominal": "0"}}}, r"commands\.nominal"),
        ({"sample_period": {"dts": [1e-2, 0]}}, r"experiments\.sample_period\.dts\[1\]"),
        ({"variants": {"scenaro": "x"}}, r"experiments\.variants\.scenaro.*'scenario'"),
    ],
)
def test_experiments_table_errors_name_the_key(table: dict[str, Any], message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        parse_experiments(table, n_parameters=2)


STEP = r"experiments\.excitation\.commands\.step"


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ('run = ["nominal", "gain_swep"]', r"experiments\.run\[1\].*'gain_sweep'"),
        ("gain_sweep = { gammas = [[2, -2]] }", r"experiments\.gain_sweep\.gammas\[0\]"),
        ('excitation = { commands = { step = "x1" } }', rf"{STEP}: 'x1' uses the undeclared"),
        ('excitation = { commands = { step = "sin(" } }', rf"{STEP}: 'sin\(' is not a single"),
        ("excitation = { commands = { step = true } }", rf"{STEP}: expected an expression"),
        ("colour = 1", r"experiments\.colour: unknown key"),
    ],
)
def test_experiments_table_is_checked_when_the_scenario_loads(
    table: str, message: str, tmp_path: Path
) -> None:
    """Not only when a report runs: ``simulate`` and ``certify`` refuse the file too (exit 2)."""
    text, _ = scenario_text("lesson-18-2")
    path = tmp_path / "bad.toml"
    path.write_text(f"{text}\n[experiments]\n{table}\n")
    with pytest.raises(ScenarioError, match=f"^{re.escape(str(path))}: {message}"):
        ma.load_scenario(path)
    assert main(["certify", str(path)]) == 2


def test_a_valid_experiments_command_loads() -> None:
    text, _ = scenario_text("lesson-18-2")
    extra = '\n[experiments.excitation]\ncommands = { step = "1", two = 2 }\n'
    design = ma.load_scenario(text + extra)
    assert dict(experiments_config(design).commands) == {"step": "1", "two": "2"}


def test_experiments_table_accepts_the_variant_comparisons_own_keys() -> None:
    config = parse_experiments(
        {"variants": {"scenario": "robust-variants", "laws": ["gradient"], "sigma": {"sigma": 1}}},
        n_parameters=2,
    )
    assert config.variants_scenario == "robust-variants"
    assert dict(config.variants_options) == {"laws": ["gradient"], "sigma": {"sigma": 1}}


def test_scenario_experiments_table_selects_pages(lesson: ma.Design, tmp_path: Path) -> None:
    text, _ = scenario_text("lesson-18-2")
    text = text.replace("t_final = 20.0", f"t_final = {SHORT}")
    text += '\n[experiments]\nrun = ["excitation"]\n[experiments.excitation]\npe_window = 1.5\n'
    design = ma.load_scenario(text)
    result = build_report(design, tmp_path / "out")
    assert result.pages[-1] == "Problem 5: zero command"
    assert len(result.pages) == 6
    assert {row["pe_window"] for row in result.results.tables["excitation"].rows} == {1.5}


def test_bad_command_is_bad_input_before_anything_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text, _ = scenario_text("lesson-18-2")
    text += '\n[experiments.excitation]\ncommands = { bad = "sin(t" }\n'
    scenario = tmp_path / "bad.toml"
    scenario.write_text(text)
    out = tmp_path / "out"
    code = main(["report", str(scenario), "--out", str(out), "--quiet"])
    assert code == 2
    assert "experiments.excitation.commands.bad" in capsys.readouterr().err
    assert not out.exists()


def test_public_functions_reject_unknown_keywords(short_design: ma.Design) -> None:
    """Valid arguments plus one misspelt keyword: the TypeError must name that keyword (not a
    missing argument)."""
    with pytest.raises(TypeError, match="unexpected keyword argument 'gamma'"):
        gain_sweep(short_design, [[2, 2]], gamma=[[2, 2]])  # type: ignore[call-arg]
    with pytest.raises(TypeError, match="unexpected keyword argument 'command'"):
        excitation_study(short_design, commands={"zero": "0"}, command="0")  # type: ignore[call-arg]
    with pytest.raises(TypeError, match="unexpected keyword argument 'experiment'"):
        build_report(  # type: ignore[call-arg]
            short_design, "x", experiments=["nominal"], experiment=["nominal"]
        )


def test_gain_sweep_validates_gains(short_design: ma.Design) -> None:
    with pytest.raises(ScenarioError, match=r"gammas\[1\]"):
        gain_sweep(short_design, [[2, 2], [1, 2, 3]])
    with pytest.raises(ScenarioError, match="twice"):
        gain_sweep(short_design, [[2, 2], 2])


def test_a_broken_study_module_is_an_error_not_a_page(
    short_design: ma.Design, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """An ImportError from the package's own code (a broken or missing module) propagates: no
    "not available" page, no report."""

    def missing(*args: Any, **kwargs: Any) -> Any:
        raise ImportError("no module named sample_period", name="sample_period")

    monkeypatch.setattr(SamplePeriodStudy, "run", missing)
    with pytest.raises(ImportError, match="no module named sample_period"):
        build_report(
            short_design, tmp_path / "out", experiments=ExperimentsConfig(run=("sample_period",))
        )
    assert not (tmp_path / "out" / "report.pdf").exists()


# --------------------------------------------------------------------------- full length


@pytest.mark.slow
def test_full_lesson_report_is_complete_and_byte_stable(lesson: ma.Design, tmp_path: Path) -> None:
    first = build_report(lesson, tmp_path / "a")
    second = build_report(lesson, tmp_path / "b")
    assert first.pages == second.pages == SECTION_TITLES
    for name in REPORT_FILES:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    pages = _pdf_text(tmp_path / "a" / "report.pdf")
    assert "29/24" in pages[1]
    sample = first.results.tables["sample_period"].meta
    assert sample["rk4_order"] == pytest.approx(4.0, abs=0.3)
    assert sample["sampled_order"] == pytest.approx(1.0, abs=0.15)
    variants = {row["law"]: row for row in first.results.tables["variants"].rows}
    assert (
        variants["gradient"]["max_theta_hat_norm"]
        > 2 * variants["projection"]["max_theta_hat_norm"]
    )
    nominal = np.loadtxt(tmp_path / "a" / "trajectory.csv", delimiter=",", skiprows=1)
    assert nominal.shape == (20001, 10)
    # Ts = 1 s diverging is the sample-period study's result, not a failed run (issue 15).
    assert first.failed_runs == ()
    assert "result: sample_period/sampled Ts=1: diverges at Ts = 1 s, as the stability limit " in (
        str(first)
    )
    assert "failed run" not in str(first)


@pytest.mark.slow
def test_sigterm_leaves_the_previous_report_and_no_temporary_files(
    short_design: ma.Design, tmp_path: Path
) -> None:
    import signal
    import subprocess
    import sys

    out = tmp_path / "out"
    build_report(short_design, out, experiments=ExperimentsConfig(run=("nominal",)))
    before = _snapshot(out)
    process = subprocess.Popen(
        [sys.executable, "-m", "mrac_analysis", "report", "--out", str(out), "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while not _leftovers(out) and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert process.poll() is None, "the report finished before it could be terminated"
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 128 + signal.SIGTERM
    assert "terminated" in err
    assert _snapshot(out) == before
    assert _leftovers(out) == []


@pytest.mark.parametrize(
    ("known", "h_text"),
    [("", ""), (" + x1**3", r" - x_{1}^{3}")],
    ids=["lesson", "with-h"],
)
def test_title_page_control_law_keeps_the_lessons_order(
    lesson: ma.Design, known: str, h_text: str
) -> None:
    """The title page prints ``u = kx^T x + kr r - h(x) - thetahat^T phi(x)`` (section 3) in that
    order, not sympy's term order (``4 r - ... - 4 x1 - 3 x2``). The expected text is written
    from the lesson's numbers (kx = [-4, -3], kr = 4, phi = [sin x1, x1 x2]) and a known
    ``h = x1^3`` added to the plant, not from the code that orders the terms."""
    import sympy

    design = design_with(
        lesson,
        {
            "simulation.t_final": 2.0,
            "plant.equations": ["x2", f"theta1*sin(x1) + theta2*x1*x2{known} + u"],
        },
    )
    # The certificates of the lesson itself: same Am and Q, so the same P, and no kernel to
    # compile for the plant with h (the page's control law does not depend on them).
    certificates = ma.certify(design_with(lesson, {"simulation.t_final": 2.0}))
    figure = title_pages.title_page(design, certificates, {})
    laws = [t.get_text() for t in figure.texts if t.get_text().startswith("$u = ")]
    assert laws == [
        r"$u = -4 x_{1} - 3 x_{2} + 4 r"
        + h_text
        + r" - \hat{\theta}_{1} \sin{\left(x_{1} \right)} - \hat{\theta}_{2} x_{1} x_{2}$"
    ]
    law = design.control_law()
    symbol = {s.name: s for s in law.free_symbols}  # the scenario's symbols carry assumptions
    x1, x2, r, t1, t2 = (symbol[n] for n in ("x1", "x2", "r", "theta1_hat", "theta2_hat"))
    expected = -4 * x1 - 3 * x2 + 4 * r - t1 * sympy.sin(x1) - t2 * x1 * x2
    if known:
        expected -= x1**3
    assert sympy.expand(law - expected) == 0
    assert typeset.ordered_sum((), {}) == "0"


def test_experiments_config_takes_the_registered_studies_fields() -> None:
    """The fields are the studies' options (a misspelt one is refused, naming it); a copy, a
    pickle and a replace keep what was given; unset fields read as the study's default."""
    import pickle

    with pytest.raises(TypeError, match=r"unexpected keyword argument 'gamas'.*gammas"):
        ExperimentsConfig(gamas=((2, 2),))
    config = ExperimentsConfig(run=("nominal", "gain_sweep"), gammas=((3, 3),))
    assert pickle.loads(pickle.dumps(config)) == config
    assert config.replace(dts=(1e-2, 1e-3)).gammas == ((3, 3),)
    assert config.replace(run=("nominal",)).run == ("nominal",)
    assert config.dts == (1e-2, 5e-3, 2e-3, 1e-3, 5e-4) and config.pe_window is None
    assert config != ExperimentsConfig(run=("nominal", "gain_sweep"))
    with pytest.raises(AttributeError):
        config.gammas = ()  # type: ignore[misc]
