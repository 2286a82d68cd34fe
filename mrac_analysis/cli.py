"""Command-line interface: ``mrac-analysis <command> ...``.

A thin layer over the public API: it parses arguments, calls the library, prints, and maps
outcomes to exit codes — 0 ok, 1 a certificate, comparison or simulation failed, 2 bad input or
usage. Errors are one or two readable lines on stderr; ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys
import traceback
import warnings
from collections.abc import Callable, Sequence
from typing import Any

from . import __version__
from .exceptions import (
    CertificateError,
    MRACError,
    NonFiniteSimulationError,
    ScenarioError,
    SolverError,
)

__all__ = ["COMMANDS", "EXIT_BAD_INPUT", "EXIT_FAILED", "EXIT_OK", "build_parser", "main"]

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2

COMMANDS: tuple[str, ...] = (
    "simulate",
    "certify",
    "compare",
    "report",
    "variants",
    "sweep",
    "margins",
    "codegen",
)
"""Subcommands, one module each in :mod:`mrac_analysis.commands` defining ``add_parser(sub)``."""


class _Parser(argparse.ArgumentParser):
    """argparse that reports usage errors with exit code 2 and one line of help."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(
            EXIT_BAD_INPUT, f"{self.prog}: error: {one_line(message)} (see '{self.prog} --help')\n"
        )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for documentation and tests)."""
    parser = _Parser(
        prog="mrac-analysis",
        description="Model-reference adaptive control of nonlinear plants linear in their "
        "unknown parameters (Chapter 18, Lesson 2): structure analysis, "
        "certificates, simulation, comparisons and reports.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    for name in COMMANDS:
        importlib.import_module(f"mrac_analysis.commands.{name}").add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``mrac-analysis``; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Callable[[argparse.Namespace], int] | None = getattr(args, "handler", None)
    if handler is None:
        parser.print_help(sys.stderr)
        return EXIT_BAD_INPUT
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _show_warning
            return handler(args)
    except (ScenarioError, SolverError) as exc:
        # A missing or unusable solver is an input/environment problem, not a failed check.
        return _fail(args, exc, EXIT_BAD_INPUT)
    except NonFiniteSimulationError as exc:
        return _fail(args, exc, EXIT_FAILED)
    except (CertificateError, MRACError) as exc:
        return _fail(args, exc, EXIT_FAILED)
    except BrokenPipeError:
        # The reader went away (`... | head`): not an error. Before OSError, its base class; and
        # stdout goes to devnull so that Python's flush at exit does not complain either.
        with contextlib.suppress(OSError, ValueError, AttributeError):
            stdout = sys.stdout.fileno()
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, stdout)
            os.close(devnull)
        return EXIT_OK
    except OSError as exc:
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        return _fail(args, OSError(f"{where}{exc.strerror or exc}"), EXIT_BAD_INPUT)
    except KeyboardInterrupt:
        print("mrac-analysis: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if getattr(args, "debug", False):
            raise
        print(
            f"mrac-analysis: internal error: {type(exc).__name__}: {one_line(str(exc))} (rerun "
            "with --debug for the traceback and please report it)",
            file=sys.stderr,
        )
        return EXIT_FAILED


MAX_MESSAGE_LENGTH = 2000
"""Longest error message printed in full (one that quotes a huge input is shortened)."""


def _show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: Any = None,
    line: str | None = None,
) -> None:
    """A warning as one line on stderr (the library's warnings name the setting at fault)."""
    print(f"mrac-analysis: warning: {one_line(str(message))}", file=sys.stderr)


def _fail(args: Any, exc: BaseException, code: int) -> int:
    if getattr(args, "debug", False):
        traceback.print_exception(exc)
    print(f"mrac-analysis: error: {one_line(str(exc))}", file=sys.stderr)
    return code


def one_line(message: str) -> str:
    """``message`` as one printable line of at most :data:`MAX_MESSAGE_LENGTH` characters.

    Messages quote what the user gave; a newline, an escape sequence or a megabyte of text in
    a key or a file name must not split or flood the error line. Control characters are
    written as Python escapes (``\\n``, ``\\x00``).
    """
    line = "".join(char if char.isprintable() else repr(char)[1:-1] for char in message)
    if len(line) > MAX_MESSAGE_LENGTH:
        line = line[: MAX_MESSAGE_LENGTH - 3] + "..."
    return line
