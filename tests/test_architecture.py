"""The shape of the package: no import cycle, no module over the line budget.

Both read the source (``ast``), import nothing of the package, and name every offender, so one
failure lists all that is left to fix. That ``import mrac_analysis`` and the CLI stay light
(no control, cvxpy, matplotlib, numba or sympy) is ``test_cli.test_help_and_import_stay_light``.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "mrac_analysis"

MAX_MODULE_LINES = 450
"""Longest module, in lines: one idea per file (the issue's guide is about 400)."""


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict[str, Path]:
    return {module_name(path): path for path in sorted(PACKAGE.rglob("*.py"))}


def _is_type_checking(test: ast.expr) -> bool:
    """``if TYPE_CHECKING:`` or ``if typing.TYPE_CHECKING:``."""
    if isinstance(test, ast.Name):
        return test.id == "TYPE_CHECKING"
    return isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"


def runtime_imports(tree: ast.AST) -> Iterator[ast.Import | ast.ImportFrom]:
    """Every import statement that can run: at module level, in functions and classes, in
    ``try`` and ``if`` blocks, except the body of ``if TYPE_CHECKING:`` (its ``else`` runs)."""
    stack: list[ast.AST] = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
            continue
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            stack.extend(node.orelse)
            continue
        stack.extend(ast.iter_child_nodes(node))


def imported_modules(name: str, text: str, known: set[str], *, is_package: bool) -> set[str]:
    """The package's modules that module ``name`` imports at run time.

    ``from . import x`` and ``from .a import x`` count ``a.x`` when it is a module, else ``a``;
    importing a submodule also runs its packages' ``__init__``, which are counted too.
    """
    package = name if is_package else name.rpartition(".")[0]
    found: set[str] = set()
    for node in runtime_imports(ast.parse(text)):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        else:
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            targets = [
                f"{target}.{alias.name}" if f"{target}.{alias.name}" in known else target
                for alias in node.names
            ]
        for target in targets:
            parts = target.split(".")
            for end in range(1, len(parts) + 1):
                prefix = ".".join(parts[:end])
                if prefix in known and prefix != name and not name.startswith(prefix + "."):
                    found.add(prefix)
    return found


def import_graph() -> dict[str, set[str]]:
    mods = modules()
    known = set(mods)
    return {
        name: imported_modules(
            name, path.read_text(encoding="utf-8"), known, is_package=path.name == "__init__.py"
        )
        for name, path in mods.items()
    }


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def describe_cycle(component: list[str], graph: dict[str, set[str]]) -> str:
    inside = set(component)
    edges = "; ".join(f"{name} -> {', '.join(sorted(graph[name] & inside))}" for name in component)
    return f"{len(component)} modules import each other: {edges}"


def test_the_package_has_no_import_cycle() -> None:
    graph = import_graph()
    found = cycles(graph)
    assert not found, "import cycles (TYPE_CHECKING imports do not count):\n" + "\n".join(
        describe_cycle(component, graph) for component in found
    )


def test_no_module_is_over_the_line_budget() -> None:
    lengths = {
        name: len(path.read_text(encoding="utf-8").splitlines()) for name, path in modules().items()
    }
    over = sorted((n, name) for name, n in lengths.items() if n > MAX_MODULE_LINES)
    assert not over, f"modules over {MAX_MODULE_LINES} lines: " + ", ".join(
        f"{name} ({n})" for n, name in over
    )


# --- the checks themselves, on small made-up packages --------------------------------------


def _graph_of(sources: dict[str, str]) -> dict[str, set[str]]:
    """The graph of a made-up package: module name -> source; a name without a dot, or one
    another name extends, is a package."""
    known = set(sources)
    return {
        name: imported_modules(
            name, text, known, is_package=any(other.startswith(name + ".") for other in known)
        )
        for name, text in sources.items()
    }


def test_a_cycle_through_a_function_level_import_is_found() -> None:
    graph = _graph_of(
        {
            "pkg": "",
            "pkg.a": "from .b import f\n",
            "pkg.b": "def f():\n    from .a import g\n",
            "pkg.c": "from . import a\n",
            "pkg.sub": "",
            "pkg.sub.m": "",
            "pkg.d": "from .sub.m import h\nimport os\n",
        }
    )
    assert graph["pkg.c"] == {"pkg.a"}  # its own package is not a dependency
    # Importing pkg.sub.m runs pkg/sub/__init__ first: both count; the standard library does not.
    assert graph["pkg.d"] == {"pkg.sub", "pkg.sub.m"}
    assert cycles(graph) == [["pkg.a", "pkg.b"]]


def test_type_checking_imports_do_not_count_but_their_else_does() -> None:
    graph = _graph_of(
        {
            "pkg": "",
            "pkg.a": "from .b import f\n",
            "pkg.b": (
                "import typing\nfrom typing import TYPE_CHECKING\n"
                "if TYPE_CHECKING:\n    from .a import g\n"
                "if typing.TYPE_CHECKING:\n    from . import a\n"
            ),
        }
    )
    assert cycles(graph) == []
    otherwise = "if TYPE_CHECKING:\n    pass\nelse:\n    from .a import g\n"
    graph["pkg.b"] = imported_modules("pkg.b", otherwise, set(graph), is_package=False)
    assert cycles(graph) == [["pkg.a", "pkg.b"]]


@pytest.mark.parametrize(
    ("graph", "expected"),
    [
        ({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}, [["a", "b", "c"]]),
        ({"a": {"b"}, "b": set(), "c": {"d"}, "d": {"c"}}, [["c", "d"]]),
        ({"a": {"b"}, "b": {"c"}, "c": set()}, []),
    ],
)
def test_cycles_are_the_strongly_connected_components(graph, expected) -> None:
    assert cycles(graph) == expected


def test_the_walk_sees_the_package() -> None:
    graph = import_graph()
    assert {"mrac_analysis", "mrac_analysis.schema", "mrac_analysis.scenario"} <= set(graph)
    assert "mrac_analysis.schema" in graph["mrac_analysis.scenario"]
    assert graph["mrac_analysis.schema"] <= {
        "mrac_analysis",
        "mrac_analysis.exceptions",
        "mrac_analysis.limits",
        "mrac_analysis.validation",
    }
