"""``mrac-analysis sweep``: grid and Monte Carlo runs of a scenario, one CSV row per run."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from . import add_command, add_out_argument, check_output_file, number_argument, whole_argument

MAX_TIMEOUT_S = 86_400.0
"""Longest wait for a Dask scheduler (``--timeout``): one day."""

_SWEEP_FLAGS = ("runs", "seed", "jobs", "scheduler", "chunk_size", "timeout", "resume")
"""The flags that are keyword arguments of :func:`mrac_analysis.sweep.sweep` of the same name."""


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = add_command(
        sub,
        "sweep",
        help="vary scenario keys over a grid or at random; one CSV row per run",
        description="Run the scenario for every grid point and random draw, locally on all "
        "cores or on a Dask cluster, and write one row per run: the varied values, the run "
        "metrics and a status ('ok' or 'non-finite at t=...'). Exit 0 when every run finished, "
        "1 when some went non-finite (they are rows of the output all the same), 2 for bad "
        "input.",
        handler=run,
    )
    p.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=V1,V2,...",
        help="grid values of a dotted scenario key, e.g. adaptation.gamma=2,8,32 or "
        "plant.initial_state=[0.8,-0.3],[1,0] (repeatable; runs cover the product)",
    )
    p.add_argument(
        "--vary",
        action="append",
        default=[],
        metavar="KEY=DIST",
        help="random values of a key per run: uniform(a,b) or normal(m,s), e.g. "
        "plant.parameters.theta1=normal(1.2,0.2) or plant.initial_state[0]=uniform(-1,1)",
    )
    _whole(
        p,
        "--runs",
        "N",
        "random draws per grid point, a whole number >= 1 (default 100 with --vary; the "
        "sweep's work limit bounds runs x steps)",
    )
    _whole(
        p,
        "--seed",
        "S",
        "random seed, a whole number from 0 to 2**64 - 1 (default 0)",
        low=0,
        high=2**64 - 1,
        default=0,
    )
    _whole(p, "--jobs", "J", "local threads (default: all cores)")
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run on an existing Dask cluster: its address, e.g. tcp://host:8786, or the "
        "scheduler file (*.json) of `dask scheduler --scheduler-file` (needs mrac-analysis"
        "[distributed])",
    )
    _whole(
        p,
        "--chunk-size",
        "C",
        "runs per task (default: a few tasks per worker thread); results do not depend on it",
    )
    p.add_argument(
        "--timeout",
        type=number_argument(low=0.0, high=MAX_TIMEOUT_S),
        default=5.0,
        metavar="SECONDS",
        help="seconds to wait for the scheduler, > 0 and at most a day (default 5)",
    )
    add_out_argument(
        p,
        "CSV file to write, each chunk's rows as it finishes, to FILE.partial renamed over FILE "
        "at the end; default stdout",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the interrupted sweep left in FILE.partial (the same scenario and "
        "arguments) without running its finished chunks again; needs --out",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _whole(
    parser: argparse.ArgumentParser,
    flag: str,
    metavar: str,
    help: str,
    *,
    low: int = 1,
    high: int | None = None,
    default: int | None = None,
) -> None:
    parser.add_argument(
        flag,
        type=whole_argument(low=low, high=high),
        default=default,
        metavar=metavar,
        help=help,
    )


class _Progress:
    """A tqdm bar on a terminal (when tqdm is installed); nothing otherwise."""

    def __init__(self, enabled: bool) -> None:
        self._enabled = enabled and sys.stderr.isatty()
        self._bar: Any = None

    def __call__(self, done: int, total: int) -> None:
        if not self._enabled:
            return
        if self._bar is None:
            try:
                from tqdm import tqdm
            except ImportError:
                self._enabled = False
                return
            self._bar = tqdm(total=total, unit="run", desc="sweep", file=sys.stderr)
        self._bar.update(done - self._bar.n)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def run(args: argparse.Namespace) -> int:
    from ..exceptions import ScenarioError
    from ..scenario import load_scenario
    from ..sweep import CLI_NAMES, check_arguments, parse_grid, parse_vary, sweep

    grid = [parse_grid(text) for text in args.grid]
    vary = [parse_vary(text) for text in args.vary]
    if args.out is not None:
        check_output_file(args.out)
    design = load_scenario(args.scenario)
    # The flags the sweep takes as they are: checked here to name the flags, then passed on.
    options = {name: getattr(args, name) for name in _SWEEP_FLAGS}
    check_arguments(grid, vary, **options, out=args.out, names=CLI_NAMES)
    progress = _Progress(not args.quiet)
    try:
        # Written to a file, the rows stream there and are not kept: memory stays bounded.
        table = sweep(
            design,
            grid=grid,
            vary=vary,
            **options,
            progress=progress,
            out=args.out,
            keep_rows=args.out is None,
        )
    except ImportError as exc:
        raise ScenarioError(str(exc)) from None
    finally:
        progress.close()
    total, ok = table.meta["runs"], table.meta["ok"]
    summary = f"{total} runs, {ok} ok, {total - ok} non-finite"
    if args.out is None:
        sys.stdout.write(table.to_csv() or "")
        print(summary, file=sys.stderr)
    else:
        print(f"{summary}; saved to {args.out}")
    return 0 if ok == total else 1
