"""``mrac-analysis margins``: how much input delay, input-gain error and actuator lag each
adaptive law tolerates, by bisection on simulations, beside the ideal loop's margins."""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING

from . import add_command, number_argument, whole_argument

if TYPE_CHECKING:
    from ..control_process import ControlProcess
    from ..margins import MarginSummary


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = add_command(
        sub,
        "margins",
        help="robustness margins of each adaptive law: input delay, input gain, actuator lag",
        description="For each adaptive law, by bisection on simulations: the time-delay margin "
        "(the longest input delay, in whole steps dt, the loop tolerates), the gain margin "
        "[lo, hi] (input-gain factors below and above 1) and the lowest actuator bandwidth "
        "(ua' = wa (u - ua)) it tolerates; beside them the ideal non-adaptive loop's margins "
        "(python-control, loop broken at the input) and the margins as Gamma grows. A run "
        "fails when it goes non-finite or its peak ||e|| exceeds --peak-factor times the "
        "nominal run's (or --peak-error). Exit 0 when every law's margins are printed, 1 when "
        "a law's nominal run itself diverges (no margin), 2 for bad input.",
        handler=run,
    )
    p.add_argument(
        "--laws",
        nargs="+",
        default=None,
        metavar="LAW",
        help="laws, NAME or NAME:KEY=VALUE,... as for variants (default: the scenario's own "
        "law, then every registered law that runs on the scenario)",
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.add_argument(
        "--peak-factor",
        type=number_argument(low=1.0),
        default=None,
        metavar="F",
        help="a run fails when its peak ||e|| exceeds F x the nominal run's (default 2)",
    )
    p.add_argument(
        "--peak-error",
        type=number_argument(low=0.0),
        default=None,
        metavar="E",
        help="a run fails when its peak ||e|| exceeds E (instead of --peak-factor)",
    )
    p.add_argument(
        "--ratio",
        type=number_argument(low=1.0, high=2.0),
        default=None,
        metavar="R",
        help="gain and bandwidth bisection stops when the failing value is within a factor R "
        "of the passing one (default 1.02; the delay is located to one step dt)",
    )
    p.add_argument(
        "--gamma-factors",
        nargs="+",
        type=number_argument(low=0.0, high=1e6),
        default=None,
        metavar="F",
        help="the Gamma sweep, multiples of the scenario's Gamma (default 0.25 1 4 16; "
        "'--gamma-factors 1' skips it)",
    )
    p.add_argument(
        "--jobs",
        type=whole_argument(low=1, high=1024),
        default=None,
        help="threads (default: the machine's cores); laws run in parallel",
    )


def run(args: argparse.Namespace) -> int:
    from ..control_process import ControlProcess

    # python-control (for the ideal loop) imports on the other core while this one loads.
    with ControlProcess() as control:
        return _run(args, control)


def _run(args: argparse.Namespace, control: ControlProcess) -> int:
    from ..experiments.margins import margin_comparison
    from ..margins import FailureCriterion, Resolution
    from ..scenario import load_scenario
    from .variants import _check_laws

    design = load_scenario(args.scenario)
    laws = None if args.laws is None else _check_laws(design, args.laws)
    criterion = FailureCriterion(
        **({} if args.peak_factor is None else {"peak_factor": args.peak_factor}),
        peak_error=args.peak_error,
    )
    resolution = Resolution() if args.ratio is None else Resolution(ratio=args.ratio)
    summary = margin_comparison(
        design,
        laws,
        criterion,
        resolution,
        gamma_factors=args.gamma_factors,
        jobs=args.jobs,
        control=control,
    )
    if args.json:
        print(json.dumps(summary.to_dict(), indent=2, allow_nan=False))
    else:
        print(margins_text(summary))
    return 1 if summary.diverged else 0


def margins_text(summary: MarginSummary) -> str:
    """The table ``margins`` prints."""
    from ..experiments.table import render_text_table
    from ..margins.summary import bandwidth_text, delay_text, gain_text, value_text

    rows = []
    for label, found in summary.laws.items():
        if not found.nominal_finite:
            rows.append([label, "diverged", "diverged", "diverged", "diverged"])
            continue
        rows.append(
            [
                label,
                delay_text(found),
                gain_text(found.gain_low, low=True),
                gain_text(found.gain_high, low=False),
                bandwidth_text(found),
            ]
        )
    if summary.ideal is not None:
        ideal = summary.ideal
        rows.append(
            [
                "ideal loop (Kx*, Kr*, exact cancellation)",
                value_text(ideal.delay_margin, "s"),
                value_text(ideal.gain_margin[0], ""),
                value_text(ideal.gain_margin[1], ""),
                value_text(ideal.bandwidth_margin, "rad/s"),
            ]
        )
    table = render_text_table(
        ["law", "delay margin", "gain low", "gain high", "bandwidth margin"], rows
    )
    lines = [
        f"scenario {summary.scenario}: margins by bisection on simulations",
        f"criterion: {summary.criterion.describe()}",
        f"resolution: {summary.resolution.describe(summary.dt)}; '>=' marks a margin at the end "
        "of the range searched (nothing failed)",
        table.rstrip(),
    ]
    if summary.ideal is not None and summary.ideal.step_gain_limit < float("inf"):
        lines.append(
            f"RK4 at dt = {summary.dt:g} s integrates the ideal loop up to an input gain of "
            f"{summary.ideal.step_gain_limit:.4g}: a gain margin near it is the integrator's"
        )
    if summary.ideal_note:
        lines.append(summary.ideal_note)
    for law, reason in summary.skipped.items():
        lines.append(f"left out: {law}: {reason}")
    if len(summary.gamma_factors) > 1:
        lines.append("")
        lines.append(
            "delay margin (s) as Gamma grows, Gamma x "
            + ", ".join(f"{f:g}" for f in summary.gamma_factors)
        )
        sweep_rows = [
            [label, *(delay_text(f) if f.nominal_finite else "diverged" for f in entries)]
            for label, entries in summary.gamma_sweep.items()
        ]
        lines.append(
            render_text_table(
                ["law", *(f"x {f:g}" for f in summary.gamma_factors)], sweep_rows
            ).rstrip()
        )
    return "\n".join(lines)
