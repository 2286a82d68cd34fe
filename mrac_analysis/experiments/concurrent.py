"""Parameter convergence without persistent excitation: the gradient law against concurrent
learning, with the design's own command and the zero command (problem 5).

Four runs on the design with its law replaced (its other settings kept): ``gradient`` and
``concurrent-learning`` (its defaults, estimated derivatives; a design that runs concurrent
learning keeps its own settings) for the nominal command and for
``r = 0``. For each concurrent-learning run the stack is replayed
(:mod:`~mrac_analysis.certificates.stack_history`) and its rank-condition certificate computed
(:mod:`~mrac_analysis.certificates.rank_condition`). The runs' rows are in ``meta["rows"]``,
not in the table's own rows, so ``summary.csv`` keeps the rows it had before the study existed
(the study is about the comparison the page draws).
"""

from __future__ import annotations

from typing import Any

from ..design import Design
from ..scenario_build import design_with
from .registry import ExperimentsConfig, Page, Study, StudyContext
from .runs import METRIC_COLUMNS, command_text, run_design
from .table import RunTable

__all__ = ["CONCURRENT", "ConcurrentStudy", "concurrent_study"]

LAWS = ("gradient", "concurrent-learning")
COMMANDS = ("nominal", "zero")


def _variants(design: Design) -> dict[tuple[str, str], Design]:
    from ..laws import law_from_options
    from .variants import variant_design

    out: dict[tuple[str, str], Design] = {}
    for command in COMMANDS:
        base = design if command == "nominal" else design_with(design, {"command": {"r": "0"}})
        for law in LAWS:
            # A scenario that runs concurrent learning is compared with its own settings.
            given = design.law.settings() if design.law.name == law else {}
            out[(law, command)] = variant_design(base, law_from_options(law, given))
    return out


def concurrent_study(design: Design, *, solver: str | None = None) -> RunTable:
    """Gradient against concurrent learning on ``design`` (module docstring).

    Returns
    -------
    RunTable
        ``name = "concurrent_learning"``, no rows of its own; ``meta["rows"]`` one row per run
        (``law``, ``command``, metrics, ``status``), ``meta["histories"]`` and
        ``meta["certificates"]`` the stack and its certificate per concurrent-learning run,
        ``trajectories`` every finished run under ``"<law>/<command>"``.
    """
    from ..certificates.rank_condition import rank_condition_certificate
    from ..certificates.stack_history import stack_history

    rows: list[dict[str, Any]] = []
    trajectories: dict[str, Any] = {}
    histories: dict[str, Any] = {}
    certificates: dict[str, Any] = {}
    commands = {"nominal": command_text(design), "zero": "0"}
    state_size = 0
    for (law, command), variant in _variants(design).items():
        label = f"{law}/{command}"
        row, trajectory = run_design(
            variant, experiment="concurrent_learning", run=label, law=law, command=command
        )
        rows.append(row)
        if trajectory is None:
            continue
        trajectories[label] = trajectory
        if law == "concurrent-learning":
            state_size = variant.law.state_size(variant.plant.n_states, variant.plant.n_parameters)
            history = stack_history(variant, trajectory)
            histories[label] = history
            certificates[label] = rank_condition_certificate(
                variant, trajectory, solver=solver, history=history
            )
    return RunTable(
        name="concurrent_learning",
        columns=("experiment", "run", "law", "command", *METRIC_COLUMNS, "status"),
        rows=(),
        meta={
            "rows": tuple(rows),
            "histories": histories,
            "certificates": certificates,
            "commands": commands,
            "state_size": state_size,
        },
        trajectories=trajectories,
    )


class ConcurrentStudy(Study):
    """The report page "Parameter convergence without PE"."""

    name = "concurrent_learning"
    title = "Parameter convergence without PE"
    pages = (Page(name, title, "mrac_analysis.report.pages.concurrent:draw"),)

    def applies(self, design: Design, config: ExperimentsConfig) -> str | None:
        if design.plant.n_inputs > 1:
            return "concurrent learning runs with one input (its stack is one channel's)"
        return None

    def designs(self, design: Design, config: ExperimentsConfig, prepared: Any) -> list[Design]:
        return list(_variants(design).values())

    def run(self, design: Design, config: ExperimentsConfig, context: StudyContext) -> RunTable:
        if context.background is not None:  # a kernel a worker is compiling: not twice
            context.background.wait_for(self.designs(design, config, context.prepared))
        return concurrent_study(design)


CONCURRENT = ConcurrentStudy()
"""The registered concurrent-learning study."""
