"""The validated, typed description of one MRAC experiment: plant, reference model, law, settings.

A :class:`Design` is what every other room consumes. Build one from a scenario file or text
(:func:`mrac_analysis.load_scenario`) or in Python (:func:`mrac_analysis.make_design`); both go
through the same validation.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Literal

import numpy as np
import sympy

from ._typing import Float1D, Float2D
from .exceptions import ScenarioError
from .laws import AdaptiveLaw
from .limits import Limits, check_actuator, recorded_samples
from .lyapunov_equation import lyapunov_matrix
from .reference import IdealGains, ReferenceModel
from .stepsize import check_reference_step
from .structure import MatchedPlant
from .validation import as_matrix, as_number, as_positive_definite, as_vector

__all__ = [
    "Actuator",
    "Design",
    "Noise",
    "SimulationSettings",
    "Uncertainty",
    "discrete_reference",
    "frozen_array",
]

TIME = sympy.Symbol("t", real=True)
"""The time symbol shared by commands and disturbances."""


def frozen_array(value: np.ndarray) -> np.ndarray:
    """``value`` as a read-only float64 array that owns its data (copied unless it already is).

    A read-only view of a writable array is copied too: its owner could still change it.
    """
    if (
        isinstance(value, np.ndarray)
        and value.dtype == np.float64
        and not value.flags.writeable
        and value.base is None
        and value.flags.c_contiguous
    ):
        return value
    out = np.array(value, dtype=np.float64, order="C", copy=True)
    out.setflags(write=False)
    return out


def _frozen_fields(obj: Any, names: tuple[str, ...]) -> Any:
    """``obj`` (a frozen dataclass) with its array fields ``names`` read-only (``obj`` itself when
    they already are)."""
    frozen = {name: frozen_array(getattr(obj, name)) for name in names}
    if all(frozen[name] is getattr(obj, name) for name in names):
        return obj
    return dataclasses.replace(obj, **frozen)


@dataclass(frozen=True)
class SimulationSettings:
    """Fixed-step integration settings (lesson section 8).

    ``method = "rk4"`` integrates the augmented state ``[x, xm, thetahat]`` by RK4 at ``dt``;
    ``"sampled"`` integrates plant and reference model by RK4 at ``dt`` while the controller and a
    forward-Euler estimator run every ``sample_period`` with zero-order hold (section 8.1).
    ``reference_model = "discrete"`` (sampled only): the controller carries its own reference
    model, advanced once per sample by its exact zero-order-hold discretisation
    (:func:`discrete_reference`); the recorded ``xm`` holds ``xm[k]`` between samples.
    ``record_every`` keeps every k-th sample (and the last); metrics still see every step.
    ``limits`` bound the work of a run, a sweep and the certificates (:mod:`mrac_analysis.limits`).
    """

    dt: float
    t_final: float
    method: Literal["rk4", "sampled"] = "rk4"
    sample_period: float | None = None
    record_every: int = 1
    limits: Limits = field(default_factory=Limits)
    reference_model: Literal["continuous", "discrete"] = "continuous"

    @property
    def n_steps(self) -> int:
        """Number of integration steps ``round(t_final / dt)``."""
        return round(self.t_final / self.dt)

    @property
    def sample_ratio(self) -> int:
        """Integration steps per controller sample (1 for ``rk4``)."""
        if self.method != "sampled" or self.sample_period is None:
            return 1
        return round(self.sample_period / self.dt)

    @property
    def n_recorded(self) -> int:
        """Samples the trajectory keeps: every ``record_every``-th step and the last."""
        return recorded_samples(self.n_steps, self.record_every)


@dataclass(frozen=True)
class Noise:
    """Gaussian measurement noise added to the state the controller sees, held over each step."""

    std: Float1D
    seed: int


@dataclass(frozen=True, eq=False)
class Uncertainty:
    """Conditions unknown to the controller (issue: robust laws; lesson section 6.1).

    ``matched`` enters with ``u`` through ``b``; ``unmatched`` adds to each state's derivative.
    """

    matched: sympy.Expr = sympy.S.Zero
    unmatched: tuple[sympy.Expr, ...] = ()
    noise: Noise | None = None

    @property
    def is_ideal(self) -> bool:
        """True when the plant is exactly the declared, noise-free one."""
        return bool(
            self.matched.is_zero
            and all(term.is_zero for term in self.unmatched)
            and self.noise is None
        )


@dataclass(frozen=True)
class Actuator:
    """Actuator limit ``|u| <= limit`` and how the adaptive loop treats saturation; and what
    the controller does not know: a transport ``delay`` (seconds, a multiple of ``dt``), a
    first-order lag ``ua_dot = bandwidth (u - ua)`` (rad/s, None: none) and an input-gain
    factor ``gain``. The controller's ``u`` is saturated, then delayed, lagged and scaled on
    its way to the plant (see ``simulation/_kernel_actuator.py``)."""

    limit: float | None = None
    mode: Literal["clip", "freeze", "hedge"] = "clip"
    delay: float = 0.0
    bandwidth: float | None = None
    gain: float = 1.0

    @property
    def dynamics(self) -> bool:
        """Whether anything sits between the saturated control and the plant (a kernel of its
        own, ``K_ACTUATOR``; the defaults compile today's kernel)."""
        return self.delay != 0.0 or self.bandwidth is not None or self.gain != 1.0

    def delay_steps(self, dt: float) -> int:
        """The delay in integration steps (checked to be whole when the design is built)."""
        return round(self.delay / dt)


@dataclass(frozen=True, eq=False)
class Design:
    """Everything one simulation needs, validated.

    Every array of a design (its own and those of ``plant``, ``reference`` and ``gains``) is a
    read-only copy checked for shape and finiteness when the design is built, also by
    :func:`dataclasses.replace`: an in-place edit cannot desynchronise the cached certificates
    or reach the compiled kernel. ``gamma`` and ``Q`` must be symmetric positive definite, and
    ``simulation.dt`` must lie inside RK4's stability region for the eigenvalues of ``Am``
    (:func:`~mrac_analysis.stepsize.check_reference_step`, which also warns when it is
    inaccurate).

    Attributes
    ----------
    name, title : str
        Scenario identifiers.
    plant : MatchedPlant
        The structure found by :func:`~mrac_analysis.structure.analyse_structure`.
    reference : ReferenceModel
        ``(Am, bm, r(t), xm(0))``.
    gains : IdealGains
        ``kx*, kr*`` from the matching equations.
    law : AdaptiveLaw
        The adaptive law with its options.
    gamma, Q : ndarray
        Adaptation gain ``Gamma`` (p x p) and Lyapunov weight ``Q`` (n x n), symmetric positive
        definite.
    initial_state, initial_estimate : ndarray
        ``x(0)`` and ``thetahat(0)``.
    simulation, uncertainty, actuator
        Settings.
    document : dict
        The normalised scenario document this design was built from (JSON-ready); editing a copy
        and rebuilding is how sweeps vary keys.
    notes : tuple of str
        Remarks from validation (symmetrised matrices, ...).

    Raises
    ------
    ScenarioError
        Naming the field, what was expected and what was received.
    """

    name: str
    title: str
    plant: MatchedPlant
    reference: ReferenceModel
    gains: IdealGains
    law: AdaptiveLaw
    gamma: Float2D
    Q: Float2D
    initial_state: Float1D
    initial_estimate: Float1D
    simulation: SimulationSettings
    uncertainty: Uncertainty = field(default_factory=Uncertainty)
    actuator: Actuator = field(default_factory=Actuator)
    document: dict[str, Any] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        n, p, m = self.plant.n_states, self.plant.n_parameters, self.plant.n_inputs
        # Several inputs: B, Bm and Kx* have one column per input, Kr* is m x m.
        columns: tuple[int, ...] = (n,) if m == 1 else (n, m)
        shapes: dict[str, tuple[Any, tuple[int, ...]]] = {
            "plant.A": (self.plant.A, (n, n)),
            "plant.b": (self.plant.b, columns),
            "plant.theta": (self.plant.theta, (p,)),
            "reference.Am": (self.reference.Am, (n, n)),
            "reference.bm": (self.reference.bm, columns),
            "reference.initial_state": (self.reference.initial_state, (n,)),
            "gains.kx": (self.gains.kx, columns),
            "initial_state": (self.initial_state, (n,)),
            "initial_estimate": (self.initial_estimate, (p,)),
        }
        if m > 1:
            shapes["gains.kr"] = (self.gains.kr, (m, m))
        for key, (value, shape) in shapes.items():
            _check_shape(value, key=key, shape=shape)
        kr = np.asarray(self.gains.kr)
        if m == 1 and (kr.shape != () or not np.isreal(kr) or not np.isfinite(kr)):
            raise ScenarioError(f"gains.kr: expected a finite number, got {self.gains.kr!r}")
        gamma, _ = as_positive_definite(_square(self.gamma, "gamma", p), key="gamma", size=p)
        Q, _ = as_positive_definite(_square(self.Q, "Q", n), key="Q", size=n, allow_diagonal=False)
        object.__setattr__(self, "gamma", gamma)
        object.__setattr__(self, "Q", Q)
        self._freeze()
        settings = self.simulation
        as_number(settings.dt, key="simulation.dt", positive=True)
        as_number(settings.t_final, key="simulation.t_final", positive=True)
        if settings.method not in ("rk4", "sampled"):
            raise ScenarioError(
                f"simulation.method: must be 'rk4' or 'sampled', got {settings.method!r}"
            )
        if settings.reference_model != "continuous" and (
            settings.reference_model != "discrete" or settings.method != "sampled"
        ):
            raise ScenarioError(
                "simulation.reference_model: must be 'continuous' or 'discrete' (discrete only "
                f"with method = 'sampled'), got {settings.reference_model!r} with method = "
                f"{settings.method!r}"
            )
        check_reference_step(self.reference.Am, settings.dt, settings.t_final)
        check_actuator(self.actuator, settings.dt, settings.t_final, settings.limits)

    def _freeze(self) -> None:
        """Make every array of the design (and of its plant, reference and gains) read-only."""
        set_field = object.__setattr__
        for name in ("gamma", "Q", "initial_state", "initial_estimate"):
            set_field(self, name, frozen_array(getattr(self, name)))
        plant_arrays: tuple[str, ...] = ("A", "b", "theta")
        if self.plant.declared_values is not None:
            plant_arrays += ("declared_values",)
        set_field(self, "plant", _frozen_fields(self.plant, plant_arrays))
        set_field(self, "reference", _frozen_fields(self.reference, ("Am", "bm", "initial_state")))
        gain_arrays = ("kx",) if self.plant.n_inputs == 1 else ("kx", "kr")
        set_field(self, "gains", _frozen_fields(self.gains, gain_arrays))

    def __setstate__(self, state: dict[str, Any]) -> None:
        # Unpickled numpy arrays are writable again (a design sent to a sweep's workers).
        self.__dict__.update(state)
        self._freeze()

    @property
    def structure(self) -> MatchedPlant:
        """Alias of :attr:`plant`: the structure analysis result."""
        return self.plant

    @property
    def time_symbol(self) -> sympy.Symbol:
        """The symbol ``t`` used in ``r(t)`` and disturbances."""
        return TIME

    @cached_property
    def scenario_hash(self) -> str:
        """SHA-256 of the canonical JSON of :attr:`document` (for reproducibility records)."""
        text = json.dumps(self.document, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    @cached_property
    def P(self) -> Float2D:
        """The Lyapunov matrix ``P`` of ``Am^T P + P Am = -Q``
        (:func:`~mrac_analysis.lyapunov_equation.lyapunov_matrix`, read-only): the ``P`` the
        simulation runs with and the Lyapunov certificate verifies
        (:func:`mrac_analysis.lyapunov_certificate`)."""
        P = lyapunov_matrix(self.reference.Am, self.Q)
        P.setflags(write=False)
        return P

    @cached_property
    def discrete_reference(self) -> tuple[Float2D, Float2D, Float2D]:
        """``(Ad, Bd, Bh)`` of the controller's own reference model at the sample period ``Ts``
        (:func:`discrete_reference`; ``Bm``'s and ``B``'s columns, read-only), used with
        ``simulation.reference_model = "discrete"``."""
        settings = self.simulation
        ts = settings.dt * settings.sample_ratio
        return discrete_reference(self.reference.Am, self.reference.bm, self.plant.b, ts)

    def control_law_terms(self, channel: int = 0) -> tuple[sympy.Expr, ...]:
        """The terms of ``u = kx^T x + kr r - h(x) - thetahat^T phi(x)`` in the lesson's order
        (section 3), zero terms left out; ``thetahat_i`` are symbols ``<theta_i>_hat``
        (:func:`mrac_analysis.equations.control_law_terms`); with several inputs, those of
        input ``channel``."""
        from .equations import control_law_terms

        return control_law_terms(self, channel)

    def control_law(self) -> sympy.Expr:
        """``u = kx^T x + kr r - h(x) - thetahat^T phi(x)`` with ``thetahat_i`` symbols."""
        from .equations import control_law

        return control_law(self)

    def summary(self) -> str:
        """Readable description of the design: the card ``certify`` prints
        (:func:`mrac_analysis.design_text.design_card`)."""
        from .design_text import design_card

        return design_card(self)

    def __str__(self) -> str:
        return self.summary()

    def _repr_markdown_(self) -> str:
        """How a notebook shows a design: a table of its facts (design_text.design_markdown)."""
        from .design_text import design_markdown

        return design_markdown(self)


def discrete_reference(
    Am: Float2D, Bm: Float2D, B: Float2D, ts: float
) -> tuple[Float2D, Float2D, Float2D]:
    """The exact zero-order-hold discretisation of ``xm_dot = Am xm + Bm r + B v`` at ``ts``:
    ``xm[k+1] = Ad xm[k] + Bd r[k] + Bh v[k]`` for ``r`` and ``v`` held over each period
    (``v = u - u_cmd``, the hedge), from the matrix exponential of the augmented matrix
    ``[[Am, Bm, B], [0, 0, 0]] ts``. ``Bm``, ``B``: a vector (one input) or one column per input;
    ``Bd``, ``Bh`` have their shapes. Read-only arrays."""
    from scipy.linalg import expm

    n = Am.shape[0]
    bm = np.asarray(Bm, dtype=np.float64).reshape(n, -1)
    b = np.asarray(B, dtype=np.float64).reshape(n, -1)
    m = bm.shape[1]
    size = n + 2 * m
    augmented = np.zeros((size, size))
    augmented[:n, :n] = Am
    augmented[:n, n : n + m] = bm
    augmented[:n, n + m :] = b
    step = expm(augmented * ts)
    out = (
        step[:n, :n],
        step[:n, n : n + m].reshape(np.shape(Bm)),
        step[:n, n + m :].reshape(np.shape(B)),
    )
    return tuple(frozen_array(a) for a in out)  # type: ignore[return-value]


def _check_shape(value: Any, *, key: str, shape: tuple[int, ...]) -> None:
    """ScenarioError unless ``value`` is a finite real array of ``shape`` (named ``key``)."""
    received = np.shape(value)
    if received != shape:
        raise ScenarioError(f"{key}: expected shape {shape}, got shape {received}")
    if len(shape) == 1:
        as_vector(value, key=key, length=shape[0])
    else:
        as_matrix(value, key=key, shape=(shape[0], shape[1]))


def _square(value: Any, key: str, size: int) -> Any:
    """``value`` as a list of rows after checking it is ``size x size``."""
    _check_shape(value, key=key, shape=(size, size))
    return np.asarray(value, dtype=float).tolist()
