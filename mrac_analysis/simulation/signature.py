"""The kernel's inputs and constants, described once.

:data:`KERNEL_ARGS` lists the numeric arguments of the compiled closed loop in order: name, kind,
shape (in the symbols below) and how a Monte Carlo batch passes it (one row per run, shared by
all runs, or only in a single run). From this one list

* :mod:`.codegen` prints the signatures and calls of ``run``, ``batch_member``, ``run_batch``
  and ``run_many`` into the generated module (the markers ``RUN_INPUTS``, ``BATCH_INPUTS`` and
  ``MEMBER_ARGUMENTS`` of ``_kernel_body.py`` and ``_kernel_entries.py``),
* :class:`~mrac_analysis.simulation.inputs.KernelInputs` and
  :class:`~mrac_analysis.simulation.inputs.BatchInputs` take their ``arguments()`` (their
  fields are checked against it at import), the batch is stacked and sliced,
* :func:`~mrac_analysis.simulation.inputs.check_inputs` checks every argument by name.

The integer codes and column indices the kernel and Python share (:data:`METHODS`,
:data:`SATURATION`, :data:`AUX_COLUMNS`, :data:`METRICS`) are defined here too and printed into
the generated module by :func:`constant_lines`, so nothing is mirrored by hand.

Shape symbols: ``n`` states, ``p`` estimates (of one input: with several inputs the estimate has
``p`` entries per input), ``q`` the plant's parameters (``p`` for a known input gain; the direct
form estimates ``[Theta; kx; kr]``), ``nu`` = ``n`` times the inputs (``B``, ``Bm`` and ``P B``
row-major), ``m`` = ``2 n + p * inputs`` (the augmented state ``[x, xm, thetahat]``, plus ``p``
filter states for a law with filters), ``params`` the
length of the law's packed options, ``state`` the length of the law's own state, ``rows`` the
noise rows (``n_steps + 1`` with noise, else any), ``jumps`` the command's jumps on the grid.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Literal

__all__ = [
    "AUX_COLUMNS",
    "BATCH_ARGS",
    "BATCH_OUTPUTS",
    "KERNEL_ARGS",
    "METHODS",
    "METRICS",
    "RUN_OUTPUTS",
    "SATURATION",
    "KernelArg",
    "check_fields",
    "constant_lines",
    "kernel_text",
]

Kind = Literal["real", "whole", "code", "flag", "array"]


@dataclass(frozen=True)
class KernelArg:
    """One argument of the kernel's ``run``.

    Attributes
    ----------
    name : str
        The argument's name in the kernel and the field of ``KernelInputs`` / ``BatchInputs``.
    kind : {"real", "whole", "code", "flag", "array"}
        A float, a whole number, an integer code (``METHODS`` / ``SATURATION``, checked as the
        structure), a bool, or a float64 array of ``shape``.
    shape : tuple of str
        An array's shape in the module's shape symbols (empty for a scalar).
    per_run : bool
        In a batch, one row per run (a scalar becomes a vector); else shared by every run.
    member : str or None
        For an argument of the single run only: the expression a batch member passes instead
        (``record_every = max(n_steps, 1)``: only the first and last samples are recorded).
    lowest : int
        The smallest allowed whole number.
    positive, infinite : bool
        A real (or per-run vector) must be > 0; may be inf.
    """

    name: str
    kind: Kind
    shape: tuple[str, ...] = ()
    per_run: bool = False
    member: str | None = None
    lowest: int = 0
    positive: bool = False
    infinite: bool = False

    @property
    def in_batch(self) -> bool:
        """Whether a batch takes this argument (the single run's record settings it does not)."""
        return self.member is None


KERNEL_ARGS: tuple[KernelArg, ...] = (
    KernelArg("dt", "real", positive=True),
    KernelArg("n_steps", "whole", lowest=0),
    KernelArg("record_every", "whole", lowest=1, member="max(n_steps, 1)"),
    KernelArg("method", "code"),
    KernelArg("sample_ratio", "whole", lowest=1),
    KernelArg("z0", "array", ("m",), per_run=True),
    KernelArg("theta", "array", ("q",), per_run=True),
    KernelArg("kx", "array", ("n",), per_run=True),
    KernelArg("kr", "real", per_run=True),
    KernelArg("Am", "array", ("n", "n"), per_run=True),
    KernelArg("bm", "array", ("nu",), per_run=True),
    KernelArg("b", "array", ("nu",)),
    KernelArg("Pb", "array", ("nu",), per_run=True),
    KernelArg("gamma", "array", ("p", "p"), per_run=True),
    KernelArg("law_params", "array", ("params",), per_run=True),
    KernelArg("law_state0", "array", ("state",), per_run=True),
    KernelArg("limit", "real", per_run=True, positive=True, infinite=True),
    KernelArg("saturation", "code"),
    KernelArg("noise", "array", ("rows", "n")),
    KernelArg("has_noise", "flag"),
    KernelArg("jump_steps", "array", ("jumps",)),
    KernelArg("jump_shift", "real", positive=True),
    # The actuator between the saturated control and the plant (K_ACTUATOR, _kernel_actuator.py):
    # a transport delay of whole steps, a first-order lag (inf: none), an input-gain factor.
    KernelArg("actuator_dynamics", "flag"),
    KernelArg("delay_steps", "whole", lowest=0),
    KernelArg("bandwidth", "real", positive=True, infinite=True),
    KernelArg("input_gain", "real", positive=True),
    # The controller's discrete reference model (K_DISCRETE_REF): xm[k+1] = Ad xm[k] + Bd r[k]
    # (+ Bh (u - u_cmd) with the hedge), zeros when the continuous one is integrated.
    KernelArg("discrete_ref", "flag"),
    KernelArg("Ad", "array", ("n", "n"), per_run=True),
    KernelArg("Bd", "array", ("nu",), per_run=True),
    KernelArg("Bh", "array", ("nu",), per_run=True),
)
"""The arguments of the kernel's ``run``, in order (before its output buffers)."""

BATCH_ARGS: tuple[KernelArg, ...] = tuple(arg for arg in KERNEL_ARGS if arg.in_batch)
"""The arguments of ``run_batch`` / ``run_many`` / ``batch_member`` (before their outputs)."""

RUN_OUTPUTS = ("rec_t", "rec_z", "rec_aux", "metrics", "status")
"""The output buffers of ``run``, after its inputs."""

BATCH_OUTPUTS = ("final", "metrics", "status")
"""The output buffers of ``run_batch`` / ``run_many``, after their inputs."""

METHODS = {"rk4": 0, "sampled": 1}
"""``simulation.method`` -> the kernel's ``method`` code (``METHOD_RK4``, ``METHOD_SAMPLED``)."""

SATURATION = {"clip": 0, "freeze": 1, "hedge": 2}
"""``actuator.mode`` -> the kernel's ``saturation`` code (``SAT_CLIP``, ...)."""

AUX_COLUMNS = ("u", "u_cmd", "sigma", "r")
"""Columns of the auxiliary record: applied and commanded control, ``e^T P b``, command."""

METRICS = (
    "peak_e",
    "int_e2",
    "peak_u",
    "time_sat",
    "max_theta",
    "fit_n",
    "fit_t",
    "fit_y",
    "fit_tt",
    "fit_ty",
)
"""Entries of the metrics vector ``run`` accumulates (``M_PEAK_E``, ...; see ``metrics``)."""

# The markers of the kernel's fixed text that codegen replaces with argument lists.
_MARKERS = ("RUN_INPUTS", "BATCH_INPUTS", "MEMBER_ARGUMENTS")


def _member(arg: KernelArg) -> str:
    if arg.member is not None:
        return arg.member
    return f"{arg.name}[j]" if arg.per_run else arg.name


def constant_lines() -> list[str]:
    """The shared constants as module lines (``METHOD_RK4 = 0``, ``AUX_U = 0``, ``N_AUX = 4``)."""
    lines = ["# codes and indices shared with Python (simulation.signature)"]
    lines += [f"METHOD_{name.upper()} = {code!r}" for name, code in METHODS.items()]
    lines += [f"SAT_{name.upper()} = {code!r}" for name, code in SATURATION.items()]
    lines += [f"AUX_{name.upper()} = {k!r}" for k, name in enumerate(AUX_COLUMNS)]
    lines.append(f"N_AUX = {len(AUX_COLUMNS)!r}")
    lines += [f"M_{name.upper()} = {k!r}" for k, name in enumerate(METRICS)]
    lines.append(f"N_METRICS = {len(METRICS)!r}")
    return lines


def kernel_text(body: str) -> str:
    """``body`` (the kernel's fixed text, ``_kernel_body.py`` and ``_kernel_entries.py``) with
    its argument-list markers replaced.

    ``RUN_INPUTS`` becomes ``run``'s inputs, ``BATCH_INPUTS`` a batch's, ``MEMBER_ARGUMENTS`` the
    arguments a batch member passes to ``run`` (row ``j`` of each per-run array).
    """
    import re

    lists = {
        "RUN_INPUTS": ", ".join(arg.name for arg in KERNEL_ARGS),
        "BATCH_INPUTS": ", ".join(arg.name for arg in BATCH_ARGS),
        "MEMBER_ARGUMENTS": ", ".join(_member(arg) for arg in KERNEL_ARGS),
    }
    for marker in _MARKERS:
        if not re.search(rf"\b{marker}\b", body):
            raise ValueError(f"kernel body: the marker {marker} is missing")
    for name, outputs in (("run", RUN_OUTPUTS), ("run_batch", BATCH_OUTPUTS)):
        inputs = "RUN_INPUTS" if name == "run" else "BATCH_INPUTS"
        if f"def {name}({inputs}, {', '.join(outputs)}):" not in body:
            raise ValueError(f"kernel body: {name} does not end with the outputs {outputs}")
    return re.sub(r"\b(" + "|".join(_MARKERS) + r")\b", lambda hit: lists[hit.group(1)], body)


def check_fields(cls: type, args: tuple[KernelArg, ...], extra: tuple[str, ...] = ()) -> None:
    """Raise TypeError unless the dataclass ``cls`` has exactly a field per argument (plus
    ``extra``): a missing or misspelt input fails at import, by name, not in compiled code."""
    have = [f.name for f in fields(cls)]
    want = [arg.name for arg in args] + list(extra)
    missing = [name for name in want if name not in have]
    unknown = [name for name in have if name not in want]
    if missing or unknown:
        raise TypeError(
            f"{cls.__name__} does not match the kernel's inputs: missing {missing}, "
            f"not an input {unknown}"
        )
