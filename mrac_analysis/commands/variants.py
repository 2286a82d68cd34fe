"""``mrac-analysis variants``: one scenario under several adaptive laws, side by side."""

from __future__ import annotations

import argparse
import sys
import tomllib
from typing import TYPE_CHECKING, Any

from ..exceptions import ScenarioError
from . import add_command, add_out_argument, check_output_file

if TYPE_CHECKING:
    from ..experiments.table import RunTable

WIDTH = 100
"""Widest line the printed table may have: wider tables are printed in blocks of columns, each
starting with the ``run`` column."""


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = add_command(
        sub,
        "variants",
        help="compare adaptive laws (gradient, projection, sigma, e-mod, dead-zone, ...)",
        description="Run the scenario once per adaptive law and print peak, final and RMS "
        "tracking error, final parameter error, max ||thetahat||, drift rate, peak |u| and time "
        "saturated. A law named alone takes its options from the scenario's "
        "[experiments.variants] table, else the library defaults; NAME:KEY=VALUE,... gives "
        "them inline (values in TOML syntax, e.g. projection:bound=2 or "
        "'projection:lower=[-2,-2],upper=[2,2]'). A run that becomes non-finite is a row with "
        "its status. Exit 0 when every law's run finished, 1 when one became non-finite (the "
        "table and CSV still hold it), 2 for bad input.",
        handler=run,
    )
    p.add_argument(
        "--laws",
        nargs="+",
        default=None,
        metavar="LAW",
        help="laws to compare, NAME or NAME:KEY=VALUE,... (default: the scenario's "
        "[experiments.variants] laws, else gradient projection sigma e-mod dead-zone)",
    )
    add_out_argument(p, "CSV file to write (atomically)")


def _entry(text: str) -> str:
    """A ``--laws`` entry as typed, for messages: escaped when unprintable, shortened."""
    from ..validation import printable

    return printable(text, limit=80)


def parse_law(text: str) -> str | tuple[str, dict[str, Any]]:
    """``NAME`` or ``NAME:KEY=VALUE,...`` (TOML values) as a law spec."""
    name, colon, options = text.partition(":")
    name = name.strip()
    if not colon:
        return name
    valid = (
        "options must be KEY=VALUE pairs separated by commas, with TOML values (numbers, "
        'true/false, [lists], "strings")'
    )
    if "\n" in options or "\r" in options:
        raise ScenarioError(f"--laws {_entry(text)}: {valid} on one line")
    try:
        parsed = tomllib.loads(f"options = {{{options}}}")["options"]
    except ValueError as exc:  # TOMLDecodeError, or an integer past Python's digit limit
        raise ScenarioError(f"--laws {_entry(text)}: {valid}: {str(exc)[:200]}") from None
    except RecursionError:
        raise ScenarioError(f"--laws {_entry(text)}: {valid}, nested less deeply") from None
    return name, parsed


def _check_laws(design: Any, texts: list[str]) -> list[str | tuple[str, dict[str, Any]]]:
    """Parse and validate each ``--laws`` entry; errors quote the entry as typed."""
    from ..experiments.variants import resolve_laws

    laws = []
    for text in texts:
        spec = parse_law(text)
        try:
            resolve_laws(design, [spec])
        except ScenarioError as exc:
            message = str(exc).removeprefix("laws[0]: ").replace("laws[0].", "")
            raise ScenarioError(f"--laws {_entry(text)}: {message}") from None
        laws.append(spec)
    return laws


def run(args: argparse.Namespace) -> int:
    from ..experiments.variants import variant_comparison
    from ..scenario import load_scenario

    design = load_scenario(args.scenario)
    laws = None if args.laws is None else _check_laws(design, args.laws)
    if args.out is not None:
        check_output_file(args.out)
    table = variant_comparison(design, laws, keep_trajectories=False)
    print(f"scenario {design.name}: t_final = {design.simulation.t_final:g} s")
    print(fitted_table(table))
    if args.out is not None:
        table.to_csv(args.out)
        print(f"Saved {len(table)} rows to {args.out}")
    diverged = [row["run"] for row in table.rows if row.get("status") != "ok"]
    if diverged:
        print(
            f"mrac-analysis: {len(diverged)} of {len(table)} runs became non-finite: "
            + ", ".join(str(name) for name in diverged),
            file=sys.stderr,
        )
        return 1
    return 0


def fitted_table(table: RunTable, width: int = WIDTH) -> str:
    """``table`` as text no wider than ``width`` where it can be: the ``experiment`` column (the
    same in every row) left out, the others in blocks that fit, each block repeating ``run``
    (a single column wider than ``width`` is printed alone, as wide as it is)."""
    from ..experiments.table import _short, render_text_table

    columns = [c for c in table.columns if c not in ("experiment", "run")]
    cells = {c: [_short(row.get(c)) for row in table.rows] for c in ("run", *columns)}
    size = {c: max([len(c)] + [len(v) for v in values]) for c, values in cells.items()}
    blocks: list[list[str]] = []
    used = width + 1
    for column in columns:
        if blocks and used + 2 + size[column] <= width:
            blocks[-1].append(column)
            used += 2 + size[column]
        else:
            blocks.append([column])
            used = size["run"] + 2 + size[column]
    texts = [
        render_text_table(
            ["run", *block],
            [[cells[c][i] for c in ("run", *block)] for i in range(len(table.rows))],
        )
        for block in blocks
    ]
    return "\n\n".join("\n".join(line.rstrip() for line in t.splitlines()) for t in texts)
