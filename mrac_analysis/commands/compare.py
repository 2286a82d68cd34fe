"""``mrac-analysis compare``: per-column max |difference| of two runs in the seed's CSV schema."""

from __future__ import annotations

import argparse

from . import add_command, number_argument, path_argument


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = add_command(
        sub,
        "compare",
        help="per-column max |difference| of two runs in the CSV schema",
        description="Exit 1 when any column differs by more than --atol.",
        handler=run,
        scenario=False,
    )
    p.add_argument("a", type=path_argument, help="first CSV file")
    p.add_argument("b", type=path_argument, help="second CSV file")
    p.add_argument(
        "--atol",
        type=number_argument(low=0.0, low_open=False),
        default=1e-9,
        help="absolute tolerance, a finite number >= 0 (default 1e-9)",
    )


def run(args: argparse.Namespace) -> int:
    from ..compare import compare_csv

    comparison = compare_csv(args.a, args.b, atol=args.atol)
    print(comparison)
    return 0 if comparison.within_tolerance else 1
