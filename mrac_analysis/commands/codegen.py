"""``mrac-analysis codegen``: the sampled controller as C99 files (docs/codegen.md)."""

from __future__ import annotations

import argparse

from . import add_command, add_out_argument, number_argument


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = add_command(
        sub,
        "codegen",
        help="write the sampled controller as C99 (<prefix>.h, <prefix>.c)",
        description="Write the scenario's sampled controller as C99 code: no heap, no globals, "
        "only <math.h>; the regressor printed from the plant's expressions, the law with its "
        "projection / leakage / dead zone, saturation and an adaptation-enable input, and the "
        "controller's own reference model discretised exactly for a zero-order-held command "
        "(the code equals the sampled simulation with simulation.reference_model = "
        "'discrete'). Exit 0 when written, 2 for bad input or a law or setting that cannot be "
        "generated (named).",
        handler=run,
    )
    add_out_argument(
        p,
        "output directory (default: codegen/<scenario name>/; a name that is not a plain "
        "directory name, e.g. with '/' or starting with '.', is refused)",
        metavar="DIR",
    )
    p.add_argument(
        "--prefix",
        default="mrac",
        help="prefix of the files and of every exported name (default: mrac: mrac.h, mrac.c, "
        "mrac_step)",
    )
    p.add_argument(
        "--float",
        action="store_true",
        dest="single",
        help="single precision; the header states its error against double, measured on the "
        "scenario's sampled run (needs a C compiler)",
    )
    p.add_argument(
        "--sample-period",
        type=number_argument(low=0.0),
        default=None,
        metavar="TS",
        help="the controller's sample period in seconds, a whole number of steps dt "
        "(default: the scenario's simulation.sample_period; required for method = 'rk4')",
    )


def run(args: argparse.Namespace) -> int:
    from ..ccode import generate_c, write_c
    from ..ccode.generate import check_prefix
    from ..exceptions import ScenarioError
    from ..io import directory_for_name
    from ..scenario import load_scenario

    check_prefix(args.prefix)
    design = load_scenario(args.scenario)
    try:
        out = args.out if args.out is not None else directory_for_name(design.name, "codegen")
    except ScenarioError as exc:
        raise ScenarioError(f"{args.scenario}: {exc}" if args.scenario else str(exc)) from None
    if out.exists() and not out.is_dir():
        raise ScenarioError(f"--out: {out} exists and is not a directory")
    code = generate_c(design, args.prefix, single=args.single, sample_period=args.sample_period)
    for path in write_c(code, out):
        print(f"wrote {path}")
    return 0
