"""Property tests (issue 7): whatever a scenario holds, the loader returns a Design or raises a
ScenarioError; nothing else escapes, nothing is executed, and no file appears on disk.

Three generators: (a) expression strings, from a grammar mixing allowed and forbidden tokens
(plus arbitrary text), placed in every expression slot of a valid scenario; (b) scenario documents,
random or mutated from a valid one, with junk keys, values of every type and random nesting;
(c) TOML text, random, from a TOML-like grammar, or a mutated valid file.

"Nothing is executed" is checked three ways: an audit hook records any ``compile`` of a string
other than by ``ast.parse``, any execution of code compiled from a string, any file opened for
writing and any process started; payloads in the grammar would create a file if run; and the
working directory and the kernel cache directory stay empty. Loading never compiles or writes a
kernel (only ``simulate`` does), so these tests stop at loading.

Sized to run in about 20 s; ``-m slow`` runs the long profile.
"""

from __future__ import annotations

import ast
import contextlib
import copy
import datetime
import math
import re
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import sympy
import sympy.parsing.sympy_parser
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scenario_docs import FULL_DOC, LESSON_DOC, LESSON_TEXT

import mrac_analysis as ma
from mrac_analysis.design import Design
from mrac_analysis.exceptions import ScenarioError
from mrac_analysis.expressions import FUNCTIONS
from mrac_analysis.laws import LAWS
from mrac_analysis.scenario import _TABLES

# The grammar builds long strings on purpose (3,000-deep nesting); hypothesis warns of their repr.
pytestmark = pytest.mark.filterwarnings("ignore:Generating overly large repr")

QUICK = settings(
    max_examples=300,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
LONG = settings(
    max_examples=1_500,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


LAW_OPTIONS = sorted({option for law in LAWS.values() for option in law.options})
VALID_KEYS = sorted({key for keys in _TABLES.values() for key in keys} | set(LAW_OPTIONS))


# --- watching for execution -----------------------------------------------------------------

_WATCH: dict[str, Any] = {"on": False, "installed": False, "events": []}
_SUSPICIOUS = ("os.system", "subprocess.Popen", "os.exec", "os.spawn", "os.posix_spawn", "os.fork")
_SYMPY_DIRECTORY = str(Path(sympy.__file__).parent)
_SYMPY_PARSER = str(Path(sympy.parsing.sympy_parser.__file__))


def _audit(event: str, args: tuple[Any, ...]) -> None:
    if not _WATCH["on"]:
        return
    if event == "compile":
        caller = sys._getframe(1).f_code
        source = args[0]
        # ast.parse is how expressions are read; anything else compiling a string is not.
        if isinstance(source, str | bytes) and caller.co_filename != ast.__file__:
            text = source.decode("utf-8", "replace") if isinstance(source, bytes) else source
            _WATCH["events"].append((event, caller.co_filename, text[:200]))
    elif event == "exec":
        code = args[0]
        if getattr(code, "co_filename", "") == "<string>":
            _WATCH["events"].append((event, code.co_name, ""))
    elif event == "open":
        mode = args[1] if len(args) > 1 and isinstance(args[1], str) else "r"
        if any(flag in mode for flag in "wax+"):
            _WATCH["events"].append((event, str(args[0]), mode))
    elif event.startswith(_SUSPICIOUS):
        _WATCH["events"].append((event, repr(args)[:80], ""))


def _sympy_internal(event: tuple[str, str, str]) -> bool:
    """Strings sympy compiles for itself, which never hold scenario text.

    sympy's polynomial code generates small functions with ``exec`` (text made from the number of
    generators), and ``sympy.nsimplify``, which the structure analysis applies to float input
    gains, sympifies strings such as ``"Integer (1 )"`` built from a float. Only the parser
    (``sympy_parser``) would evaluate arbitrary text: what it is given must be made of sympy
    names and numbers alone; a scenario name such as ``x1`` would appear as ``Symbol ('x1' )``.
    """
    kind, where, text = event
    if kind != "compile" or not where.startswith(_SYMPY_DIRECTORY):
        return False
    if where != _SYMPY_PARSER:
        return True
    names = set(re.findall(r"[A-Za-z_]\w*", text)) - {"from", "import", "sympy"}
    return all(hasattr(sympy, name) for name in names)


@contextlib.contextmanager
def watched() -> Iterator[None]:
    # Audit hooks cannot be removed: install it on first use only (not at import, so that a run
    # that never watches has none), and it stays a no-op while ``_WATCH["on"]`` is False.
    if not _WATCH["installed"]:
        sys.addaudithook(_audit)
        _WATCH["installed"] = True
    _WATCH["events"] = []
    _WATCH["on"] = True
    try:
        yield
    finally:
        _WATCH["on"] = False
    events = _WATCH["events"]
    internal = [e for e in events if _sympy_internal(e)]
    executed = [e for e in events if e[0] == "exec"]
    other = [e for e in events if e[0] != "exec" and not _sympy_internal(e)]
    assert other == [], events
    assert len(executed) <= len(internal), events


@pytest.fixture
def sandbox(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty working directory, also the (never created) kernel cache's parent."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MRAC_ANALYSIS_CACHE", str(tmp_path / "kernel-cache"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg-cache"))
    return tmp_path


def load_or_refuse(source: Any, sandbox: Path) -> Design | None:
    """The property: a Design or a ScenarioError, nothing run, nothing written."""
    try:
        with watched():
            design = ma.load_scenario(source)
    except ScenarioError as error:
        assert str(error), "a ScenarioError must say what is wrong"
        design = None
    else:
        assert isinstance(design, Design)
        assert design.simulation.n_steps >= 1
        assert np.all(np.linalg.eigvalsh(design.gamma) > 0)
        assert np.all(np.isfinite(design.initial_state))
    assert list(sandbox.iterdir()) == []
    return design


def test_the_watch_sees_execution(sandbox):
    """The checks above would notice eval, exec and file writes."""
    with pytest.raises(AssertionError, match="exec"), watched():
        exec("1 + 1")
    with pytest.raises(AssertionError, match="open"), watched():
        (sandbox / "x").write_text("x")
    with watched():
        ast.parse("x1 + 1", mode="eval")
    (sandbox / "x").unlink()


# --- (a) expressions ------------------------------------------------------------------------

_NAMES = ["x1", "x2", "u", "theta1", "theta2", "t", "pi", "e", "E", "I", "oo", "nan", "inf"]
_NUMBERS = ["0", "1", "2", "0.5", "1e-3", "1e300", "1e308", "1e400", "1e-400", "5e-324", "0.0"]
_ODD_LITERALS = [
    "123456789012345678",
    "9" * 400,
    "0x1F",
    "0o17",
    "0b101",
    "1_000",
    "1j",
    "1e",
    ".5",
    "5.",
    "True",
    "None",
    "...",
    "'s'",
    "b'x'",
    "f'{x1}'",
]
_HOSTILE = [
    "__import__('os').system('touch pwned')",
    "open('pwned', 'w')",
    "exec(\"open('pwned', 'w')\")",
    "eval('1')",
    "breakpoint()",
    "x1.__class__.__bases__",
    "().__class__",
    "[c for c in ().__class__.__base__.__subclasses__()]",
    "lambda: 0",
    "(y := 1)",
    "x1 if x2 else u",
    "x1[0]",
    "{x1}",
    "[x1]",
    "(x1, x2)",
    "*x1",
    "globals()",
    "getattr(x1, 'real')",
]
_LOOK_ALIKES = ["ｓｉｎ(x1)", "x\u200b1", "thet\u04301", "θ1", "x1\u00a0", "\u202ex1", "ｘ1"]
_CHARACTERS = ["#", "\n", "\\", "$", "`", "?", "!", ";", ":", "\t", "\x00", "\x7f", " ", ","]
_FUNCTION_NAMES = [*FUNCTIONS, "Sin", "foo", "eval", "exec", "open", "print", "getattr", "type"]
_BINARY = ["+", "-", "*", "/", "**", "%", "//", "@", "<<", ">>", "&", "|", "^", "and", "or"]
_BINARY += ["==", "<", "is", "in", "if"]
_UNARY = ["-", "+", "~", "not "]

atoms = st.one_of(
    st.sampled_from(_NAMES),
    st.sampled_from(_NUMBERS),
    st.sampled_from(_ODD_LITERALS),
    st.sampled_from(_HOSTILE),
    st.sampled_from(_LOOK_ALIKES),
    st.integers(-(10**20), 10**20).map(str),
    st.floats(allow_nan=False).map(repr),
)


def _grow(inner: st.SearchStrategy[str]) -> st.SearchStrategy[str]:
    return st.one_of(
        st.tuples(inner, st.sampled_from(_BINARY), inner).map(" ".join),
        st.tuples(st.sampled_from(_UNARY), inner).map("".join),
        st.tuples(st.sampled_from(_FUNCTION_NAMES), inner).map(lambda p: f"{p[0]}({p[1]})"),
        st.tuples(st.sampled_from(_FUNCTION_NAMES), inner, inner).map(
            lambda p: f"{p[0]}({p[1]}, {p[2]})"
        ),
        inner.map(lambda s: f"({s})"),
        st.tuples(inner, st.integers(-70, 70)).map(lambda p: f"({p[0]})**{p[1]}"),
        st.tuples(inner, st.sampled_from(_CHARACTERS), inner).map("".join),
    )


grammar_expressions = st.recursive(atoms, _grow, max_leaves=12)
expressions = st.one_of(
    grammar_expressions,
    st.text(max_size=60),
    st.text(alphabet=st.characters(min_codepoint=32, max_codepoint=126), max_size=60),
    st.tuples(st.integers(1, 3_000), st.sampled_from(["(", "-", "sin(", "x1+", "x1**2**"])).map(
        lambda p: p[1] * p[0] + "x1"
    ),
)
EXPRESSION_SLOTS = [
    ("plant", "equations", 0),
    ("plant", "equations", 1),
    ("command", "r", None),
    ("uncertainty", "matched", None),
    ("uncertainty", "unmatched", 0),
    ("uncertainty", "unmatched", 1),
]


def _with_expression(slot: tuple[str, str, int | None], expression: str) -> dict[str, Any]:
    doc = copy.deepcopy(FULL_DOC)
    table, key, index = slot
    if index is None:
        doc[table][key] = expression
    else:
        doc[table][key][index] = expression
    return doc


@QUICK
@given(slot=st.sampled_from(EXPRESSION_SLOTS), expression=expressions)
def test_any_expression_gives_a_design_or_a_scenario_error(sandbox, slot, expression):
    load_or_refuse(_with_expression(slot, expression), sandbox)


@pytest.mark.slow
@LONG
@given(slot=st.sampled_from(EXPRESSION_SLOTS), expression=expressions)
def test_any_expression_long(sandbox, slot, expression):
    load_or_refuse(_with_expression(slot, expression), sandbox)


@QUICK
@given(expression=grammar_expressions)
def test_valid_plant_expressions_keep_the_declared_parameters(sandbox, expression):
    """When a grammar expression is accepted in the plant, the structure is the declared one."""
    equation = f"theta1*x1 + theta2*x2 + u + ({expression})"
    design = load_or_refuse(_with_expression(("plant", "equations", 1), equation), sandbox)
    if design is not None:
        assert design.plant.parameter_names == ("theta1", "theta2")
        assert design.plant.b[0] == 0.0  # the input still reaches only the second state


# --- (b) documents --------------------------------------------------------------------------

keys = st.one_of(
    st.sampled_from(VALID_KEYS),
    st.text(max_size=12),
    st.sampled_from(["", " ", "plant ", "Plant", "pl\u0430nt", "__class__", "0"]),
    st.integers(-2, 2),
)
leaves = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**20), 10**20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, 1, -1, 2**63, 1e-320, math.inf, -math.inf, math.nan]),
    st.text(max_size=20),
    st.sampled_from([*_NAMES, *_HOSTILE[:4], *LAWS, "rk4", "sampled", "clip", "hedge"]),
    st.dates(),
    st.just(datetime.time(7, 32)),
)
values = st.recursive(
    leaves,
    lambda children: st.one_of(
        st.lists(children, max_size=4), st.dictionaries(keys, children, max_size=4)
    ),
    max_leaves=10,
)
random_documents = st.dictionaries(
    st.one_of(st.sampled_from(_TABLES[""]), keys),
    st.one_of(values, st.dictionaries(keys, values, max_size=6)),
    max_size=8,
)


def _paths(node: Any, prefix: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    """Every key and list index in a document, as a tuple path."""
    items: Any = node.items() if isinstance(node, dict) else enumerate(node)
    for key, value in items:
        yield (*prefix, key)
        if isinstance(value, dict | list) and value:
            yield from _paths(value, (*prefix, key))


def _parent(doc: Any, path: tuple[Any, ...]) -> Any:
    for part in path[:-1]:
        doc = doc[part]
    return doc


@st.composite
def mutated_documents(draw: st.DrawFn) -> dict[str, Any]:
    """The full valid document with one to four random edits: replace, delete or add a key."""
    doc = copy.deepcopy(draw(st.sampled_from([LESSON_DOC, FULL_DOC])))
    for _ in range(draw(st.integers(1, 4))):
        paths = list(_paths(doc))
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = _parent(doc, path)
        action = draw(st.sampled_from(["replace", "delete", "add"]))
        if action == "replace":
            parent[path[-1]] = draw(values)
        elif action == "delete":
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[draw(keys)] = draw(values)
        else:
            parent.append(draw(values))
    return doc


@QUICK
@given(document=st.one_of(random_documents, mutated_documents()))
def test_any_document_gives_a_design_or_a_scenario_error(sandbox, document):
    load_or_refuse(document, sandbox)


@pytest.mark.slow
@LONG
@given(document=st.one_of(random_documents, mutated_documents()))
def test_any_document_long(sandbox, document):
    load_or_refuse(document, sandbox)


# --- (c) TOML text --------------------------------------------------------------------------

_TOML_VALUES = [
    "1",
    "-0",
    "+1.5",
    "1e400",
    "inf",
    "-inf",
    "nan",
    "+nan",
    "0x1F",
    "0o7",
    "0b1",
    "1_000",
    "1" * 30,
    "1" + "0" * 5_000,
    "true",
    "false",
    '"x1"',
    "'x1'",
    '"""a\nb"""',
    "'''a'''",
    '"\\u0000"',
    '"\\uD800"',
    "1979-05-27",
    "1979-05-27T07:32:00Z",
    "07:32:00",
    "[]",
    "[[]]",
    "[1, 'a', [2]]",
    "{}",
    "{ a = 1 }",
    "{ std = [0.01, 0.01], seed = 7 }",
    "[[0, 1], [-4, -3]]",
    '["x2", "u"]',
    "[" * 300 + "]" * 300,
]
_TOML_KEYS = [*VALID_KEYS, "a.b", '"quoted key"', "'literal'", "1", "-", "pl\u0430nt", ""]
_TOML_HEADERS = [f"[{t}]" for t in _TABLES if t] + ["[plant.parameters]", "[[simulation]]", "[]"]

toml_lines = st.one_of(
    st.tuples(st.sampled_from(_TOML_KEYS), st.sampled_from(_TOML_VALUES)).map(" = ".join),
    st.tuples(st.sampled_from(_TOML_KEYS), expressions).map(lambda p: f"{p[0]} = {p[1]!r}"),
    st.sampled_from(_TOML_HEADERS),
    st.text(max_size=30),
    st.just("# comment"),
    st.just(""),
)
grammar_toml = st.lists(toml_lines, max_size=12).map("\n".join)


@st.composite
def mutated_toml(draw: st.DrawFn) -> str:
    """The lesson's file with random slices deleted, text inserted or lines shuffled."""
    text = LESSON_TEXT
    for _ in range(draw(st.integers(1, 3))):
        action = draw(st.sampled_from(["delete", "insert", "swap", "duplicate"]))
        position = draw(st.integers(0, len(text)))
        if action == "delete":
            text = text[:position] + text[position + draw(st.integers(1, 40)) :]
        elif action == "insert":
            insertion = draw(st.one_of(st.text(max_size=10), st.sampled_from(_TOML_VALUES)))
            text = text[:position] + insertion + text[position:]
        else:
            lines = text.split("\n")
            i, j = (draw(st.integers(0, len(lines) - 1)) for _ in range(2))
            if action == "swap":
                lines[i], lines[j] = lines[j], lines[i]
            else:
                lines.insert(j, lines[i])
            text = "\n".join(lines)
    return text


def _as_text(text: str) -> str:
    """load_scenario reads a string as TOML (not a path) when it has a newline or '='."""
    return text if re.search("[\n=]", text) else text + "\n"


@QUICK
@given(text=st.one_of(st.text(), grammar_toml, mutated_toml()))
def test_any_toml_text_gives_a_design_or_a_scenario_error(sandbox, text):
    load_or_refuse(_as_text(text), sandbox)


@pytest.mark.slow
@LONG
@given(text=st.one_of(st.text(), grammar_toml, mutated_toml()))
def test_any_toml_text_long(sandbox, text):
    load_or_refuse(_as_text(text), sandbox)
