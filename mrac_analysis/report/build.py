"""Run the report's experiments, render the pages and write every file atomically.

:func:`build_report` is the report as one call::

    from mrac_analysis import load_scenario
    from mrac_analysis.report import build_report
    result = build_report(load_scenario(), "reports/lesson-18-2")
    print(result)                         # what was written where

It runs the nominal simulation, the certificates and the experiments selected by the scenario's
``[experiments]`` table (:mod:`mrac_analysis.experiments.config`), then renders what they returned —
the report computes nothing of its own.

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
import copy
import errno
import fcntl
import hashlib
import json
import os
import re
import secrets
import shutil
import stat
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..certificates import CertificateSet, certify
from ..certificates.bundle import software_versions
from ..design import Design
from ..exceptions import MRACError, ScenarioError
from ..experiments.config import (
    DEFAULT_VARIANTS_SCENARIO,
    EXPERIMENTS,
    ExperimentsConfig,
    experiments_config,
    select_experiments,
)
from ..experiments.excitation import excitation_study
from ..experiments.gain_sweep import gain_sweep
from ..experiments.table import RunTable
from ..io import directory_for_name, write_text_atomically
from ..scenario import design_from_document, design_with, load_scenario
from ..simulation import Trajectory, simulate
from ..simulation.precompile import Precompilation, precompile
from . import figures
from .pdf import pdf_metadata, write_pdf
from .progress import Progress, TerminalProgress
from .tables import summary_table

__all__ = [
    "REPORT_FILES",
    "ReportResult",
    "ReportResults",
    "build_report",
    "report_contents",
    "run_experiments",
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
_VERSION = re.compile(r"\.v-[0-9a-f]{8}")
_LINK = re.compile(r"\.link-[0-9a-f]{8}")


@dataclass(frozen=True)
class ReportResults:
    """Everything the report renders: computed by the library, not by the report.

    Attributes
    ----------
    design : Design
    config : ExperimentsConfig
    nominal : Trajectory
        The nominal run (``trajectory.csv``).
    nominal_row : dict
        Its summary row (metrics of :meth:`Trajectory.metrics` and the PE ``alpha``).
    certificates : CertificateSet
        ``certify(design, trajectory=nominal)`` (``certificates.json``).
    tables : dict of str to RunTable
        The experiments' tables by experiment name.
    unavailable : dict of str to str
        Selected experiments that produced no table, with the reason.
    variants_design : Design or None
        The scenario the variants comparison ran on.
    versions : dict of str to str
        Software versions.
    timings : dict of str to float
        Wall time of each stage in seconds.
    """

    design: Design
    config: ExperimentsConfig
    nominal: Trajectory
    nominal_row: Mapping[str, Any]
    certificates: CertificateSet
    tables: Mapping[str, RunTable]
    unavailable: Mapping[str, str]
    variants_design: Design | None
    versions: Mapping[str, str]
    timings: Mapping[str, float] = field(default_factory=dict)

    def summary(self) -> RunTable:
        """``summary.csv``: the nominal row, then every experiment's rows, in report order."""
        parts: list[tuple[str, RunTable]] = [
            (
                "nominal",
                RunTable(name="nominal", columns=tuple(self.nominal_row), rows=(self.nominal_row,)),
            )
        ]
        parts += [(name, self.tables[name]) for name in EXPERIMENTS if name in self.tables]
        base = _labels(self.design)
        defaults: dict[str, dict[str, Any]] = {name: dict(base) for name in EXPERIMENTS}
        if self.variants_design is not None:
            defaults["variants"] = _labels(self.variants_design)
        return summary_table(parts, defaults=defaults)

    @property
    def failed_runs(self) -> tuple[str, ...]:
        """``"experiment/run: status"`` of every run that did not finish."""
        return tuple(
            f"{name}/{row.get('run')}: {row.get('status')}"
            for name, table in self.tables.items()
            for row in table.rows
            if row.get("status") != "ok"
        )


@dataclass(frozen=True)
class ReportResult:
    """What :func:`build_report` wrote.

    Attributes
    ----------
    out_dir : Path
    files : dict of str to Path
        ``report.pdf``, ``trajectory.csv``, ``summary.csv``, ``certificates.json``.
    pages : tuple of str
        Titles of the PDF's pages, in order.
    results : ReportResults
        What was rendered.
    summary : RunTable
        The rows of ``summary.csv``.
    timings : dict of str to float
        Wall time per stage (seconds), including rendering and writing.
    """

    out_dir: Path
    files: Mapping[str, Path]
    pages: tuple[str, ...]
    results: ReportResults
    summary: RunTable
    timings: Mapping[str, float]

    @property
    def failed_runs(self) -> tuple[str, ...]:
        """Runs marked failed in ``summary.csv`` and the PDF."""
        return self.results.failed_runs

    def __str__(self) -> str:
        descriptions = {
            "report.pdf": f"{len(self.pages)} pages",
            "trajectory.csv": f"nominal run, {len(self.results.nominal)} samples",
            "summary.csv": f"{len(self.summary)} runs",
            "certificates.json": "same content as certify --json",
        }
        lines = [f"Wrote the report of {self.results.design.name} to {self.out_dir}/:"]
        lines += [f"  {name:<18} {descriptions.get(name, '')}" for name in self.files]
        for failed in self.failed_runs:
            lines.append(f"  failed run: {failed}")
        for name, reason in self.results.unavailable.items():
            lines.append(f"  not available: {name}: {reason}")
        return "\n".join(lines)


def _diagonal(matrix: Any) -> list[float]:
    return [float(v) for v in np.diag(matrix)]


def _command_text(design: Design) -> str:
    return str(design.document.get("command", {}).get("r", design.reference.command))


def _labels(design: Design) -> dict[str, Any]:
    """Summary cells a study's rows may leave out, when they are the design's own settings."""
    return {
        "scenario": design.name,
        "law": design.law.name,
        "gamma": _diagonal(design.gamma),
        "dt": design.simulation.dt,
        "command": _command_text(design),
        "method": design.simulation.method,
    }


# --------------------------------------------------------------------------- experiments


def _variants_design(design: Design, config: ExperimentsConfig) -> Design | None:
    """The scenario of the variants comparison (None when unavailable by default).

    The scenario's own ``[experiments.variants]`` comparison keys (``laws``, per-law options)
    make the report compare laws on the scenario itself; otherwise ``scenario`` (default
    ``robust-variants``) names the one to load.
    """
    explicit = config.variants_scenario is not None
    if config.variants_options and not explicit:
        return design
    name = config.variants_scenario or DEFAULT_VARIANTS_SCENARIO
    if name == design.name:
        if not explicit:
            return design
        document = copy.deepcopy(design.document)
        document["experiments"]["variants"].pop("scenario", None)
        return design_from_document(document, origin=f"{design.name} (variants)")
    try:
        return load_scenario(name)
    except ScenarioError:
        if explicit or name != DEFAULT_VARIANTS_SCENARIO:
            raise
        return None


def _preflight(design: Design, config: ExperimentsConfig, selected: Sequence[str]) -> Design | None:
    """Check the settings that need the design before anything runs; return the variants design.

    Bad input should cost nothing: the excitation commands are parsed and the variant
    comparison's laws built here, so their errors come before the first simulation.
    """
    if "excitation" in selected:
        for name, text in config.commands.items():
            try:
                design_with(design, {"command.r": text})
            except ScenarioError as exc:
                raise ScenarioError(f"experiments.excitation.commands.{name}: {exc}") from None
    if "variants" not in selected:
        return None
    variants = _variants_design(design, config)
    if variants is not None:
        from ..experiments.variants import resolve_laws

        resolve_laws(variants)
    return variants


def _run_sample_period(design: Design, config: ExperimentsConfig) -> RunTable:
    from ..experiments.sample_period import sample_period_study

    return sample_period_study(design, dts=config.dts)


def _run_variants(design: Design | None, background: Precompilation) -> RunTable:
    if design is None:
        raise LookupError(f"the built-in scenario {DEFAULT_VARIANTS_SCENARIO!r} is not installed")
    from ..experiments.variants import variant_comparison

    background.wait()
    return variant_comparison(design)


def _later_designs(
    design: Design, config: ExperimentsConfig, selected: Sequence[str], variants: Design | None
) -> list[Design]:
    """The designs with kernels of their own that the later studies will run: the sampled
    estimator of the sample-period study, the excitation commands, the variants' laws (the
    gain sweep and the RK4 half of the sample-period study share the nominal kernel)."""
    designs = []
    if "sample_period" in selected and design.simulation.method != "sampled":
        sampled = {"simulation.method": "sampled", "simulation.sample_period": design.simulation.dt}
        with contextlib.suppress(ScenarioError):  # the study reports why it does not apply
            designs.append(design_with(design, sampled))
    if "excitation" in selected:
        designs += [design_with(design, {"command.r": text}) for text in config.commands.values()]
    if "variants" in selected and variants is not None:
        from ..experiments.variants import resolve_laws, variant_design

        designs += [variant_design(variants, law) for law in resolve_laws(variants)]
    return designs


def _nominal_row(design: Design, trajectory: Trajectory, alpha: float) -> dict[str, Any]:
    row: dict[str, Any] = {"experiment": "nominal", "run": "nominal", **_labels(design)}
    row.update(trajectory.metrics().to_dict())
    row["pe_alpha"] = alpha
    row["status"] = "ok"
    return row


def run_experiments(
    design: Design,
    *,
    experiments: Sequence[str] | ExperimentsConfig | None = None,
    progress: Progress | None = None,
    extra_steps: int = 0,
) -> ReportResults:
    """Run the nominal simulation, the certificates and the selected experiments.

    Parameters
    ----------
    design : Design
    experiments : sequence of str or ExperimentsConfig, optional
        Experiment names (overriding the scenario's ``[experiments] run``, other settings still
        from the scenario) or a full configuration. Default: the scenario's ``[experiments]``.
    progress : callable, optional
        ``progress(label, done, total)`` before each step.
    extra_steps : int
        Steps the caller will report after these (rendering), for the progress total.

    Raises
    ------
    NonFiniteSimulationError
        If the nominal run fails: there is nothing to report.
    ScenarioError
        For an invalid ``[experiments]`` table or experiment name.
    """
    config = _config(design, experiments)
    selected = [name for name in config.run if name != "nominal"]
    total = 2 + len(selected) + extra_steps
    done = 0
    timings: dict[str, float] = {}

    def step(label: str) -> None:
        if progress is not None:
            progress(label, done, total)

    variants_design = _preflight(design, config, selected)
    # The kernels of the later studies compile in other processes while this one runs the
    # nominal run and the first studies (a first report needs eight kernels, ~3 s each).
    background = precompile(_later_designs(design, config, selected, variants_design))
    with background:  # a failure stops the workers; success waits for them
        step("nominal run")
        start = time.perf_counter()
        nominal = simulate(design)
        timings["nominal"] = time.perf_counter() - start
        done += 1
        step("certificates")
        start = time.perf_counter()
        certificates = certify(design, trajectory=nominal)
        timings["certificates"] = time.perf_counter() - start
        done += 1

        runners: dict[str, Callable[[], RunTable]] = {
            "gain_sweep": lambda: gain_sweep(design, config.gammas),
            "excitation": lambda: excitation_study(
                design, commands=config.commands, pe_window=config.pe_window
            ),
            "sample_period": lambda: _run_sample_period(design, config),
            "variants": lambda: _run_variants(variants_design, background),
        }
        tables: dict[str, RunTable] = {}
        unavailable: dict[str, str] = {}
        for name in selected:
            step(name.replace("_", " "))
            start = time.perf_counter()
            # No ImportError here: a broken module of the package is an error, and an optional
            # third-party package fails with its install command (``_optional.optional_import``).
            try:
                tables[name] = runners[name]()
            except ScenarioError as exc:
                # Settings validated above; what is left is a study that does not fit this
                # scenario (e.g. steps that do not divide t_final): a page saying why.
                unavailable[name] = f"the study does not apply to this scenario: {exc}"
            except (MRACError, LookupError, ValueError, ArithmeticError) as exc:
                unavailable[name] = f"{type(exc).__name__}: {exc}"
            timings[name] = time.perf_counter() - start
            done += 1
    return ReportResults(
        design=design,
        config=config,
        nominal=nominal,
        nominal_row=_nominal_row(design, nominal, certificates.excitation.alpha),
        certificates=certificates,
        tables=tables,
        unavailable=unavailable,
        variants_design=variants_design,
        versions=software_versions(),
        timings=timings,
    )


def _config(
    design: Design, experiments: Sequence[str] | ExperimentsConfig | None
) -> ExperimentsConfig:
    if isinstance(experiments, ExperimentsConfig):
        return experiments
    config = experiments_config(design)
    if experiments is None:
        return config
    run = select_experiments(list(experiments), key="experiments")
    return ExperimentsConfig(**{**config.__dict__, "run": run})


# --------------------------------------------------------------------------- pages


def report_pages(results: ReportResults) -> list[tuple[str, Callable[[], Any]]]:
    """``(title, make_figure)`` for every page, in order (figures are drawn lazily)."""
    design = results.design
    certificates = results.certificates
    nominal = results.nominal
    titles = figures.PAGE_TITLES
    excitation_table = results.tables.get("excitation")
    zero_row = None
    if excitation_table is not None:
        zero_row = next((r for r in excitation_table.rows if r.get("run") == "zero"), None)

    def experiment_page(name: str) -> Callable[[], Any]:
        table = results.tables.get(name)
        if table is None:
            reason = results.unavailable.get(name, "the experiment was not run")
            return lambda: figures.unavailable_page(name, reason)
        if name == "gain_sweep":
            return lambda: figures.gain_sweep_page(table)
        if name == "excitation":
            return lambda: figures.zero_command_page(table)
        if name == "sample_period":
            return lambda: figures.sample_period_page(table)
        scenario = "" if results.variants_design is None else results.variants_design.name
        return lambda: figures.variants_page(table, scenario=scenario)

    pages: list[tuple[str, Callable[[], Any]]] = [
        ("certificates", lambda: figures.certificates_page(certificates)),
        ("tracking", lambda: figures.tracking_page(nominal)),
        ("parameters", lambda: figures.parameters_page(nominal, certificates.decrease)),
        (
            "convergence",
            lambda: figures.convergence_page(nominal, certificates.excitation, zero_row),
        ),
    ]
    pages += [(name, experiment_page(name)) for name in results.config.run if name != "nominal"]
    all_titles = [titles["title"], *(titles[key] for key, _ in pages)]
    title = (
        "title",
        lambda: figures.title_page(
            design,
            certificates,
            results.versions,
            experiments=results.config.run,
            pages=all_titles,
        ),
    )
    return [(titles[key], make) for key, make in [title, *pages]]


# --------------------------------------------------------------------------- output


@contextlib.contextmanager
def _locked(out_dir: Path) -> Iterator[None]:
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


def _as_users(exc: OSError, out_dir: Path) -> OSError:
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
    if path.parent.parent == out_dir and _VERSION.fullmatch(path.parent.name):
        name = path.name if path.name in REPORT_FILES else None
        return OSError(exc.errno, exc.strerror, str(out_dir / name) if name else str(out_dir))
    return exc


def _check_directory(out_dir: Path) -> None:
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


def _current_version(out_dir: Path) -> str | None:
    """The ``.v-*`` directory ``OUT/.current`` points to, if it is one of ours."""
    try:
        target = os.readlink(out_dir / CURRENT_NAME)
    except OSError:
        return None
    return target if _VERSION.fullmatch(target) else None


def _new_version(out_dir: Path) -> Path:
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
    if _current_version(out_dir) is None:
        version = _new_version(out_dir)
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


def _switch(out_dir: Path, version: Path) -> None:
    """Install the complete report in ``version``: the one rename that changes what OUT shows."""
    for name in REPORT_FILES:
        _fsync(version / name)
    _fsync(version)
    _adopt_plain_files(out_dir)
    _point(out_dir, CURRENT_NAME, version.name)
    _fsync(out_dir)


def _remove_stale(out_dir: Path) -> None:
    """Remove what killed runs left: ``.v-*`` directories ``.current`` does not point to and
    temporary links. Called with the lock held, so no live run of ours is writing them."""
    current = _current_version(out_dir)
    with os.scandir(out_dir) as entries:
        for entry in entries:
            if entry.name == current:
                continue
            if _VERSION.fullmatch(entry.name) and entry.is_dir(follow_symlinks=False):
                shutil.rmtree(entry.path, ignore_errors=True)
            elif _LINK.fullmatch(entry.name) and entry.is_symlink():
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


def build_report(
    design: Design,
    out_dir: str | os.PathLike[str] | None = None,
    *,
    experiments: Sequence[str] | ExperimentsConfig | None = None,
    quiet: bool = True,
    progress: Progress | None = None,
) -> ReportResult:
    """Write ``report.pdf``, ``trajectory.csv``, ``summary.csv`` and ``certificates.json``.

    Parameters
    ----------
    design : Design
        The scenario to report on (the lesson scenario gives the lesson report).
    out_dir : path, optional
        Directory to write into (created if needed); default ``reports/<design name>``
        (:func:`~mrac_analysis.io.directory_for_name`: a name that is not one plain directory
        name is refused). The four names in it are links into a version directory
        (``.current/``), and the new report replaces the previous one in a single rename once
        every new file is complete.
    experiments : sequence of str or ExperimentsConfig, optional
        Which experiments to run (see :func:`run_experiments`); default: the scenario's
        ``[experiments]`` table, which defaults to all of them.
    quiet : bool, default True
        When False and ``progress`` is None, show a progress bar on stderr if it is a terminal.
    progress : callable, optional
        ``progress(label, done, total)`` before each step (experiments, pages, writing).

    Returns
    -------
    ReportResult

    Raises
    ------
    NonFiniteSimulationError
        The nominal run failed; nothing is written.
    ScenarioError
        Invalid ``[experiments]`` settings, or no ``out_dir`` and a name that cannot be a
        directory name; nothing is written.
    OSError
        ``out_dir`` cannot be created or written (``NotADirectoryError``, ``PermissionError``,
        ...; ``filename`` names ``out_dir`` or the report file at fault). Checked before the
        experiments run where it can be (a read-only directory), else after (a full disk),
        leaving the previous report in either case.
    """
    out = Path(out_dir) if out_dir is not None else directory_for_name(design.name)
    _check_directory(out)
    if progress is None and not quiet:
        with TerminalProgress() as bar:
            return build_report(design, out, experiments=experiments, progress=bar)
    config = _config(design, experiments)
    n_pages = 5 + len([name for name in config.run if name != "nominal"])
    created = not out.exists()
    with _locked(out):
        _remove_stale(out)
        staging = _new_version(out)
        try:
            results = run_experiments(
                design, experiments=config, progress=progress, extra_steps=n_pages + 1
            )
            done = 2 + len(results.tables) + len(results.unavailable)
            total = done + n_pages + 1
            timings = dict(results.timings)

            pages = report_pages(results)
            labels = iter([f"page: {title}" for title, _ in pages[1:]])

            def on_page(title: str) -> None:
                nonlocal done
                done += 1
                if progress is not None:
                    progress(next(labels, "writing files"), done, total)

            if progress is not None:
                progress(f"page: {pages[0][0]}", done, total)
            start = time.perf_counter()
            titles = write_pdf(
                staging / "report.pdf",
                pages,
                metadata=pdf_metadata(
                    f"MRAC report: {design.name}",
                    design.title or design.name,
                    f"mrac-analysis; scenario hash {design.scenario_hash}",
                ),
                footer=(
                    f"mrac-analysis report · {design.name} · scenario {design.scenario_hash[:12]}"
                ),
                on_page=on_page,
            )
            timings["pdf"] = time.perf_counter() - start
            start = time.perf_counter()
            summary = results.summary()
            results.nominal.to_csv(staging / "trajectory.csv")
            summary.to_csv(staging / "summary.csv")
            document = json.dumps(results.certificates.to_dict(), indent=2, allow_nan=False)
            write_text_atomically(staging / "certificates.json", document + "\n")
            _switch(out, staging)
            files = {name: out / name for name in REPORT_FILES}
            timings["write"] = time.perf_counter() - start
            if progress is not None:
                progress("done", total, total)
        except OSError as exc:
            raise _as_users(exc, out) from exc
        finally:
            # What decides is what .current shows, not how far this code got: an interrupt
            # just after the switch must not delete the report it installed.
            installed = _current_version(out) == staging.name
            _remove_stale(out)  # the staging unless installed, or a half-adopted old report
            if not installed and created:
                _remove_if_empty(out)
    return ReportResult(
        out_dir=out,
        files=files,
        pages=tuple(titles),
        results=results,
        summary=summary,
        timings=timings,
    )


def _remove_if_empty(out_dir: Path) -> None:
    """Undo creating ``out_dir`` for a run that wrote nothing (while still holding the lock)."""
    with contextlib.suppress(OSError):
        out_dir.rmdir()
