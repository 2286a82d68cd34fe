"""One module per ``mrac-analysis`` subcommand.

Each defines ``add_parser(subparsers)`` registering its arguments and a handler
``run(args) -> exit code``. Modules import only the standard library at import time, so
``mrac-analysis --help`` stays fast; the library is imported inside the handler.
"""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..io import check_output_file

__all__ = [
    "SCENARIO_HELP",
    "add_command",
    "add_out_argument",
    "add_scenario_argument",
    "check_output_file",
    "number_argument",
    "path_argument",
    "whole_argument",
]

_FLOAT = re.compile(r"\s*[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?\s*")

SCENARIO_HELP = (
    "scenario: a TOML file or a built-in name (default: the lesson scenario 'lesson-18-2'); "
    "an existing file always wins, a missing *.toml name is 'no such scenario file'"
)


def _range_text(low: float, high: float | None, *, low_open: bool) -> str:
    def show(value: float) -> str:
        return f"{value:,}" if isinstance(value, int) else f"{value:g}"

    if high is None:
        return f"{'>' if low_open else '>='} {show(low)}"
    return f"in {'(' if low_open else '['}{show(low)}, {show(high)}]"


def number_argument(
    *, low: float, high: float | None = None, low_open: bool = True
) -> Callable[[str], float]:
    """An argparse ``type``: a finite decimal number in ``(low, high]`` (``[low, high]`` when
    ``low_open`` is False). ``nan``, ``inf`` and hex floats are refused."""
    valid = f"a finite number {_range_text(low, high, low_open=low_open)}"

    def parse(text: str) -> float:
        value = float(text) if _FLOAT.fullmatch(text) else math.nan
        too_low = value <= low if low_open else value < low
        if not math.isfinite(value) or too_low or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"expected {valid}, got {text!r}")
        return value

    return parse


def whole_argument(*, low: int, high: int | None = None) -> Callable[[str], int]:
    """An argparse ``type``: a whole number in ``[low, high]``, written ``1000`` or ``1e3``."""
    valid = f"a whole number {_range_text(low, high, low_open=False)}"

    def parse(text: str) -> int:
        value: int | None = None
        token = text.strip()
        if re.fullmatch(r"[+-]?\d{1,30}", token):
            value = int(token)
        elif _FLOAT.fullmatch(token):
            number = float(token)
            if math.isfinite(number) and number.is_integer() and abs(number) <= 1e30:
                value = int(number)
        if value is None or value < low or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"expected {valid}, got {text!r}")
        return value

    return parse


def add_scenario_argument(parser: argparse.ArgumentParser) -> None:
    """The optional positional SCENARIO argument shared by the commands."""
    parser.add_argument("scenario", nargs="?", default=None, help=SCENARIO_HELP)


def add_command(
    sub: argparse._SubParsersAction[argparse.ArgumentParser],
    name: str,
    *,
    help: str,
    description: str,
    handler: Callable[[argparse.Namespace], int],
    scenario: bool = True,
) -> argparse.ArgumentParser:
    """Register subcommand ``name`` with its ``handler``, and the SCENARIO argument unless
    ``scenario`` is False; the caller adds the command's own options to the parser returned."""
    parser = sub.add_parser(name, help=help, description=description)
    if scenario:
        add_scenario_argument(parser)
    parser.set_defaults(handler=handler)
    return parser


def add_out_argument(parser: argparse.ArgumentParser, help: str, **kwargs: Any) -> None:
    """The ``--out`` file (or directory) option: a name checked by :func:`path_argument`."""
    parser.add_argument("--out", type=path_argument, default=None, help=help, **kwargs)


def path_argument(text: str) -> Path:
    """An argparse ``type`` for a file or directory name: not empty, no NUL character (the
    operating system cannot name such a file)."""
    if not text:
        raise argparse.ArgumentTypeError("expected a file name, got an empty string")
    if "\0" in text:
        raise argparse.ArgumentTypeError(f"{text!r}: a file name cannot contain a NUL character")
    return Path(text)
