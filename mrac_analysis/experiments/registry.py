"""Studies are objects in a registry: the report, the ``[experiments]`` schema and the summary
all iterate over it, in registration order.

A study declares everything the rest of the package needs to know about it:

- ``name`` (its key in ``[experiments] run`` and its sub-table ``[experiments.<name>]``) and
  ``title``;
- ``options``: the keys of its sub-table, each with a default and a validator
  (:class:`Option`), read into :class:`~mrac_analysis.experiments.config.ExperimentsConfig`;
- :meth:`Study.prepare` (checks that need the design, before anything runs),
  :meth:`Study.designs` (the designs with kernels of their own, compiled in the background while
  the report runs the nominal simulation) and :meth:`Study.run` (its :class:`RunTable`);
- ``pages``: its report pages (:class:`Page`: key, title, drawing function);
- ``summary_columns``: the columns its rows add to ``summary.csv``, and
  :meth:`Study.summary_design` (whose settings fill the cells its rows leave out).

A new study is one file with a :class:`Study` subclass and one call, ``register_study(MyStudy())``
(the built-in ones are registered, in report order, by :mod:`mrac_analysis.experiments`). This
module imports nothing of the package above the file format's rules, so the scenario loader can
check ``[experiments]`` against the registry.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from ..scenario_source import DEFAULT_SCENARIO

if TYPE_CHECKING:
    from ..certificates import CertificateSet
    from ..control_process import ControlProcess
    from ..design import Design, SimulationSettings
    from ..simulation import Trajectory
    from ..simulation.precompile import Precompilation
    from .table import RunTable

__all__ = [
    "LESSON_SCENARIO",
    "ExperimentsConfig",
    "Option",
    "Page",
    "Study",
    "StudyContext",
    "get_study",
    "is_lesson",
    "register_study",
    "registered_studies",
    "study_names",
    "unregister_study",
]


@dataclass(frozen=True)
class Option:
    """One key of a study's ``[experiments.<study>]`` table.

    Attributes
    ----------
    key : str
        The key in the table.
    default : Any
        The value when the key is absent (also the field's default in
        :class:`~mrac_analysis.experiments.config.ExperimentsConfig`).
    parse : callable
        ``parse(value, key=..., n_parameters=..., simulation=...)``: the validated value, or a
        :class:`~mrac_analysis.exceptions.ScenarioError` naming ``key``.
    field : str
        The attribute of ``ExperimentsConfig`` holding the value (default: ``key``).
    """

    key: str
    default: Any
    parse: Callable[..., Any]
    field: str = ""

    @property
    def name(self) -> str:
        """The ``ExperimentsConfig`` attribute of this option."""
        return self.field or self.key


LESSON_SCENARIO = DEFAULT_SCENARIO
"""The built-in lesson scenario's name: only its report numbers pages after the lesson's problems
("Problem 7: ..."). A scenario is the lesson by its name (the built-in one, or a copy that keeps
it), never by what its pages or title say."""


def is_lesson(design: Design) -> bool:
    """Whether ``design`` is the lesson's scenario (:data:`LESSON_SCENARIO`), so its report may
    name the lesson's problems."""
    return design.name == LESSON_SCENARIO


@dataclass(frozen=True)
class Page:
    """One report page of a study.

    Attributes
    ----------
    key : str
        Identifies the page (unique over the registry).
    title : str
        Its section title (the PDF's outline and text layer carry it).
    draw : callable or str
        ``draw(table, results) -> matplotlib Figure``: the study's :class:`RunTable` and the
        report's :class:`~mrac_analysis.report.build.ReportResults`. A ``"module:function"``
        string is imported when the page is drawn (the built-in studies name their pages in
        :mod:`mrac_analysis.report.pages` this way, so no experiment imports matplotlib).
    lesson_title : str
        The title in the lesson's report, naming the lesson's problem (``"Problem 7: ..."``);
        empty: ``title`` there too. Every other scenario's report uses ``title``.
    """

    key: str
    title: str
    draw: Callable[[RunTable, Any], Any] | str
    lesson_title: str = ""

    def title_for(self, lesson: bool) -> str:
        """The page's title in the lesson's report (``lesson``) or in any other one."""
        return (self.lesson_title or self.title) if lesson else self.title


@dataclass(frozen=True)
class StudyContext:
    """What a study's :meth:`Study.run` may use besides the design and its settings.

    Attributes
    ----------
    nominal : Trajectory
        The report's nominal run.
    certificates : CertificateSet
        Its certificates.
    prepared : Any
        What :meth:`Study.prepare` returned.
    background : Precompilation
        The background compilation of every study's :meth:`Study.designs`: a study calls
        ``.wait_for(its designs)`` before running them, so that it neither compiles a kernel a
        worker is already compiling nor waits for the kernels of the studies after it.
    control : ControlProcess or None
        The report's python-control worker (None: call control here).
    """

    nominal: Trajectory
    certificates: CertificateSet
    prepared: Any = None
    background: Precompilation | None = None
    control: ControlProcess | None = None


class Study:
    """Base class of a study: see the module docstring for what a subclass declares.

    Class attributes
    ----------------
    name, title : str
    options : tuple of Option
        The keys of ``[experiments.<name>]`` (none: the study has no sub-table).
    pages : tuple of Page
    summary_columns : tuple of str
        Columns the study's rows add to ``summary.csv`` (after the report's own, in registry
        order; columns already there keep their place).
    always : bool
        The study runs in every report (the nominal run): it cannot be left out, and its
        failure is the report's.
    """

    name: str = ""
    title: str = ""
    options: tuple[Option, ...] = ()
    pages: tuple[Page, ...] = ()
    summary_columns: tuple[str, ...] = ()
    always: bool = False

    @property
    def label(self) -> str:
        """The progress label of its run."""
        return self.name.replace("_", " ")

    def keys(self) -> tuple[str, ...]:
        """The valid keys of ``[experiments.<name>]``."""
        return tuple(option.key for option in self.options)

    def fields(self) -> dict[str, Any]:
        """The study's settings in :class:`~mrac_analysis.experiments.config.ExperimentsConfig`
        with their defaults."""
        return {option.name: option.default for option in self.options}

    def parse(
        self,
        table: Mapping[str, Any],
        *,
        key: str,
        n_parameters: int,
        simulation: SimulationSettings | None,
    ) -> dict[str, Any]:
        """The settings ``[experiments.<name>]`` gives (keys already checked), by option field;
        an option it leaves out is not among them (its default applies, and a study may derive
        it from the design: ``option.name in config.values`` says whether it was given)."""
        return {
            option.name: option.parse(
                table[option.key],
                key=f"{key}.{option.key}",
                n_parameters=n_parameters,
                simulation=simulation,
            )
            for option in self.options
            if option.key in table
        }

    def applies(self, design: Design, config: ExperimentsConfig) -> str | None:
        """Why the study does not fit ``design`` with the settings ``config`` (None: it does).
        A scenario without an ``[experiments] run`` list runs the studies that fit it; the
        title page lists the others with this reason."""
        return None

    def prepare(self, design: Design, config: ExperimentsConfig) -> Any:
        """Checks that need the design, made before anything runs (bad input costs nothing);
        the result reaches :meth:`designs`, :meth:`run` and :meth:`summary_design`."""
        return None

    def designs(self, design: Design, config: ExperimentsConfig, prepared: Any) -> list[Design]:
        """The designs with kernels of their own that :meth:`run` will simulate."""
        return []

    def run(self, design: Design, config: ExperimentsConfig, context: StudyContext) -> RunTable:
        """The study's table."""
        raise NotImplementedError(f"study {self.name!r} defines no run")

    def summary_design(self, design: Design, prepared: Any) -> Design:
        """The design whose settings fill the summary cells the study's rows leave out."""
        return design


_STUDIES: dict[str, Study] = {}


def _fields() -> dict[str, Any]:
    """Every registered study's settings with their defaults, by ``ExperimentsConfig`` field."""
    fields: dict[str, Any] = {}
    for study in _STUDIES.values():
        fields.update(study.fields())
    return fields


class ExperimentsConfig:
    """Validated ``[experiments]`` settings: the studies to run and each study's options.

    ``ExperimentsConfig(run=..., gammas=...)`` takes the fields the registered studies declare
    (:class:`~mrac_analysis.experiments.registry.Option`); each is read as an attribute
    (``config.gammas``), its study's default when not given.

    Attributes
    ----------
    run : tuple of str
        Studies to run, as given (:func:`parse_experiments`: in registry order, starting with
        ``"nominal"``); the nominal run is made in every case.
    values : dict
        The settings given, by field.
    """

    __slots__ = ("run", "values")
    run: tuple[str, ...]
    values: Mapping[str, Any]

    def __init__(self, run: Sequence[str] | None = None, **values: Any) -> None:
        fields = _fields()
        for name in values:
            if name not in fields:
                raise TypeError(
                    f"ExperimentsConfig() got an unexpected keyword argument {name!r} "
                    f"(fields of the registered studies: {', '.join(fields)})"
                )
        object.__setattr__(self, "run", tuple(_STUDIES if run is None else run))
        object.__setattr__(self, "values", dict(values))

    def __getattr__(self, name: str) -> Any:
        if name in ExperimentsConfig.__slots__:
            raise AttributeError(name)
        if name in self.values:
            return self.values[name]
        fields = _fields()
        if name in fields:
            return copy.deepcopy(fields[name])
        raise AttributeError(f"'ExperimentsConfig' object has no attribute {name!r}")

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("ExperimentsConfig is immutable; use replace()")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ExperimentsConfig):
            return NotImplemented
        return (self.run, self.settings()) == (other.run, other.settings())

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        values = ", ".join(f"{name}={value!r}" for name, value in self.values.items())
        return f"ExperimentsConfig(run={self.run!r}{', ' if values else ''}{values})"

    def __reduce__(self) -> tuple[Any, ...]:
        return (_config, (self.run, dict(self.values)))

    def settings(self) -> dict[str, Any]:
        """Every field, given or default."""
        return {name: getattr(self, name) for name in {**_fields(), **self.values}}

    def replace(self, **changes: Any) -> ExperimentsConfig:
        """A copy with ``changes`` (``run`` or fields)."""
        run = changes.pop("run", self.run)
        return ExperimentsConfig(run=run, **{**self.values, **changes})

    def runs(self, name: str) -> bool:
        """Whether experiment ``name`` is selected."""
        return name in self.run


def _config(run: tuple[str, ...], values: dict[str, Any]) -> ExperimentsConfig:
    return ExperimentsConfig(run=run, **values)


def register_study(study: Study) -> Study:
    """Add ``study`` to the registry (after those already there) and return it.

    Raises
    ------
    ValueError
        For a study without a name, one whose name or a page key is already registered.
    """
    if not isinstance(study, Study):
        raise TypeError(f"register_study: expected a Study, got {type(study).__name__}")
    if not study.name:
        raise ValueError("register_study: a study needs a name")
    if study.name in _STUDIES:
        raise ValueError(f"register_study: a study named {study.name!r} is already registered")
    taken = {page.key for other in _STUDIES.values() for page in other.pages}
    for page in study.pages:
        if page.key in taken:
            raise ValueError(f"register_study: the page key {page.key!r} is already taken")
    _STUDIES[study.name] = study
    return study


def unregister_study(name: str) -> Study:
    """Remove the study ``name`` from the registry and return it (KeyError when absent)."""
    return _STUDIES.pop(name)


def registered_studies() -> tuple[Study, ...]:
    """Every registered study, in registry (report) order."""
    return tuple(_STUDIES.values())


def study_names() -> tuple[str, ...]:
    """The names of :func:`registered_studies`."""
    return tuple(_STUDIES)


def get_study(name: str) -> Study:
    """The registered study ``name`` (KeyError naming the registered ones when absent)."""
    try:
        return _STUDIES[name]
    except KeyError:
        raise KeyError(f"no study {name!r} (registered: {', '.join(_STUDIES)})") from None
