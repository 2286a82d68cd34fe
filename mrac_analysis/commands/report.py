"""``mrac-analysis report``: the lesson report (PDF, trajectory, summary and certificates)."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path
from types import FrameType

from . import add_scenario_argument, path_argument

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
        help="output directory (default: reports/<scenario name>/)",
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


def run(args: argparse.Namespace) -> int:
    from ..report import build_report
    from ..scenario import load_scenario

    design = load_scenario(args.scenario)
    out = args.out if args.out is not None else Path("reports") / design.name
    experiments = None
    if args.experiments is not None:
        experiments = [name for item in args.experiments for name in item.split(",") if name]
    # SIGTERM must unwind like Ctrl-C so the staging directory is removed and the lock released.
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminate) if main_thread else None
    try:
        result = build_report(design, out, experiments=experiments, quiet=args.quiet)
    except SystemExit as exc:
        if exc.code == EXIT_TERMINATED:
            print(f"mrac-analysis: terminated; {out} is unchanged", file=sys.stderr)
        raise
    except KeyboardInterrupt:
        print(f"mrac-analysis: interrupted; {out} is unchanged", file=sys.stderr)
        return 130
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)
    print(result)
    return 0
