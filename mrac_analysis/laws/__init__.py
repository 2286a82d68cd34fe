"""Adaptive laws: one small type per file, registered here by name.

Adding a law is one new file and one line: :func:`register_law` (the built-in laws are registered
below). The law's class declares everything else (see :class:`AdaptiveLaw`); scenarios, the
robust-variants comparison, the studies, the report and the tests read it from the registry.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Mapping
from typing import Any

from ..exceptions import ScenarioError
from ..schema import suggestion
from .base import AdaptiveLaw, LawSymbols
from .concurrent import ConcurrentLearning
from .deadzone import DeadZone
from .emod import EModification
from .gradient import Gradient
from .mit import MITRule
from .normalized import Normalized
from .options import Option
from .projection import Projection
from .sigma import SigmaModification

__all__ = [
    "LAWS",
    "AdaptiveLaw",
    "ConcurrentLearning",
    "DeadZone",
    "EModification",
    "Gradient",
    "LawSymbols",
    "Normalized",
    "Option",
    "Projection",
    "SigmaModification",
    "default_laws",
    "law_from_options",
    "register_law",
]

LAWS: dict[str, type[AdaptiveLaw]] = {}
"""Registered adaptive laws by scenario name (fill it with :func:`register_law`)."""


def _importable(cls: type[AdaptiveLaw], role: str) -> None:
    """The kernel generator imports the law's numba functions by module and name."""
    fn = getattr(cls, role, None)
    if not callable(fn):
        raise TypeError(f"law {cls.__name__}: {role} must be a function, got {fn!r}")
    module = getattr(fn, "__module__", None)
    name = getattr(fn, "__name__", "")
    try:
        found = getattr(importlib.import_module(str(module)), name, None)
    except ImportError:
        found = None
    if found is not fn:
        raise TypeError(
            f"law {cls.__name__}: {role} {name!r} must be a module-level function of an "
            f"importable module (the kernel imports it as {module}.{name})"
        )


def register_law(cls: type[AdaptiveLaw]) -> type[AdaptiveLaw]:
    """Check that ``cls`` is a complete law and add it to :data:`LAWS` under ``cls.name``.

    Complete means: a concrete :class:`AdaptiveLaw` subclass (its sympy :meth:`~AdaptiveLaw.rate`
    written), a new non-empty ``name``, a ``guarantee`` and a ``reference``, ``update`` and
    ``post_step`` importable by module and name (how the kernel binds them), and comparison,
    example and gradient option sets its own options accept. Returns ``cls`` (usable as a class
    decorator).

    Raises
    ------
    TypeError
        If the class is incomplete, naming what is missing.
    ValueError
        If another class is registered under the same name.
    """
    if not (isinstance(cls, type) and issubclass(cls, AdaptiveLaw)):
        raise TypeError(f"register_law: expected an AdaptiveLaw subclass, got {cls!r}")
    if inspect.isabstract(cls):
        missing = ", ".join(sorted(getattr(cls, "__abstractmethods__", ())))
        raise TypeError(f"law {cls.__name__}: implement {missing}")
    name = getattr(cls, "name", None)
    if not isinstance(name, str) or not name or name != name.strip():
        raise TypeError(f"law {cls.__name__}: name must be a non-empty string, got {name!r}")
    for attribute in ("guarantee", "reference"):
        if not getattr(cls, attribute):
            raise TypeError(f"law {cls.__name__}: {attribute} must say something")
    for role in ("update", "post_step"):
        _importable(cls, role)
    if any(not isinstance(spec, Option) for spec in cls.option_specs):
        raise TypeError(f"law {cls.__name__}: option_specs must be Option objects")
    sets = [*cls.examples(2), *cls.gradient_options(2)]
    if cls.comparison_options.__func__ is AdaptiveLaw.comparison_options.__func__:  # type: ignore[attr-defined]
        sets.append(dict(cls.comparison))  # otherwise it needs a design
    for options in sets:
        cls.from_options(options).pack(2)
    if LAWS.get(name, cls) is not cls:
        raise ValueError(f"register_law: law {name!r} is already registered ({LAWS[name]!r})")
    LAWS[name] = cls
    return cls


for _cls in (
    Gradient,
    Projection,
    SigmaModification,
    EModification,
    DeadZone,
    Normalized,
    MITRule,
    ConcurrentLearning,
):
    register_law(_cls)


def default_laws() -> tuple[str, ...]:
    """The laws a comparison runs when neither the caller nor the scenario lists any: every
    registered law with ``compared = True``, in registration order."""
    return tuple(name for name, cls in LAWS.items() if cls.compared)


def law_from_options(
    name: str, options: Mapping[str, Any], *, key: str = "adaptation"
) -> AdaptiveLaw:
    """Look up law ``name`` and build it from its ``[adaptation]`` options."""
    try:
        cls = LAWS[name]
    except KeyError:
        hint = suggestion(name, LAWS, style="()")
        raise ScenarioError(
            f"{key}.law: unknown adaptive law {name!r}{hint}; valid: {', '.join(LAWS)}"
        ) from None
    return cls.from_options(options, key=key)
