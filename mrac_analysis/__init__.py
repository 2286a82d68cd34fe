"""mrac_analysis: model-reference adaptive control of nonlinear plants linear in their parameters.

The public API (imported lazily so ``import mrac_analysis`` stays fast)::

    import mrac_analysis as ma
    design = ma.load_scenario()              # the built-in lesson; or a path / TOML text
    print(design.structure)                  # parameters, regressor, A, b, h
    traj = ma.simulate(design)               # Trajectory
    traj.to_csv("lesson.csv")
    cert = ma.lyapunov_certificate(design)   # P, exact P, residual, verified
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ._version import __version__

# name -> module that defines it; resolved on first attribute access (PEP 562).
_EXPORTS: dict[str, str] = {
    "load_scenario": "mrac_analysis.scenario",
    "make_design": "mrac_analysis.scenario",
    "BUILTIN_SCENARIOS": "mrac_analysis.scenario",
    "Design": "mrac_analysis.design",
    "analyse_structure": "mrac_analysis.structure",
    "MatchedPlant": "mrac_analysis.structure",
    "ReferenceModel": "mrac_analysis.reference",
    "ideal_gains": "mrac_analysis.reference",
    "simulate": "mrac_analysis.simulation",
    "Trajectory": "mrac_analysis.simulation",
    "RunMetrics": "mrac_analysis.simulation",
    "lyapunov_certificate": "mrac_analysis.certificates",
    "lmi_certificate": "mrac_analysis.certificates",
    "excitation_certificate": "mrac_analysis.certificates",
    "decrease_certificate": "mrac_analysis.certificates",
    "certify": "mrac_analysis.certificates",
    "LAWS": "mrac_analysis.laws",
    "compare_csv": "mrac_analysis.compare",
}
_SUBMODULES = ("exceptions", "laws", "certificates", "simulation", "experiments", "report")

__all__ = [
    "BUILTIN_SCENARIOS",
    "LAWS",
    "Design",
    "MatchedPlant",
    "ReferenceModel",
    "RunMetrics",
    "Trajectory",
    "__version__",
    "analyse_structure",
    "certify",
    "compare_csv",
    "decrease_certificate",
    "excitation_certificate",
    "ideal_gains",
    "lmi_certificate",
    "load_scenario",
    "lyapunov_certificate",
    "make_design",
    "simulate",
]

if TYPE_CHECKING:
    from .certificates import (
        certify,
        decrease_certificate,
        excitation_certificate,
        lmi_certificate,
        lyapunov_certificate,
    )
    from .compare import compare_csv
    from .design import Design
    from .laws import LAWS
    from .reference import ReferenceModel, ideal_gains
    from .scenario import BUILTIN_SCENARIOS, load_scenario, make_design
    from .simulation import RunMetrics, Trajectory, simulate
    from .structure import MatchedPlant, analyse_structure


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    if name in _SUBMODULES:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module 'mrac_analysis' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*__all__, *_SUBMODULES])
