"""One module per ``mrac-analysis`` subcommand.

Each defines ``add_parser(subparsers)`` registering its arguments and a handler
``run(args) -> exit code``. Modules import only the standard library at import time, so
``mrac-analysis --help`` stays fast; the library is imported inside the handler.
"""

from __future__ import annotations

import argparse

from ..io import check_output_file

__all__ = ["SCENARIO_HELP", "add_scenario_argument", "check_output_file"]

SCENARIO_HELP = (
    "scenario: a TOML file or a built-in name (default: the lesson scenario 'lesson-18-2')"
)


def add_scenario_argument(parser: argparse.ArgumentParser) -> None:
    """The optional positional SCENARIO argument shared by the commands."""
    parser.add_argument("scenario", nargs="?", default=None, help=SCENARIO_HELP)
