"""``mrac-analysis report``: the lesson report (PDF, trajectory, summary and certificates)."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING

from . import add_scenario_argument, path_argument

if TYPE_CHECKING:
    from ..control_process import ControlProcess

EXIT_TERMINATED = 128 + signal.SIGTERM


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report",
        help="write report.pdf, trajectory.csv, summary.csv and certificates.json",
        description="Run the nominal simulation, the certificates and the scenario's "
        "experiments (default: gain sweep, excitation, sample period, robust variants) and "
        "write the report into DIR atomically: an interrupted or failed run leaves the previous "
        "report as it was. Exit 0 when written (failed sweep points are marked in it), 1 when "
        "the nominal run fails (nothing written), 2 for bad input or an unwritable directory.",
    )
    add_scenario_argument(p)
    p.add_argument(
        "--out",
        type=path_argument,
        default=None,
        metavar="DIR",
        help="output directory (default: reports/<scenario name>/; a name that is not a plain "
        "directory name, e.g. with '/' or starting with '.', is refused)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--experiments",
        nargs="+",
        default=None,
        metavar="NAME",
        help="experiments to run instead of the scenario's [experiments] run list: "
        "gain_sweep, excitation, sample_period, variants (the nominal run is always made)",
    )
    p.set_defaults(handler=run)


def _terminate(signum: int, frame: FrameType | None) -> None:
    raise SystemExit(128 + signum)


def _stopped(how: str, out: Path, before: tuple[str | None, ...]) -> str:
    """What an interrupted run says about OUT: checked, not assumed (the signal may arrive
    just after the new report was switched in)."""
    from ..report.build import report_contents

    if report_contents(out) == before:
        return f"mrac-analysis: {how}; {out} is unchanged"
    return f"mrac-analysis: {how} after the new report was installed; {out} holds the new report"


def run(args: argparse.Namespace) -> int:
    from ..control_process import ControlProcess

    # Started first: python-control imports on the other core while this process imports
    # the report's modules and loads the scenario (see mrac_analysis.control_process).
    with ControlProcess() as control:
        return _run(args, control)


def _run(args: argparse.Namespace, control: ControlProcess) -> int:
    from ..exceptions import ScenarioError
    from ..io import directory_for_name
    from ..report import build_report
    from ..report.build import report_contents
    from ..scenario import load_scenario

    design = load_scenario(args.scenario)
    try:
        out = args.out if args.out is not None else directory_for_name(design.name)
    except ScenarioError as exc:
        raise ScenarioError(f"{args.scenario}: {exc}" if args.scenario else str(exc)) from None
    experiments = None
    if args.experiments is not None:
        experiments = [name for item in args.experiments for name in item.split(",") if name]
    before = report_contents(out)
    # SIGTERM must unwind like Ctrl-C so the staging directory is removed and the lock released.
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminate) if main_thread else None
    try:
        result = build_report(
            design, out, experiments=experiments, quiet=args.quiet, control=control
        )
    except SystemExit as exc:
        if exc.code == EXIT_TERMINATED:
            print(_stopped("terminated", out, before), file=sys.stderr)
        raise
    except KeyboardInterrupt:
        print(_stopped("interrupted", out, before), file=sys.stderr)
        return 130
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)
    print(result)
    return 0
