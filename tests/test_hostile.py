"""Hostile scenario files (issue 7): every one is refused with a ScenarioError naming the key.

Each case goes through the TOML loader (a file on disk, as a stranger would send it) and a
selection through the CLI (``mrac_analysis.cli.main`` in-process, three in a subprocess): exit
code 2, one line on stderr naming the file and the key, no traceback, and quickly. The hang guard
(``HANG_SECONDS``) interrupts a case that runs away, so a regression fails instead of hanging
the suite; it is a guard, not a benchmark. Hostile expression strings on their own are covered
by ``test_expressions.py``; here they arrive inside scenario files.
"""

from __future__ import annotations

import copy
import datetime
import json
import math
import os
import re
import subprocess
import sys
import tracemalloc
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from guards import assert_refused, hang_guard
from scenario_docs import FULL_DOC, LESSON_DOC, LESSON_TEXT

import mrac_analysis as ma
from mrac_analysis.cli import main
from mrac_analysis.limits import Limits
from mrac_analysis.scenario import (
    MAX_EXPANDED_TERMS,
    MAX_SCENARIO_BYTES,
)

SUBPROCESS_SECONDS = 30.0
"""A fresh interpreter imports numpy and sympy first (about a second, more on a busy machine)."""


# --- writing scenario files -----------------------------------------------------------------


def toml_string(text: str) -> str:
    """A TOML basic string (JSON escapes are TOML escapes; TOML also forbids a raw DEL)."""
    return json.dumps(text, ensure_ascii=False).replace("\x7f", "\\u007f")


def toml_key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else toml_string(key)


def toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        return repr(value) if math.isfinite(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, str):
        return toml_string(value)
    if isinstance(value, datetime.date):
        return value.isoformat()
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{toml_key(k)} = {toml_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"no TOML for {value!r}")


def to_toml(document: dict[str, Any]) -> str:
    """Top-level scalars first, then one ``[table]`` per sub-table (nested ones inline)."""
    lines = [f"{toml_key(k)} = {toml_value(v)}" for k, v in document.items() if not _table(v)]
    for name, table in document.items():
        if _table(table):
            lines.append(f"\n[{toml_key(name)}]")
            lines += [f"{toml_key(k)} = {toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def _table(value: Any) -> bool:
    return isinstance(value, dict)


def with_key(document: dict[str, Any], dotted: str, value: Any) -> dict[str, Any]:
    """A deep copy of ``document`` with ``dotted`` (``"plant.equations[1]"`` style) set."""
    doc = copy.deepcopy(document)
    parts = re.findall(r"[^.\[\]]+|\[\d+\]", dotted)
    node: Any = doc
    for part in parts[:-1]:
        node = node[int(part[1:-1])] if part.startswith("[") else node.setdefault(part, {})
    leaf = parts[-1]
    if leaf.startswith("["):
        node[int(leaf[1:-1])] = value
    else:
        node[leaf] = value
    return doc


def without_key(document: dict[str, Any], dotted: str) -> dict[str, Any]:
    doc = copy.deepcopy(document)
    *path, leaf = dotted.split(".")
    node = doc
    for part in path:
        node = node[part]
    del node[leaf]
    return doc


def numeric_leaves(value: Any, path: str = "") -> Iterator[str]:
    """Dotted paths of every number in a document, in the loader's key notation."""
    if isinstance(value, dict):
        for k, v in value.items():
            yield from numeric_leaves(v, f"{path}.{k}" if path else k)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from numeric_leaves(v, f"{path}[{i}]")
    elif isinstance(value, int | float) and not isinstance(value, bool):
        yield path


@pytest.fixture
def write(tmp_path: Path):
    """Write a document or text (str) or bytes as a scenario file; returns its path."""

    def writer(content: dict[str, Any] | str | bytes, name: str = "hostile.toml") -> Path:
        path = tmp_path / name
        if isinstance(content, dict):
            content = to_toml(content)
        if isinstance(content, str):
            content = content.encode("utf-8")
        path.write_bytes(content)
        return path

    return writer


def assert_cli_refuses(args: list[str], capsys: pytest.CaptureFixture[str], *fragments: str) -> str:
    """``mrac-analysis ARGS`` exits 2 with one line on stderr naming every fragment."""
    with hang_guard():
        code = main(args)
    out, err = capsys.readouterr()
    assert code == 2, (out, err)
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith("mrac-analysis: error: ")
    for fragment in fragments:
        assert fragment in err, err
    return err


def test_the_writer_round_trips_the_documents(write):
    """The hostile files below differ from valid ones only where each case says."""
    assert ma.load_scenario(write(LESSON_DOC)).scenario_hash == ma.load_scenario().scenario_hash
    full = ma.load_scenario(write(FULL_DOC))
    assert full.uncertainty.noise is not None
    assert full.actuator.limit == 10.0


# --- expressions inside scenario files ------------------------------------------------------

EXPRESSION_BOMBS = [
    pytest.param("x1**10**10", "exponent", id="tower-10**10"),
    pytest.param("2**2**2**2**2**30", "exponent", id="tower-2**30"),
    pytest.param("(" * 10_000 + "x1" + ")" * 10_000, "characters", id="10000-deep-parens"),
    pytest.param("(" * 4_000 + "x1" + ")" * 4_000, "nested", id="4000-deep-parens"),
    pytest.param("-" * 9_000 + "x1", "nested", id="9000-unary-minus"),
    pytest.param("x1+" * 333_000 + "x2", "characters", id="1MB-expression"),
    pytest.param("+".join(["x1"] * 2_500), "nodes", id="2500-terms"),
    pytest.param("1" * 400 + "*x1", "digits", id="400-digit-integer"),
    pytest.param("1234567890123456*x1", "digits", id="16-digit-integer"),
    pytest.param("1e400*x1", "infinity", id="1e400"),
    pytest.param("x1 - 1e400", "infinity", id="minus-1e400"),
    pytest.param("exp(exp(exp(1000)))", "overflows", id="exp-overflow"),
    pytest.param("x1*1e300*1e300", "float range", id="product-overflow"),
    pytest.param("1/(x1 - x1)", "divides by zero", id="division-by-zero"),
    pytest.param("log(0)", "undefined", id="log-zero"),
    pytest.param("sqrt(-1)", "complex", id="sqrt-negative"),
    pytest.param("__import__('os').system('touch pwned')", "not allowed", id="import-os"),
    pytest.param("open('pwned', 'w')", "not an allowed function", id="open"),
    pytest.param("x1.__class__", "attribute", id="dunder-attribute"),
    pytest.param("x1 # comment", "'#'", id="comment"),
    pytest.param("x1\nx2", "single valid expression", id="two-lines"),
]
"""Refused wherever an expression is accepted."""

EXPRESSION_SLOTS = [
    "plant.equations[1]",
    "command.r",
    "uncertainty.matched",
    "uncertainty.unmatched[1]",
]


@pytest.mark.parametrize("slot", EXPRESSION_SLOTS)
@pytest.mark.parametrize("expression, reason", EXPRESSION_BOMBS)
def test_expression_bombs_in_files_are_refused_naming_the_key(
    write, tmp_path, monkeypatch, slot, expression, reason
):
    monkeypatch.chdir(tmp_path)
    doc = with_key(FULL_DOC, slot, expression)
    path = write(doc)
    assert_refused(path, f"{path}: {slot}: ", reason)
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]  # nothing ran


@pytest.mark.parametrize(
    "equation",
    [
        pytest.param("theta1*(x1 + x2 + 1)**64 + theta2*x1 + u", id="trinomial-64"),
        pytest.param("theta1*((x1 + x2 + 1)**8 + 1)**8 + theta2*x1 + u", id="nested-powers"),
        pytest.param("theta1*(x1 + 1)**64*(x2 + 1)**64 + theta2*x1 + u", id="product-of-powers"),
        pytest.param(
            "theta1*sin((x1 + x2 + x1*x2 + 1)**16) + theta2*x1 + u", id="inside-a-function"
        ),
    ],
)
def test_equations_that_multiply_out_enormously_are_refused(write, equation):
    """The structure analysis expands every equation: (x1 + x2 + 1)**64 has 2145 terms, which
    kept it busy for many minutes before this limit."""
    path = write(with_key(LESSON_DOC, "plant.equations[1]", equation))
    assert_refused(path, "plant.equations[1]", f"more than {MAX_EXPANDED_TERMS} terms")


def test_a_long_sum_of_functions_loads_quickly():
    """A 700-character valid scenario should not occupy the loader for seconds."""
    terms = " + ".join(f"sin({k}*x1)" for k in range(1, 41))
    doc = with_key(LESSON_DOC, "plant.equations[1]", f"theta1*({terms}) + theta2*x1*x2 + u")
    with hang_guard():
        ma.load_scenario(doc)


def test_moderate_powers_still_load():
    design = ma.load_scenario(
        with_key(LESSON_DOC, "plant.equations[1]", "theta1*(x1 + 1)**3 + theta2*x1*x2 + u")
    )
    assert str(design.plant.regressor[0]) == "x1**3 + 3*x1**2 + 3*x1 + 1"


# --- declared names -------------------------------------------------------------------------

PARAMETERS = {"theta1": 1.2, "theta2": -0.4}
LESSON_F2 = "theta1*sin(x1) + theta2*x1*x2 + u"


@pytest.mark.parametrize(
    "changes, fragments",
    [
        pytest.param(
            {"plant.parameters": {"sin": 1.2, "theta2": -0.4}},
            ["plant.parameters.sin", "function sin()"],
            id="parameter-sin",
        ),
        pytest.param(
            {"plant.parameters": {"pi": 1.2, "theta2": -0.4}},
            ["plant.parameters.pi", "constant pi"],
            id="parameter-pi",
        ),
        pytest.param(
            {"plant.states": ["exp", "x2"]}, ["plant.states[0]", "function exp()"], id="state-exp"
        ),
        pytest.param({"plant.input": "sqrt"}, ["plant.input", "function sqrt()"], id="input-sqrt"),
        pytest.param(
            {"plant.states": ["x1", "t"]}, ["plant.states[1]", "reserved for time"], id="state-t"
        ),
        pytest.param({"plant.input": "t"}, ["plant.input", "reserved for time"], id="input-t"),
        pytest.param(
            {"plant.parameters": {"t": 1.2, "theta2": -0.4}},
            ["plant.parameters.t", "reserved for time"],
            id="parameter-t",
        ),
        pytest.param(
            {"plant.states": ["x1", "x1"]},
            ["plant.states[1]", "declared twice", "plant.states[0]"],
            id="state-twice",
        ),
        pytest.param(
            {"plant.parameters": {"x1": 1.2, "theta2": -0.4}},
            ["plant.parameters.x1", "declared twice", "plant.states[0]"],
            id="parameter-is-a-state",
        ),
        pytest.param(
            {"plant.input": "x2"},
            ["plant.input", "declared twice", "plant.states[1]"],
            id="input-is-a-state",
        ),
        pytest.param(
            {"plant.parameters": {"u": 1.2, "theta2": -0.4}},
            ["plant.parameters.u", "declared twice", "plant.input"],
            id="parameter-is-the-input",
        ),
        pytest.param(
            {"plant.states": ["x1", "lambda"]}, ["plant.states[1]", "keyword"], id="keyword"
        ),
        pytest.param(
            {"plant.states": ["x1", "__class__"]}, ["plant.states[1]", "'_'"], id="dunder-name"
        ),
        pytest.param(
            {"plant.states": ["x1", "x 2"]}, ["plant.states[1]", "identifier"], id="space"
        ),
        pytest.param({"plant.states": ["x1", ""]}, ["plant.states[1]", "empty"], id="empty-name"),
        pytest.param(
            {"plant.states": ["x1", "x" * 65]}, ["plant.states[1]", "65 characters"], id="long"
        ),
        pytest.param(
            {"plant.equations": ["x2", "theta1*sin(x1) + theta2*x1*x2 + u + theta3"]},
            ["plant.equations[1]", "undeclared name 'theta3'"],
            id="undeclared-parameter",
        ),
        pytest.param(
            {"plant.equations": ["x2", "theta1*Sin(x1) + theta2*x1*x2 + u"]},
            ["plant.equations[1]", "did you mean 'sin'"],
            id="capitalised-function",
        ),
    ],
)
def test_names_that_shadow_or_clash_are_refused(write, changes, fragments):
    doc = LESSON_DOC
    for dotted, value in changes.items():
        doc = with_key(doc, dotted, value)
    assert_refused(write(doc), *fragments)


@pytest.mark.parametrize(
    "changes, fragments",
    [
        pytest.param(
            {"plant.states": ["ｘ1", "x2"]},
            ["plant.states[0]", "FULLWIDTH LATIN SMALL LETTER X", "read as 'x'"],
            id="fullwidth-state",
        ),
        pytest.param(
            {"plant.parameters": {"thet\u04301": 1.2, "theta2": -0.4}},
            ["plant.parameters.thet\u04301", "CYRILLIC SMALL LETTER A"],
            id="cyrillic-parameter",
        ),
        pytest.param(
            {"plant.parameters": {"θ1": 1.2, "theta2": -0.4}},
            ["GREEK SMALL LETTER THETA", "spell it 'theta'"],
            id="greek-parameter",
        ),
        pytest.param(
            {"plant.equations": ["x2", "thet\u04301*sin(x1) + theta2*x1*x2 + u"]},
            ["plant.equations[1]", "CYRILLIC SMALL LETTER A", "column 5"],
            id="cyrillic-in-equation",
        ),
        pytest.param(
            {"plant.equations": ["x2", "theta1*ｓｉｎ(x1) + theta2*x1*x2 + u"]},
            ["plant.equations[1]", "FULLWIDTH LATIN SMALL LETTER S", "read as 's'"],
            id="fullwidth-function",
        ),
        pytest.param(
            {"plant.equations": ["x2", "theta1*sin(x1)\u200b + theta2*x1*x2 + u"]},
            ["plant.equations[1]", "ZERO WIDTH SPACE", "column 15"],
            id="zero-width-space",
        ),
        pytest.param(
            {"command.r": "0.8*sin(0.7*t)\u00a0+ 0.35*sin(1.9*t)"},
            ["command.r", "NO-BREAK SPACE"],
            id="no-break-space",
        ),
        pytest.param(
            {"command.r": "\u202e0.8*sin(0.7*t)"},
            ["command.r", "RIGHT-TO-LEFT OVERRIDE"],
            id="bidi-override",
        ),
        pytest.param(
            {"plant.states": ["x1", "x\u200b2"]},
            ["plant.states[1]", "ZERO WIDTH SPACE"],
            id="zero-width-in-name",
        ),
        pytest.param(
            {"adaptation.law": "gr\u0430dient"},
            ["adaptation.law", "did you mean 'gradient'"],
            id="cyrillic-law-name",
        ),
    ],
)
def test_unicode_look_alikes_are_refused(write, changes, fragments):
    doc = LESSON_DOC
    for dotted, value in changes.items():
        doc = with_key(doc, dotted, value)
    assert_refused(write(doc), *fragments)


def test_look_alike_table_names_are_unknown_keys(write):
    text = LESSON_TEXT.replace("[plant]", '["pl\u0430nt"]')
    assert_refused(write(text), "pl\u0430nt: unknown key in the top level", "did you mean 'plant'")
    assert_refused(write(LESSON_TEXT.replace("[plant]", "[plаnt]")), "not valid TOML")


# --- TOML edge cases ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, fragment",
    [
        pytest.param("[plant\nstates = 1\n", "not valid TOML", id="unclosed-table"),
        pytest.param('name = "unterminated\n', "not valid TOML", id="unterminated-string"),
        pytest.param("name = 'a'\nname = 'b'\n", "not valid TOML", id="duplicate-key"),
        pytest.param(LESSON_TEXT + "\n[plant]\n", "not valid TOML", id="duplicate-table"),
        pytest.param("= 1\n", "not valid TOML", id="missing-key"),
        pytest.param("name\n", "not valid TOML", id="missing-value"),
        pytest.param("x = [1, 2\n", "not valid TOML", id="unclosed-array"),
        pytest.param("x = { a = 1\n", "not valid TOML", id="unclosed-inline-table"),
        pytest.param("x = 1979-13-45\n", "not valid TOML", id="impossible-date"),
        pytest.param("x = 0x\n", "not valid TOML", id="bad-hex"),
        pytest.param("x = 1" + "0" * 5_000 + "\n", "not valid TOML", id="5000-digit-integer"),
        pytest.param("x = " + "[" * 50_000 + "]" * 50_000 + "\n", "nested too deeply", id="deep"),
        pytest.param(LESSON_TEXT.replace("\n", "\r"), "not valid TOML", id="bare-cr"),
        pytest.param("\ufeff" + LESSON_TEXT, "not valid TOML", id="byte-order-mark"),
        pytest.param(LESSON_TEXT.replace("rk4", "rk\x004"), "not valid TOML", id="nul-byte"),
        pytest.param("", "missing table", id="empty-file"),
        pytest.param(" \n\t\n", "missing table", id="whitespace-only"),
        pytest.param("# a comment\n", "missing table", id="comment-only"),
    ],
)
def test_malformed_toml_names_the_file(write, text, fragment):
    path = write(text)
    assert_refused(path, f"{path}: ", fragment)


@pytest.mark.parametrize(
    "content, fragment",
    [
        pytest.param(bytes(range(256)) * 4, "not UTF-8 text (byte 128)", id="binary-garbage"),
        pytest.param("name = 'caf\xe9'\n".encode("latin-1"), "not UTF-8", id="latin-1"),
        pytest.param(LESSON_TEXT.encode("utf-16"), "not UTF-8", id="utf-16"),
        pytest.param(b"name = '\xed\xa0\x80'\n", "not UTF-8", id="encoded-surrogate"),
        pytest.param(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "not UTF-8", id="png-header"),
    ],
)
def test_binary_and_non_utf8_files_are_refused(write, content, fragment):
    path = write(content)
    assert_refused(path, f"{path}: ", fragment)


def test_a_directory_is_not_a_scenario(tmp_path):
    assert_refused(tmp_path, f"{tmp_path}: is a directory")
    assert_refused(str(tmp_path), "is a directory")


def test_a_huge_file_is_refused_without_being_parsed(write):
    """A 2 MiB file of dense arrays would take tomllib seconds; it is refused unread."""
    path = write(LESSON_TEXT + "x = [" + "0," * MAX_SCENARIO_BYTES + "]\n")
    assert_refused(path, f"{path}: larger than {MAX_SCENARIO_BYTES:,} bytes")


def test_huge_scenario_text_is_refused():
    assert_refused(LESSON_TEXT + "#" * MAX_SCENARIO_BYTES, "characters, more than the")


@pytest.mark.skipif(
    not Path("/dev/zero").exists() or sys.platform == "win32", reason="needs /dev/zero and rlimits"
)
def test_an_endless_device_is_read_only_up_to_the_limit(tmp_path):
    """In a subprocess capped at 3 GiB of address space, so that a regression (reading the whole
    device) fails with MemoryError there instead of exhausting this machine's memory."""
    code = (
        "import resource\n"
        "resource.setrlimit(resource.RLIMIT_AS, (3 * 1024**3, 3 * 1024**3))\n"
        "import mrac_analysis as ma\n"
        "try:\n"
        "    ma.load_scenario('/dev/zero')\n"
        "except ma.exceptions.ScenarioError as error:\n"
        "    print(error)\n"
    )
    threads = {name: "1" for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    result = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=SUBPROCESS_SECONDS,
        cwd=tmp_path,
        env={**os.environ, **threads},
    )
    assert result.returncode == 0, result.stderr[-500:]
    assert result.stdout.startswith(f"/dev/zero: larger than {MAX_SCENARIO_BYTES:,} bytes")


def test_a_long_array_is_refused_by_its_length_first(write, monkeypatch):
    """About 0.9 MiB of array: its length is checked before its entries are converted.

    Counted, not timed: the entries of the long array are never converted one by one (the
    parser's own time for 0.9 MiB varies with the machine's load)."""
    from mrac_analysis import validation

    converted: list[str] = []
    original = validation.as_number

    def counting(value: Any, *, key: str, **options: Any) -> float:
        converted.append(key)
        return original(value, key=key, **options)

    monkeypatch.setattr(validation, "as_number", counting)
    ma.load_scenario(write(LESSON_TEXT))  # the counter sees the entries of a valid state
    assert "plant.initial_state[1]" in converted, converted
    converted.clear()
    path = write(LESSON_TEXT.replace("[0.8, -0.3]", "[" + "0," * 300_000 + "]"))
    assert_refused(path, "plant.initial_state: expected 2 entries, got 300000")
    assert not [key for key in converted if key.startswith("plant.initial_state[")]


SCALAR_KEYS = ["simulation.dt", "simulation.t_final", "plant.parameters.theta1", "actuator.limit"]
VECTOR_KEYS = [
    "plant.initial_state",
    "reference_model.B",
    "reference_model.initial_state",
    "adaptation.initial_estimate",
    "uncertainty.noise.std",
]
MATRIX_KEYS = ["reference_model.A", "adaptation.Q", "adaptation.gamma"]
STRING_KEYS = [
    "name",
    "title",
    "plant.input",
    "adaptation.law",
    "simulation.method",
    "actuator.mode",
]
STRING_LIST_KEYS = ["plant.states", "plant.equations"]
TABLE_KEYS = [
    "plant",
    "reference_model",
    "command",
    "adaptation",
    "simulation",
    "uncertainty",
    "actuator",
    "experiments",
    "plant.parameters",
    "uncertainty.noise",
]


def _wrong_types() -> Iterator[Any]:
    day = datetime.date(1979, 5, 27)
    value: Any
    for key in SCALAR_KEYS:
        for value, label in [("0.1", "string"), ([0.1], "list"), ({"a": 0.1}, "table")]:
            yield pytest.param(key, value, key, id=f"{key}={label}")
        yield pytest.param(key, True, key, id=f"{key}=bool")
        yield pytest.param(key, day, key, id=f"{key}=date")
    for key in VECTOR_KEYS:
        for value, label in [
            ("0.1", "string"),
            ({"a": 0.1}, "table"),
            ([[0.1, 0.2]], "list-of-lists"),
            ([[0.1], [0.2]], "column"),
            ([0.1], "too-short"),
            ([0.1, 0.2, 0.3], "too-long"),
            (["a", "b"], "strings"),
            ([], "empty"),
            ([True, False], "bools"),
        ]:
            yield pytest.param(key, value, key, id=f"{key}={label}")
    for key in MATRIX_KEYS:
        for value, label in [
            ("[[1, 0], [0, 1]]", "string"),
            ({"a": 1}, "table"),
            ([1, 0, 0, 1], "flat-4"),
            ([[1, 0], [0]], "ragged"),
            ([[[1], [0]], [[0], [1]]], "three-deep"),
            ([[1, 0, 0], [0, 1, 0]], "2x3"),
            ([[1, 0]], "1x2"),
            ([], "empty"),
            ([[]], "empty-row"),
            ([[1, "0"], ["0", 1]], "string-entries"),
        ]:
            yield pytest.param(key, value, key, id=f"{key}={label}")
        # For 2 states: reference_model.A is checked against B, Q and Gamma against n and p.
        yield pytest.param(key, np.eye(3).tolist(), key.split(".")[0], id=f"{key}=3x3")
    for key in STRING_KEYS:
        for value, label in [(5, "int"), (["x"], "list"), ({"a": "x"}, "table"), (True, "bool")]:
            yield pytest.param(key, value, key, id=f"{key}={label}")
    for key in STRING_LIST_KEYS:
        for value, label in [
            ("x1", "string"),
            ([1, 2], "numbers"),
            ([["x1"], "x2"], "nested"),
            ({"a": "x1"}, "table"),
            ([], "empty"),
        ]:
            yield pytest.param(key, value, key, id=f"{key}={label}")
        yield pytest.param(key, ["x1"], "plant.equations: ", id=f"{key}=one-entry")
    for key in TABLE_KEYS:
        for value, label in [(5, "int"), ("x", "string"), ([1, 2], "list"), ([{"a": 1}], "array")]:
            yield pytest.param(key, value, key.split(".")[-1], id=f"{key}={label}")


@pytest.mark.parametrize("dotted, value, fragment", list(_wrong_types()))
def test_wrong_types_everywhere_name_the_key(write, dotted, value, fragment):
    assert_refused(write(with_key(FULL_DOC, dotted, value)), fragment)


@pytest.mark.parametrize("literal", [math.inf, -math.inf, math.nan], ids=["inf", "-inf", "nan"])
@pytest.mark.parametrize("dotted", list(numeric_leaves(FULL_DOC)))
def test_non_finite_literals_in_every_numeric_key(write, dotted, literal):
    """TOML allows inf, -inf and nan; no numeric key does."""
    message = assert_refused(write(with_key(FULL_DOC, dotted, literal)), f"{dotted}: ")
    assert re.search(r"finite|whole number", message), message


@pytest.mark.parametrize(
    "dotted, literal",
    [("command.r", math.inf), ("uncertainty.matched", -math.inf), ("uncertainty.unmatched[0]", 0)],
)
def test_numbers_where_expressions_go(write, dotted, literal):
    doc = with_key(FULL_DOC, dotted, literal)
    if math.isfinite(literal):
        assert ma.load_scenario(write(doc)).uncertainty.unmatched[0].is_zero
    else:
        assert_refused(write(doc), f"{dotted}: expected a finite number")


@pytest.mark.parametrize(
    "dotted", ["simulation.dt", "plant.parameters.theta1", "reference_model.A[1][0]"]
)
def test_integers_beyond_the_float_range(write, dotted):
    """TOML integers have no size limit; 10**400 cannot become a float."""
    path = write(with_key(FULL_DOC, dotted, 10**400))
    assert_refused(path, f"{dotted}: ", "401-digit integer")


def test_integers_beyond_the_float_range_in_law_options(write):
    doc = with_key(with_key(LESSON_DOC, "adaptation.law", "sigma"), "adaptation.sigma", 10**400)
    assert_refused(write(doc), "adaptation.sigma")


@pytest.mark.parametrize(
    "table, fragment",
    [
        ("plant", "plant.states: required key is missing"),
        ("reference_model", "reference_model.A: required key is missing"),
        ("command", "command.r: required key is missing"),
        ("adaptation", "adaptation.gamma: required key is missing"),
        ("simulation", "simulation.dt: required key is missing"),
        ("plant.parameters", "plant.parameters: expected a non-empty table"),
        ("uncertainty.noise", "uncertainty.noise.std: required key is missing"),
    ],
)
def test_empty_tables(write, table, fragment):
    assert_refused(write(with_key(FULL_DOC, table, {})), fragment)


@pytest.mark.parametrize("table", ["uncertainty", "actuator", "experiments"])
def test_empty_optional_tables_are_the_defaults(write, table):
    from mrac_analysis.experiments.config import experiments_config

    design = ma.load_scenario(write(with_key(LESSON_DOC, table, {})))
    assert design.uncertainty.is_ideal
    assert design.actuator.limit is None
    # The defaults of docs/report.md ("[experiments]"), written out here: every experiment
    # (the companion too, the scenario keeping the lesson's name), problem 7's gains,
    # problem 5's zero command, section 8.2's steps, no variants settings.
    config = experiments_config(design)
    assert config.run == (
        "nominal",
        "gain_sweep",
        "excitation",
        "sample_period",
        "variants",
        "companion",  # the lesson's name: its report answers the lesson's problems
        "concurrent_learning",
        "margins",
    )
    assert config.gammas == ((2, 2), (8, 8), (30, 30))
    assert dict(config.commands) == {"zero": "0"}
    assert config.pe_window is None
    assert config.dts == (1e-2, 5e-3, 2e-3, 1e-3, 5e-4)
    assert config.variants_scenario is None and dict(config.variants_options) == {}


@pytest.mark.parametrize(
    "table", ["plant", "reference_model", "command", "adaptation", "simulation"]
)
def test_missing_required_tables(write, table):
    assert_refused(write(without_key(LESSON_DOC, table)), f"[{table}]: missing table")


@pytest.mark.parametrize(
    "table",
    [
        "",
        "plant",
        "reference_model",
        "command",
        "adaptation",
        "simulation",
        "uncertainty",
        "actuator",
        "uncertainty.noise",
    ],
)
def test_extra_keys_at_every_level(write, table):
    dotted = f"{table}.colour" if table else "colour"
    message = assert_refused(write(with_key(FULL_DOC, dotted, "blue")), f"{dotted}: unknown key")
    assert "valid keys:" in message


def test_unknown_keys_under_experiments_are_refused_at_load(write):
    """The report's table is checked when the scenario loads, like every other table."""
    doc = with_key(LESSON_DOC, "experiments", {"anything": {"nested": [1, "two"]}})
    message = assert_refused(write(doc), "experiments.anything: unknown key in [experiments]")
    assert "valid keys: run, gain_sweep" in message
    doc = with_key(LESSON_DOC, "experiments", {"gain_sweep": {"gamas": [[2, 2]]}})
    assert_refused(write(doc), "experiments.gain_sweep.gamas", "did you mean 'gammas'?")


def test_non_string_keys_in_python_documents():
    """TOML keys are always strings; a Python document may hold anything."""
    assert_refused({**LESSON_DOC, 5: 1}, "keys must be strings", "5 (int)")
    assert_refused(with_key(LESSON_DOC, "plant", {**LESSON_DOC["plant"], None: 1}), "[plant]")
    assert_refused(with_key(LESSON_DOC, "uncertainty.noise", {1: 2}), "keys must be strings")


# --- Gamma and Q ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "dotted, value, fragment",
    [
        ("adaptation.gamma", [[8, 1], [0, 8]], "must be symmetric"),
        ("adaptation.gamma", [[8, 1e-9], [0, 8]], "must be symmetric"),
        ("adaptation.Q", [[1, 0.5], [0, 1]], "must be symmetric"),
        ("adaptation.gamma", [8, -8], "positive definite"),
        ("adaptation.gamma", [8, 0], "positive definite"),
        ("adaptation.gamma", -1, "positive definite"),
        ("adaptation.gamma", [[8, 8], [8, 8]], "positive definite"),
        ("adaptation.gamma", [[1, 2], [2, 1]], "smallest eigenvalue is -1"),
        ("adaptation.Q", [[1, 0], [0, -1]], "positive definite"),
        ("adaptation.Q", [[0, 0], [0, 0]], "positive definite"),
        ("adaptation.Q", [[1e-300, 0], [0, -1e-300]], "positive definite"),
        ("adaptation.Q", [1, 1], "adaptation.Q"),
    ],
)
def test_non_symmetric_or_indefinite_gamma_and_q(write, dotted, value, fragment):
    assert_refused(write(with_key(LESSON_DOC, dotted, value)), f"{dotted}", fragment)


@pytest.mark.parametrize("dotted", ["adaptation.gamma", "adaptation.Q"])
def test_rounding_level_asymmetry_is_symmetrised_and_noted(write, dotted):
    design = ma.load_scenario(write(with_key(LESSON_DOC, dotted, [[8, 1e-15], [0, 8]])))
    matrix = design.gamma if dotted == "adaptation.gamma" else design.Q
    np.testing.assert_array_equal(matrix, matrix.T)
    np.testing.assert_allclose(matrix, [[8, 5e-16], [5e-16, 8]], rtol=0, atol=0)
    certificate = ma.lyapunov_certificate(design)
    note = f"{dotted} was symmetric only to 1.0e-15; symmetrised"
    assert any(note in n for n in certificate.notes), certificate.notes
    assert any(note in n for n in certificate.to_dict()["notes"])
    assert certificate.verified


# --- simulation settings --------------------------------------------------------------------


@pytest.mark.parametrize(
    "changes, fragment",
    [
        ({"simulation.dt": 0}, "simulation.dt: must be > 0"),
        ({"simulation.dt": 0.0}, "simulation.dt: must be > 0"),
        ({"simulation.dt": -0.0}, "simulation.dt: must be > 0"),
        ({"simulation.dt": -1e-3}, "simulation.dt: must be > 0"),
        ({"simulation.t_final": 0}, "simulation.t_final: must be > 0"),
        ({"simulation.t_final": -20.0}, "simulation.t_final: must be > 0"),
        ({"simulation.dt": 1e-300}, "simulation.max_steps = 1e+08"),
        ({"simulation.dt": 5e-324}, "simulation.max_steps = 1e+08"),
        ({"simulation.dt": 30.0}, "whole number of steps"),
        ({"simulation.record_every": 0}, "simulation.record_every"),
        ({"simulation.record_every": -5}, "simulation.record_every"),
        ({"simulation.record_every": 2**63}, "at most 2**63 - 1"),
        ({"simulation.record_every": 1.5}, "simulation.record_every"),
        ({"simulation.method": "sampled", "simulation.sample_period": 0}, "sample_period"),
        ({"simulation.method": "sampled", "simulation.sample_period": 1e-4}, "whole number"),
        ({"simulation.method": "sampled", "simulation.sample_period": 1e16}, "longer than"),
    ],
)
def test_bad_steps(write, changes, fragment):
    doc = LESSON_DOC
    for dotted, value in changes.items():
        doc = with_key(doc, dotted, value)
    assert_refused(write(doc), fragment)


def _suggested_record_every(message: str) -> int:
    match = re.search(r"record_every >= (\d+)", message)
    assert match, message
    return int(match.group(1))


@pytest.mark.parametrize("t_final", [1e5, 5e4, 41_297.762], ids=["1e8", "5e7", "edge"])
def test_trajectories_too_big_for_memory_are_refused_before_allocating(write, t_final):
    """At dt = 1 ms, 41297.762 s is the edge where the ratio of sizes alone falls one short:
    4 GiB / 104 bytes per sample (13 signals) = 41,297,762 samples, one fewer than recorded."""
    path = write(with_key(LESSON_DOC, "simulation.t_final", t_final))
    tracemalloc.start()
    try:
        message = assert_refused(path, "simulation: ", "recorded samples", "GiB")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 64 * 1024**2, peak
    limit = Limits().max_memory_bytes
    needed = re.search(r"need ([\d,]+) bytes", message)
    assert needed and int(needed.group(1).replace(",", "")) > limit
    keep = _suggested_record_every(message)
    doc = with_key(LESSON_DOC, "simulation.t_final", t_final)
    design = ma.load_scenario(with_key(doc, "simulation.record_every", keep))
    # Recorded: t, x (2), xm (2), thetahat (2), u, u_command, sigma, r and phi (2).
    assert design.simulation.n_recorded * 13 * 8 <= limit
    # The suggestion is the smallest that fits.
    assert_refused(with_key(doc, "simulation.record_every", keep - 1), "record_every >=")


def test_noise_for_every_step_is_counted_whatever_record_every_is(write):
    """The noise is drawn for every step up front, so record_every cannot make it fit."""
    doc = with_key(FULL_DOC, "simulation.t_final", 1e6)
    doc = with_key(doc, "simulation.record_every", 10**6)
    doc = with_key(doc, "simulation.max_steps", 10**9)
    assert ma.load_scenario(without_key(doc, "uncertainty.noise")).simulation.n_recorded == 1001
    # (1e9 + 1) steps x 2 states x 8 bytes = 14.9 GiB
    message = assert_refused(write(doc), "the noise of every step alone needs 14.9 GiB")
    assert "lengthen simulation.dt" in message


# --- the command line -----------------------------------------------------------------------

CLI_CASES = [
    pytest.param(bytes(range(256)), [], "not UTF-8", id="binary"),
    pytest.param("", [], "missing table", id="empty"),
    pytest.param("[plant\n", [], "not valid TOML", id="malformed"),
    pytest.param(
        with_key(LESSON_DOC, "plant.equations[1]", "x1**10**10"),
        [],
        "plant.equations[1]: ",
        id="tower",
    ),
    pytest.param(
        with_key(LESSON_DOC, "plant.equations[1]", "(" * 10_000 + "x1" + ")" * 10_000),
        [],
        "plant.equations[1]: ",
        id="deep-parentheses",
    ),
    pytest.param(
        with_key(LESSON_DOC, "plant.equations[1]", "theta1*(x1 + x2 + 1)**64 + u"),
        [],
        "plant.equations[1]: ",
        id="expansion",
    ),
    pytest.param(
        with_key(LESSON_DOC, "command.r", "1e400"), ["--json"], "command.r: ", id="1e400-certify"
    ),
    pytest.param(
        with_key(LESSON_DOC, "plant.parameters", {"sin": 1.2, "theta2": -0.4}),
        [],
        "plant.parameters.sin: ",
        id="shadowing",
    ),
    pytest.param(
        with_key(LESSON_DOC, "plant.states", ["x1", "x\u200b2"]),
        [],
        "plant.states[1]: ",
        id="zero-width",
    ),
    pytest.param(
        with_key(LESSON_DOC, "simulation.dt", math.nan), [], "simulation.dt: ", id="nan-dt"
    ),
    pytest.param(
        with_key(LESSON_DOC, "simulation.dt", 10**400), [], "simulation.dt: ", id="huge-int"
    ),
    pytest.param(
        with_key(LESSON_DOC, "adaptation.Q", [[1, 0.5], [0, 1]]),
        [],
        "adaptation.Q: ",
        id="asymmetric-Q",
    ),
    pytest.param(
        with_key(LESSON_DOC, "simulation.t_final", 1e5),
        [],
        "record_every >= ",
        id="too-long",
    ),
    pytest.param(
        with_key(LESSON_DOC, "reference_model.A", [[0, 1], [-4]]),
        [],
        "reference_model.A: ",
        id="ragged",
    ),
]


@pytest.mark.parametrize("command", ["simulate", "certify"])
@pytest.mark.parametrize("content, extra, fragment", CLI_CASES)
def test_cli_exits_2_with_one_line_naming_file_and_key(
    write, capsys, tmp_path, command, content, extra, fragment
):
    path = write(content)
    out_csv = tmp_path / "out.csv"
    args = [command, str(path)]
    args += ["--out", str(out_csv)] if command == "simulate" else extra
    assert_cli_refuses(args, capsys, f"{path}: ", fragment)
    assert not out_csv.exists()


def test_cli_refuses_a_directory(capsys, tmp_path):
    assert_cli_refuses(["simulate", str(tmp_path)], capsys, f"{tmp_path}: is a directory")


@pytest.mark.parametrize(
    "content, fragment",
    [
        pytest.param(bytes(range(256)) * 64, "not UTF-8 text", id="binary"),
        pytest.param(
            to_toml(with_key(LESSON_DOC, "plant.equations[1]", "2**2**2**2**2**30")),
            "plant.equations[1]: ",
            id="tower",
        ),
        pytest.param(None, "is a directory", id="directory"),
    ],
)
def test_python_m_exits_2_without_traceback(tmp_path, content, fragment):
    if content is None:
        path = tmp_path / "scenarios"
        path.mkdir()
    else:
        path = tmp_path / "hostile.toml"
        path.write_bytes(content if isinstance(content, bytes) else content.encode())
    result = subprocess.run(
        [sys.executable, "-m", "mrac_analysis", "simulate", str(path)],
        capture_output=True,
        text=True,
        timeout=SUBPROCESS_SECONDS,
        cwd=tmp_path,
        env={**os.environ, "MRAC_ANALYSIS_CACHE": str(tmp_path / "cache")},
    )
    assert result.returncode == 2, result.stderr
    assert result.stdout == ""
    assert "Traceback" not in result.stderr
    assert result.stderr.count("\n") == 1, result.stderr
    assert f"{path}: " in result.stderr and fragment in result.stderr, result.stderr
    assert not (tmp_path / "cache").exists()
