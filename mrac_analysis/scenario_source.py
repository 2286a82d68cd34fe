"""Where a scenario's text comes from: a file, a built-in scenario or TOML text, and the TOML parse.

Reading is bounded in size and, for a pipe or a device, in time; every failure is a
:class:`~mrac_analysis.exceptions.ScenarioError` naming the file.
"""

from __future__ import annotations

import os
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from .exceptions import ScenarioError
from .io import read_bounded
from .validation import printable

__all__ = [
    "BUILTIN_SCENARIOS",
    "DEFAULT_SCENARIO",
    "MAX_PATH_LABEL",
    "MAX_SCENARIO_BYTES",
    "parse_toml",
    "scenario_text",
]

BUILTIN_SCENARIOS: tuple[str, ...] = (
    "lesson-18-2",
    "robust-variants",
    "pc-mrac-siso-lyapunov",
    "pc-mrac-siso-mit",
    "wing-rock-direct",
    "aircraft-lateral-direct",
)
"""Scenarios shipped inside the package (``mrac-analysis ... NAME`` or ``load_scenario(NAME)``)."""

DEFAULT_SCENARIO = "lesson-18-2"
MAX_SCENARIO_BYTES = 1024**2
"""Largest scenario file or text accepted: scenarios are a few kB, and tomllib needs about a
second per MiB of dense arrays."""
MAX_PATH_LABEL = 300
"""Longest file name quoted in full in an error message (longer ones are shortened)."""


def _read_builtin(name: str) -> str:
    return resources.files("mrac_analysis.scenarios").joinpath(f"{name}.toml").read_text("utf-8")


def parse_toml(text: str, origin: str) -> dict[str, Any]:
    if len(text) > MAX_SCENARIO_BYTES:
        raise ScenarioError(
            f"{origin}: {len(text):,} characters, more than the {MAX_SCENARIO_BYTES:,} a scenario "
            "may have"
        )
    try:
        return tomllib.loads(text)
    except ValueError as exc:  # TOMLDecodeError, or an integer past Python's digit limit
        reason = str(exc).split(";")[0]
        raise ScenarioError(f"{origin}: not valid TOML: {reason}") from None
    except RecursionError:
        raise ScenarioError(f"{origin}: TOML nested too deeply") from None


def _is_file_argument(source: str) -> bool:
    """Whether a SCENARIO string names a file (see :func:`scenario_text` for the rule)."""
    try:
        if os.path.exists(source) and not os.path.isdir(source):
            return True
    except (OSError, ValueError):  # a name too long for the file system, or with a NUL
        pass
    if source in BUILTIN_SCENARIOS or "\n" in source:
        return False
    if source.strip().lower().endswith(".toml"):
        return True
    return "=" not in source and not source.lstrip().startswith("[")


def scenario_text(source: str | Path | None = None) -> tuple[str, str]:
    """The TOML text of a scenario and a label for messages: ``(text, origin)``.

    A :class:`~pathlib.Path` is always a file. A string is, in this order: a file if it names an
    existing file (``gamma=8.toml`` in the working directory is that file); a built-in scenario
    if it is one of :data:`BUILTIN_SCENARIOS`; TOML text if it contains a newline; a file name if
    it ends with ``.toml`` (a missing one is "no such scenario file", naming it); TOML text if it
    contains ``=`` or starts with ``[``; otherwise a file name (a directory is "is a directory").
    """
    if source is None:
        source = DEFAULT_SCENARIO
    if isinstance(source, str) and not _is_file_argument(source):
        if source in BUILTIN_SCENARIOS:
            return _read_builtin(source), f"<built-in scenario {source}>"
        return source, "<scenario text>"
    path = Path(source)
    label = printable(source if isinstance(source, str) else str(path), limit=MAX_PATH_LABEL)
    if "\0" in str(path):
        raise ScenarioError(f"{label}: a file name cannot contain a NUL character")
    try:
        # Bounded in size (a huge file or /dev/zero cannot exhaust memory) and, for a pipe or a
        # device, in time (a named pipe nobody writes to cannot hang the program).
        raw = read_bounded(path, MAX_SCENARIO_BYTES)
    except TimeoutError as exc:
        raise ScenarioError(
            f"{label}: not a regular file, and it sent no complete scenario ({exc.strerror}); "
            "is anything writing to it?"
        ) from None
    except FileNotFoundError:
        raise ScenarioError(
            f"{label}: no such scenario file (built-in scenarios: {', '.join(BUILTIN_SCENARIOS)})"
        ) from None
    except IsADirectoryError:
        raise ScenarioError(f"{label}: is a directory, not a scenario file") from None
    except OSError as exc:
        raise ScenarioError(f"{label}: cannot read scenario file: {exc.strerror}") from None
    if len(raw) > MAX_SCENARIO_BYTES:
        raise ScenarioError(
            f"{label}: larger than {MAX_SCENARIO_BYTES:,} bytes, the limit for a scenario file "
            "(scenarios are a few kB); is it the right file?"
        )
    try:
        return raw.decode("utf-8"), label
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{label}: not UTF-8 text (byte {exc.start})") from None
