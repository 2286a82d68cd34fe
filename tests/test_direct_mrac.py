"""Direct MRAC (issue 13, one input) against references written from the equations.

The references (``tests/direct_reference.py``) share no code with mrac_analysis: the plants are
the Python functions below, written from each scenario's equations by hand (the equations' text
is pinned next to them), and the numbers (gains, initial values, dt) are read from the TOML with
``tomllib``. Two integrators: ``solve_ivp`` (DOP853, rtol 1e-11, atol 1e-12, restarted at the
command's jumps) and an RK4 of the reference's own at the scenario's ``dt``.

Tolerances, and why:

* library vs the reference's RK4 at the same ``dt``: ``1e-10`` times the signal's scale. Both
  take the same RK4 stages (``t_k = k dt``, nodes 0, 1/2, 1/2, 1) on the same augmented state,
  so they differ only by the order of floating-point operations (1e-16 per step), which the
  closed loop carries along the 1e3-1e4 steps without much growth (measured on the reference:
  a one-ulp change of ``P`` moves every signal of every case by at most 6e-15), so 1e-10 is
  four orders above rounding and far below any modelling difference (a wrong stage time, sign
  or gain moves them by 1e-6 or more).
* library vs solve_ivp: twice the reference RK4's own error at that ``dt`` (``Case.rk4_error``,
  measured, and checked to hold for the reference in ``test_reference_rk4_error``), plus 1e-9
  for solve_ivp's tolerance; and the error must fall by 2^4 (between 12x and 20x) when ``dt``
  is halved, which only a fourth-order integration of the right equations does.
* python-control's example: see ``test_library_reproduces_python_control_example``.

Tests that need the library's direct form (``design.structure.form == "direct"``, the
``kx_hat``/``kr_hat`` trajectories) fail until it exists; the ``test_reference_*`` tests check
the references alone (closed forms, the Lyapunov identity, fourth order, python-control).
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from direct_reference import (
    DirectLoop,
    DirectRun,
    direct_rk4,
    direct_solve_ivp,
    example_lyapunov_rhs,
    example_mit_rhs,
    example_python_control,
    example_rk4,
    example_solve_ivp,
    interpolated,
    lyapunov_function,
    lyapunov_kron,
)

import mrac_analysis as ma
from mrac_analysis.cli import main

DATA = Path(__file__).parent / "data"
BUILTIN = Path(__file__).parents[1] / "mrac_analysis" / "scenarios"
SCENARIOS = Path(ma.__file__).parent / "scenarios"


# --- the cases: each scenario's plant written by hand, numbers from its TOML ------------------


def _value(spec) -> float:
    return float(spec["value"] if isinstance(spec, dict) else spec)


def _matrix(spec, n: int) -> np.ndarray:
    """A gain given as a matrix or as its diagonal."""
    a = np.atleast_1d(np.asarray(spec, dtype=float))
    return a if a.ndim == 2 else np.diag(a) if a.size == n else np.full((n, n), float(a[0]))


def _square(t: float) -> float:
    """``scipy.signal.square(0.1 pi t)`` for a scalar: its definition (+1 where ``z mod 2 pi <
    0.5 * 2 pi``, else -1), 50x faster than the array function (checked in
    ``test_reference_square_is_scipy``)."""
    return 1.0 if (0.1 * math.pi * t) % (2 * math.pi) < 0.5 * 2 * math.pi else -1.0


@dataclass(frozen=True)
class Case:
    """One direct scenario: where it is, its plant by hand and the hand-derived ideal gains."""

    name: str
    source: str  # a built-in name or a file
    path: Path
    equations: tuple[str, ...]  # pinned: the plant below implements exactly these
    command_text: str
    plant: Callable[[dict[str, float]], Callable]
    B: tuple[float, ...]
    lam: str  # the parameter that is Lambda
    regressor: Callable | None
    known: Callable | None
    command: Callable[[float], float]
    jumps: tuple[float, ...]  # the command's discontinuities (on the grid)
    ideal: Callable[[dict[str, float]], tuple[np.ndarray, float, np.ndarray]]
    rk4_error: float  # max |reference RK4 - solve_ivp| over the signals at the scenario's dt
    order: tuple[float, float]  # the band of error(dt) / error(dt/2): 2^4 = 16 when smooth
    adapted: frozenset[str]

    @property
    def doc(self) -> dict:
        return tomllib.loads(self.path.read_text("utf-8"))

    @property
    def params(self) -> dict[str, float]:
        return {k: _value(v) for k, v in self.doc["plant"]["parameters"].items()}

    def loop(self, **gains) -> DirectLoop:
        doc = self.doc
        n = len(self.B)
        ad = doc["adaptation"]
        Bm = np.ravel(np.asarray(doc["reference_model"]["B"], dtype=float))
        return DirectLoop(
            plant=self.plant(self.params),
            B=np.array(self.B),
            lambda_sign=float(np.sign(self.params[self.lam])),
            Am=np.atleast_2d(np.asarray(doc["reference_model"]["A"], dtype=float)),
            Bm=Bm,
            Q=_matrix(ad.get("Q", np.eye(n)), n),
            gamma_x=gains.get("gamma_x", _matrix(ad["gamma_x"], n)),
            gamma_r=gains.get("gamma_r", float(np.ravel(ad["gamma_r"])[0])),
            command=self.command,
            regressor=self.regressor,
            gamma_theta=None if self.regressor is None else _matrix(ad["gamma"], len(ad["gamma"])),
            known=self.known,
        )

    def initial(self) -> dict:
        doc = self.doc
        ad = doc["adaptation"]
        return {
            "x0": doc["plant"].get("initial_state", [0.0] * len(self.B)),
            "xm0": doc["reference_model"].get("initial_state"),
            "kx0": ad.get("initial_kx"),
            "kr0": float(np.ravel(ad.get("initial_kr", 0.0))[0]),
            "theta0": ad.get("initial_estimate"),
        }

    @property
    def dt(self) -> float:
        return float(self.doc["simulation"]["dt"])

    @property
    def t_final(self) -> float:
        return float(self.doc["simulation"]["t_final"])

    def rk4(self, dt: float | None = None, **gains) -> DirectRun:
        return direct_rk4(
            self.loop(**gains),
            dt=self.dt if dt is None else dt,
            t_final=self.t_final,
            one_sided=bool(self.jumps),
            **self.initial(),
        )

    def solve_ivp(self, t: np.ndarray) -> DirectRun:
        return direct_solve_ivp(
            self.loop(), t=t, breakpoints=self.jumps, one_sided=bool(self.jumps), **self.initial()
        )


def _pc_plant(q):
    a, b = q["a"], q["b"]
    return lambda t, x, u: np.array([a * x[0] + b * u])


def _pc_ideal(q):  # -1 + 0.5 kx = -2, 0.5 kr = 2 (Å&W Ex. 5.7: kx* = (am - a)/b, kr* = bm/b)
    return np.array([(-2.0 - q["a"]) / q["b"]]), 2.0 / q["b"], np.zeros(0)


def _wing_plant(q):
    L, t1, t2, t3, t4, t5 = (q[k] for k in ("L_delta", "theta1", "theta2", "theta3", "theta4",
                                            "theta5"))  # fmt: skip

    def f(t, x, u):
        phi, p = x
        return np.array(
            [p, L * (u + t1 * phi + t2 * p + t3 * abs(phi) * p + t4 * abs(p) * p + t5 * phi**3)]
        )

    return f


def _wing_ideal(q):
    # Row 2 of A + B L kx^T = Am: L (theta1 + kx1) = -4, L (theta2 + kx2) = -2; L kr = 4.
    L = q["L_delta"]
    kx = np.array([-4.0 / L - q["theta1"], -2.0 / L - q["theta2"]])
    return kx, 4.0 / L, np.array([q["theta3"], q["theta4"], q["theta5"]])


def _first_plant(q):
    a, b, c = q["a"], q["b"], q["c"]
    return lambda t, x, u: np.array(
        [a * x[0] + b * (u + 0.2 * np.sin(3 * t)) + c * abs(x[0]) * x[0]]
    )


def _first_ideal(q):  # a + b kx = -2, b kr = 2, Theta* = c / b (the term is not inside b(...))
    return np.array([(-2.0 - q["a"]) / q["b"]]), 2.0 / q["b"], np.array([q["c"] / q["b"]])


CASES = {
    "pc-mrac-siso-lyapunov": Case(
        name="pc-mrac-siso-lyapunov",
        source="pc-mrac-siso-lyapunov",
        path=SCENARIOS / "pc-mrac-siso-lyapunov.toml",
        equations=("a*x + b*u",),
        command_text="square(0.1*pi*t)",
        plant=_pc_plant,
        B=(1.0,),
        lam="b",
        regressor=None,
        known=None,
        command=_square,
        jumps=tuple(np.arange(10.0, 100.0, 10.0)),
        ideal=_pc_ideal,
        rk4_error=4e-9,  # 3.6e-9 measured (u, at dt = 0.01)
        order=(12, 20),
        adapted=frozenset({"kx", "kr"}),
    ),
    "wing-rock-direct": Case(
        name="wing-rock-direct",
        source="wing-rock-direct",
        path=SCENARIOS / "wing-rock-direct.toml",
        equations=(
            "p",
            "L_delta*(u + theta1*phi + theta2*p + theta3*abs(phi)*p + theta4*abs(p)*p "
            "+ theta5*phi**3)",
        ),
        command_text="0.5*sin(0.5*t) + 0.3*sin(1.3*t)",
        plant=_wing_plant,
        B=(0.0, 1.0),
        lam="L_delta",
        regressor=lambda x: np.array([abs(x[0]) * x[1], abs(x[1]) * x[1], x[0] ** 3]),
        known=None,
        command=lambda t: 0.5 * np.sin(0.5 * t) + 0.3 * np.sin(1.3 * t),
        jumps=(),
        ideal=_wing_ideal,
        rk4_error=1.1e-5,  # 1.07e-5 measured (u, at dt = 0.01)
        order=(7, 20),
        adapted=frozenset({"kx", "kr", "theta"}),
    ),
    "direct-first-order": Case(
        name="direct-first-order",
        source=str(DATA / "direct-first-order.toml"),
        path=DATA / "direct-first-order.toml",
        equations=("a*x + b*(u + 0.2*sin(3*t)) + c*abs(x)*x",),
        command_text="1 + sin(0.5*t) + 0.5*sin(1.7*t)",
        plant=_first_plant,
        B=(1.0,),
        lam="b",
        regressor=lambda x: np.array([abs(x[0]) * x[0]]),
        known=lambda x, t: 0.2 * np.sin(3 * t),
        command=lambda t: 1 + np.sin(0.5 * t) + 0.5 * np.sin(1.7 * t),
        jumps=(),
        ideal=_first_ideal,
        rk4_error=1.7e-7,  # 1.63e-7 measured (u, at dt = 0.005)
        order=(12, 20),
        adapted=frozenset({"kx", "kr", "theta"}),
    ),
}
SHIPPED = ("pc-mrac-siso-lyapunov", "wing-rock-direct")
JUMP_HINT = (
    "the command jumps on the grid: the RK4 step ending on a jump must read the value of its own "
    "interval at its last stage (the left limit); reading the new value there is an O(dt) error "
    "per jump (5.3e-3 in x at dt = 0.01 for pc)"
)


@cache
def reference_rk4(name: str) -> DirectRun:
    return CASES[name].rk4()


@cache
def reference_ivp(name: str) -> DirectRun:
    return CASES[name].solve_ivp(reference_rk4(name).t)


@cache
def library_design(name: str) -> ma.Design:
    return ma.load_scenario(CASES[name].source)


@cache
def library_run(name: str) -> ma.Trajectory:
    return ma.simulate(library_design(name))


def _library_signals(traj) -> dict[str, np.ndarray]:
    return {
        "x": traj.x,
        "xm": traj.xm,
        "u": traj.u,
        "kx_hat": traj.kx_hat,
        "kr_hat": traj.kr_hat,
        "theta_hat": traj.theta_hat,
    }


def _differences(traj, ref: DirectRun) -> dict[str, tuple[float, float]]:
    """Per signal: (max |library - reference|, the signal's scale max(1, max |reference|))."""
    out = {}
    lib = _library_signals(traj)
    for key, want in ref.signals().items():
        got = np.asarray(lib[key], dtype=float).reshape(np.shape(want))
        scale = max(1.0, float(np.abs(want).max(initial=0.0)))
        out[key] = (float(np.abs(got - want).max(initial=0.0)), scale)
    return out


def _max_error(a: DirectRun, b: DirectRun) -> float:
    return max(
        float(np.abs(np.asarray(v) - np.asarray(b.signals()[k])).max(initial=0.0))
        for k, v in a.signals().items()
    )


# --- the references alone -----------------------------------------------------------------------


def test_reference_lyapunov_equation() -> None:
    """The Kronecker-form P against scipy's Bartels-Stewart and its residual (to 1e-14)."""
    Am = np.array([[0.0, 1.0], [-4.0, -2.0]])
    Q = np.array([[2.0, 0.3], [0.3, 1.0]])
    P = lyapunov_kron(Am, Q)
    assert np.abs(Am.T @ P + P @ Am + Q).max() < 1e-14
    assert np.allclose(P, scipy.linalg.solve_continuous_lyapunov(Am.T, -Q), rtol=0, atol=1e-14)
    assert lyapunov_kron(np.array([[-2.0]]), np.array([[4.0]]))[0, 0] == 1.0  # P B = 1 (pc)


def test_reference_square_is_scipy() -> None:
    t = np.r_[np.arange(0, 100.005, 0.005), np.arange(0, 101) * 10.0, np.arange(0, 10001) * 0.01]
    assert np.array_equal([_square(v) for v in t], scipy.signal.square(0.1 * np.pi * t))


def test_reference_frozen_gains_is_the_linear_closed_loop() -> None:
    """With zero adaptation gains the loop is linear with the initial gains: x' = (A + B L kx^T) x
    + B L kr r, xm' = Am xm + Bm r. A constant command makes it x' = M x + c, whose solution is
    expm of the augmented matrix. Both integrators to 1e-10 (RK4 at dt = 0.005 on eigenvalues
    of size 2.2 errs by 2e-11; at 0.01 by 2.8e-10, measured)."""
    A = np.array([[0.0, 1.0], [1.0, -0.5]])
    B, L = np.array([0.0, 1.0]), 2.0
    Am, Bm = np.array([[0.0, 1.0], [-4.0, -2.0]]), np.array([0.0, 4.0])
    kx0, kr0, r0 = np.array([-3.0, -1.0]), 1.5, 0.7
    loop = DirectLoop(
        plant=lambda t, x, u: A @ x + B * L * u,
        B=B,
        lambda_sign=1.0,
        Am=Am,
        Bm=Bm,
        Q=np.eye(2),
        gamma_x=np.zeros((2, 2)),
        gamma_r=0.0,
        command=lambda t: r0,
    )
    x0, xm0 = np.array([0.5, -0.2]), np.array([0.1, 0.3])
    M = np.zeros((5, 5))
    M[:2, :2] = A + L * np.outer(B, kx0)
    M[:2, 4] = B * L * kr0 * r0
    M[2:4, 2:4] = Am
    M[2:4, 4] = Bm * r0
    grid = np.arange(0, 1001) * 0.005
    step = scipy.linalg.expm(M * 0.005)  # exp(M t_k) = step^k, to 1e-13 over 1000 products
    exact = np.empty((len(grid), 5))
    exact[0] = np.r_[x0, xm0, 1.0]
    for k in range(1, len(grid)):
        exact[k] = step @ exact[k - 1]
    assert np.allclose(exact[-1], scipy.linalg.expm(M * 5.0) @ exact[0], rtol=0, atol=1e-13)
    for run in (
        direct_solve_ivp(loop, x0, grid, xm0=xm0, kx0=kx0, kr0=kr0),
        direct_rk4(loop, x0, dt=0.005, t_final=5.0, xm0=xm0, kx0=kx0, kr0=kr0),
    ):
        assert np.abs(run.x - exact[:, :2]).max() < 1e-10
        assert np.abs(run.xm - exact[:, 2:4]).max() < 1e-10
        assert np.all(run.kx_hat == kx0) and np.all(run.kr_hat == kr0)
        assert np.allclose(run.u, exact[:, :2] @ kx0 + kr0 * r0, rtol=0, atol=1e-10)


@pytest.mark.parametrize("name", ["wing-rock-direct", "direct-first-order"])
def test_reference_ideal_gains_track_exactly(name) -> None:
    """Started at the ideal gains with x(0) = xm(0), the plant is the reference model: e stays 0
    and nothing adapts (to rounding, 1e-12), whatever the nonlinear terms do."""
    case = CASES[name]
    kx, kr, theta = case.ideal(case.params)
    start = case.initial()
    start.update(x0=[0.0] * len(case.B), xm0=[0.0] * len(case.B), kx0=kx, kr0=kr, theta0=theta)
    run = direct_rk4(case.loop(), dt=case.dt, t_final=min(case.t_final, 10.0), **start)
    assert np.abs(run.xm).max() > 0.1  # the command moves the model
    assert np.abs(run.e).max() < 1e-12
    assert np.abs(run.kx_hat - kx).max() < 1e-12
    assert np.abs(run.kr_hat - kr).max() < 1e-12
    assert np.abs(run.theta_hat - theta).max() < 1e-12


@pytest.mark.parametrize("name", list(CASES))
def test_reference_lyapunov_identity(name) -> None:
    """Along solve_ivp's run, V = e^T P e + |L| (dkx^T Gx^-1 dkx + dkr^2/gr + dTh^T GTh^-1 dTh)
    satisfies V(t) - V(0) = -int e^T Q e exactly (L&W Thm 9.1's proof): the update laws' signs,
    sgn(Lambda) and the ideal gains are right. To 1e-6 V(0) (Simpson on the grid)."""
    from scipy.integrate import simpson

    case = CASES[name]
    run = reference_ivp(name)
    loop = case.loop()
    kx, kr, theta = case.ideal(case.params)
    V = lyapunov_function(loop, run, kx=kx, kr=kr, theta=theta, lam=case.params[case.lam])
    eqe = np.einsum("ki,ij,kj->k", run.e, loop.Q, run.e)
    stop = len(run.t) // 5  # one segment of the square wave for pc; simpson needs smooth data
    dissipated = simpson(eqe[: stop + 1], x=run.t[: stop + 1])
    assert abs((V[stop] - V[0]) + dissipated) < 1e-6 * V[0]
    assert np.all(np.diff(V) < 1e-9 * V[0])  # non-increasing over the whole run
    assert V[-1] < V[0]


@pytest.mark.parametrize("name", list(CASES))
def test_reference_rk4_error(name) -> None:
    """The reference RK4 at the scenario's dt is within Case.rk4_error of solve_ivp (the number
    the library is held to), and halving dt divides the error by Case.order: 12-20 (2^4 = 16)
    for pc (the square wave's jumps on the grid, integrated one-sided) and the first-order
    plant; 7-20 for wing rock, whose |phi| p has a kink in its derivative at phi = 0, where
    RK4's local error drops an order (8.5 measured)."""
    case = CASES[name]
    coarse = _max_error(reference_rk4(name), reference_ivp(name))
    assert coarse <= case.rk4_error
    fine_run = case.rk4(dt=case.dt / 2)
    fine = _max_error(
        DirectRun(*(np.asarray(v)[::2] for v in vars(fine_run).values())), reference_ivp(name)
    )
    low, high = case.order
    assert low < coarse / fine < high, (coarse, fine)


def test_reference_is_the_lesson_kernel() -> None:
    """The lesson is the direct loop with Lambda = 1 known and kx, kr frozen at their ideal
    values (Gamma_x = 0, gamma_r = 0): the reference RK4 reproduces the library's lesson run
    (2 s, 2000 steps) to 1e-13, which shows it takes the kernel's stages (times, order, the
    control at each stage) and justifies the 1e-10 of the direct comparisons."""
    from mrac_analysis.scenario import design_with

    theta = (1.2, -0.4)
    loop = DirectLoop(
        plant=lambda t, x, u: np.array(
            [x[1], theta[0] * np.sin(x[0]) + theta[1] * x[0] * x[1] + u]
        ),
        B=np.array([0.0, 1.0]),
        lambda_sign=1.0,
        Am=np.array([[0.0, 1.0], [-4.0, -3.0]]),
        Bm=np.array([0.0, 4.0]),
        Q=np.eye(2),
        gamma_x=np.zeros((2, 2)),
        gamma_r=0.0,
        command=lambda t: 0.8 * np.sin(0.7 * t) + 0.35 * np.sin(1.9 * t),
        regressor=lambda x: np.array([np.sin(x[0]), x[0] * x[1]]),
        gamma_theta=np.diag([8.0, 8.0]),
    )
    ref = direct_rk4(loop, [0.8, -0.3], dt=0.001, t_final=2.0, kx0=[-4.0, -3.0], kr0=4.0)
    traj = ma.simulate(design_with(ma.load_scenario(), {"simulation.t_final": 2.0}))
    for got, want in ((traj.x, ref.x), (traj.xm, ref.xm), (traj.theta_hat, ref.theta_hat),
                      (traj.u, ref.u), (traj.r, ref.r)):  # fmt: skip
        assert np.abs(got - want).max() < 1e-13


def test_reference_reads_the_lyapunov_example() -> None:
    """The general loop with B = [1], Q = [[4]] (P B = 1) is python-control's example in its own
    notation (kr' = gam r e sgn b, kx' = gam x e sgn b with e = xm - x) to 1e-12."""
    case = CASES["pc-mrac-siso-lyapunov"]
    general = reference_rk4(case.name)
    _, Z, u, r = example_rk4(
        example_lyapunov_rhs(-1.0, 0.5, -2.0, 2.0, 1.0),
        _square,
        np.zeros(4),
        dt=case.dt,
        t_final=case.t_final,
        one_sided=True,
    )
    assert np.abs(general.x[:, 0] - Z[:, 0]).max() < 1e-12
    assert np.abs(general.kr_hat - Z[:, 2]).max() < 1e-12
    assert np.abs(general.kx_hat[:, 0] - Z[:, 3]).max() < 1e-12
    assert np.abs(general.u - u).max() < 1e-12
    assert np.array_equal(general.r, r)


def _example_command() -> tuple[np.ndarray, np.ndarray]:
    """The example's command samples: t = arange(0, 100, 0.1), r = square(2 pi 0.05 t)."""
    t_vec = np.arange(0, 100, 0.1)
    return t_vec, scipy.signal.square(2 * np.pi * 0.05 * t_vec)


@cache
def example_reference(law: str, gam: float = 1.0):
    """The example's maths by solve_ivp with python-control's interpolated command, restarted at
    the interpolant's kinks (the samples either side of each switch): (Z, u) on the example's
    t_vec."""
    t_vec, r_vec = _example_command()
    rhs = (example_lyapunov_rhs if law == "lyapunov" else example_mit_rhs)(-1.0, 0.5, -2, 2, gam)
    z0 = np.zeros(4 if law == "lyapunov" else 6)
    kinks = t_vec[_switch_samples(r_vec)]
    Z, u, _ = example_solve_ivp(rhs, interpolated(t_vec, r_vec), t_vec, z0, kinks)
    return Z, u


def _switch_samples(r_vec: np.ndarray) -> list[int]:
    """Indices of the first, the last and the two samples either side of each switch: between
    them python-control's linear interpolant is constant."""
    keep = [0]
    for i in np.nonzero(np.diff(r_vec))[0]:
        keep += [int(i), int(i) + 1]
    return [*keep, len(r_vec) - 1]


@pytest.mark.slow
@pytest.mark.parametrize("law", ["lyapunov", "mit"])
def test_reference_is_python_control_running_the_example(law) -> None:
    """python-control itself (ct.ss, ct.nlsys, ct.interconnect, input_output_response), built as
    the example builds it, agrees with the reference's reading of the example: to 1e-8 when
    python-control is asked for DOP853 at rtol 1e-11 with steps of at most 0.05 s, half the
    command's sample spacing (it does not restart at the interpolated command's kinks; 1.3e-9
    measured). Without the step bound, whether a step spans the kink after a switch decides the
    error, which then depends on the machine: 1.5e-9 on one, 1.2e-7 at t = 10.1 s, just after
    the first switch, on another. The example as it runs (RK45 at python-control's default rtol
    1e-3, steps over the 0.1 s ramps) is itself only within 0.2 of the exact solution
    (0.13-0.16 measured): its plots are not a 1e-3 reference."""
    t_vec, r_vec = _example_command()
    Z, u = example_reference(law)
    _, Zc, uc = example_python_control(law, 1.0, t_vec, r_vec, method="DOP853", rtol=1e-11,
                                       atol=1e-12, max_step=0.05)  # fmt: skip
    assert np.abs(Zc - Z).max() < 1e-8
    assert np.abs(uc - u).max() < 1e-8
    _, Zd, _ = example_python_control(law, 1.0, t_vec, r_vec)
    loose = np.abs(Zd[:, :2] - Z[:, :2]).max()
    assert 1e-3 < loose < 0.2, loose


# --- the library against the references --------------------------------------------------------


@pytest.mark.parametrize("name", list(CASES))
def test_scenario_is_what_the_reference_integrates(name) -> None:
    """The pinned equations and command are the scenario's (the hand-written plants implement
    them), and the library finds the direct form with the hand-derived ideal gains (1e-12)."""
    case = CASES[name]
    doc = case.doc
    assert tuple(doc["plant"]["equations"]) == case.equations
    assert doc["command"]["r"] == case.command_text
    design = library_design(name)
    assert design.structure.form == "direct"
    kx, kr, _ = case.ideal(case.params)
    assert np.allclose(np.ravel(design.gains.kx), kx, rtol=0, atol=1e-12)
    assert abs(float(np.ravel(design.gains.kr)[0]) - kr) < 1e-12


@pytest.mark.parametrize("name", list(CASES))
def test_library_matches_reference_rk4(name) -> None:
    """Same RK4 at the same dt: every signal within 1e-10 of its scale (module docstring)."""
    traj = library_run(name)
    ref = reference_rk4(name)
    assert np.allclose(traj.t, ref.t, rtol=0, atol=1e-12)
    assert np.allclose(traj.r, ref.r, rtol=0, atol=1e-12)
    for key, (diff, scale) in _differences(traj, ref).items():
        assert diff <= 1e-10 * scale, (key, diff, scale, JUMP_HINT if CASES[name].jumps else "")


@pytest.mark.parametrize("name", list(CASES))
def test_library_matches_solve_ivp(name) -> None:
    """Within twice the reference RK4's measured error at dt, plus solve_ivp's 1e-9."""
    case = CASES[name]
    for key, (diff, _) in _differences(library_run(name), reference_ivp(name)).items():
        assert diff <= 2 * case.rk4_error + 1e-9, (key, diff, JUMP_HINT if case.jumps else "")


@pytest.mark.parametrize("name", SHIPPED)
def test_library_error_is_fourth_order(name) -> None:
    """Halving dt divides the library's error against solve_ivp as the reference's (Case.order:
    12-20 for pc, 2^4 = 16)."""
    from mrac_analysis.scenario import design_with

    case = CASES[name]
    ivp = reference_ivp(name)
    coarse = max(d for d, _ in _differences(library_run(name), ivp).values())
    fine_traj = ma.simulate(design_with(library_design(name), {"simulation.dt": case.dt / 2}))
    sub = {k: np.asarray(v)[::2] for k, v in _library_signals(fine_traj).items()}
    fine = max(
        float(np.abs(np.reshape(sub[k], np.shape(v)) - v).max(initial=0.0))
        for k, v in ivp.signals().items()
    )
    low, high = case.order
    assert low < coarse / fine < high, (coarse, fine, JUMP_HINT if case.jumps else "")


def _pc_table_scenario(tmp_path: Path, *, law_file: Path) -> Path:
    """The scenario with python-control's interpolated command as a table: the example's
    samples joined linearly (only the samples around each switch are needed: between them the
    interpolant is constant), and its last segment extended to t_final (python-control
    extrapolates linearly; the last two samples are equal)."""
    t_vec, r_vec = _example_command()
    keep = _switch_samples(r_vec)
    t_knots = [*t_vec[keep].tolist(), 100.0]
    r_knots = [*r_vec[keep].tolist(), float(r_vec[-1])]
    text = law_file.read_text("utf-8")
    table = (
        "[command]\n"
        f"t = [{', '.join(repr(v) for v in t_knots)}]\n"
        f"r = [{', '.join(repr(v) for v in r_knots)}]\n"
        'interpolation = "linear"\n'
    )
    text = re.sub(r"\[command\]\nr = \"[^\"]*\"\n", table, text)
    assert table in text
    path = tmp_path / law_file.name
    path.write_text(text, "utf-8")
    return path


def _compare_with_example(traj, law: str) -> float:
    """Max difference on the example's samples (every 10th step of dt = 0.01) of x, xm, u, kx,
    kr against the example's maths."""
    Z, u = example_reference(law)
    kr_col, kx_col = (2, 3) if law == "lyapunov" else (3, 5)
    n = len(u)
    pairs = [
        (traj.x[: 10 * n : 10, 0], Z[:, 0]),
        (traj.xm[: 10 * n : 10, 0], Z[:, 1]),
        (np.ravel(traj.kr_hat)[: 10 * n : 10], Z[:, kr_col]),
        (np.asarray(traj.kx_hat)[: 10 * n : 10, 0], Z[:, kx_col]),
        (traj.u[: 10 * n : 10], u),
    ]
    return max(float(np.abs(a - b).max()) for a, b in pairs)


@pytest.mark.parametrize("law", ["lyapunov", "mit"])
def test_reference_table_is_python_controls_command(law, tmp_path) -> None:
    """The table written for the library (21 knots) is python-control's interpolant of the 1000
    samples exactly (0 difference on 40,000 times), and an RK4 at dt = 0.01 on it is within 1e-7
    of the example's maths (4e-8 measured; 16x less at dt = 0.005)."""
    t_vec, r_vec = _example_command()
    path = _pc_table_scenario(tmp_path, law_file=SCENARIOS / "pc-mrac-siso-lyapunov.toml")
    table = tomllib.loads(path.read_text("utf-8"))["command"]
    assert table["interpolation"] == "linear"
    knots = interpolated(np.array(table["t"]), np.array(table["r"]))
    samples = interpolated(t_vec, r_vec)
    times = np.r_[np.random.default_rng(0).uniform(0, 100, 20000), np.arange(0, 20001) * 0.005]
    assert all(knots(v) == samples(v) for v in times)
    Z, u = example_reference(law)
    rhs = (example_lyapunov_rhs if law == "lyapunov" else example_mit_rhs)(-1.0, 0.5, -2, 2, 1)
    _, Zr, ur, _ = example_rk4(rhs, knots, np.zeros(Z.shape[1]), dt=0.01, t_final=99.9)
    assert np.abs(Zr[::10] - Z).max() < 1e-7
    assert np.abs(ur[::10] - u).max() < 1e-7


def test_library_reproduces_python_control_example(tmp_path) -> None:
    """The shipped scenario with the example's own command (a table, linear interpolation of its
    0.1 s samples) against the example's maths integrated exactly: within 1e-6. The interpolant's
    kinks sit on the example's sample times, which are grid points of dt = 0.01 up to rounding,
    so RK4 stays fourth order (the reference RK4 on the same command: 4e-8 at dt = 0.01,
    ``test_reference_table_is_python_controls_command``); the 1e-6 leaves room for a kink a
    few ulps off the grid (an O(dt^2 ulp) error) and not for a wrong law, gain or sign (1e-2
    or more). With square(0.1*pi*t) as shipped the runs
    differ by up to 0.15 in x: the example's 0.1 s ramps."""
    traj = ma.simulate(
        ma.load_scenario(_pc_table_scenario(tmp_path, law_file=CASES["pc-mrac-siso-lyapunov"].path))
    )
    assert _compare_with_example(traj, "lyapunov") < 1e-6


def _require_mit() -> None:
    import mrac_analysis.laws

    if "mit" not in mrac_analysis.laws.LAWS:
        pytest.skip("MIT rule law not built yet")


def test_library_mit_rule_reproduces_python_control_example(tmp_path) -> None:
    """The MIT rule (the built-in pc-mrac-siso-mit) with the example's command as a table
    against mrac_siso_mit.py's maths integrated exactly: within 1e-6, as the Lyapunov example
    (the reference RK4 on that command: 2e-8 at dt = 0.01)."""
    _require_mit()
    path = BUILTIN / "pc-mrac-siso-mit.toml"
    traj = ma.simulate(ma.load_scenario(_pc_table_scenario(tmp_path, law_file=path)))
    assert _compare_with_example(traj, "mit") < 1e-6


def test_library_mit_rule_on_the_square_wave() -> None:
    """The MIT scenario as written (square(0.1*pi*t), jumps on the grid of dt = 0.01) against
    the example's equations by solve_ivp: within twice the reference RK4's error there (7.7e-9
    measured) plus 1e-9."""
    _require_mit()
    rhs = example_mit_rhs(-1.0, 0.5, -2.0, 2.0, 1.0)
    _, Zr, ur, _ = example_rk4(rhs, _square, np.zeros(6), dt=0.01, t_final=100.0, one_sided=True)
    t = np.arange(0, 10001) * 0.01
    jumps = np.arange(10.0, 100.0, 10.0)
    Zi, ui, _ = example_solve_ivp(rhs, _square, t, np.zeros(6), jumps, one_sided=True)
    rk4_error = max(np.abs(Zr - Zi).max(), np.abs(ur - ui).max())
    square = ma.simulate(ma.load_scenario(str(BUILTIN / "pc-mrac-siso-mit.toml")))
    got = [square.x[:, 0], square.xm[:, 0], np.ravel(square.kr_hat), square.kx_hat[:, 0], square.u]
    want = [Zi[:, 0], Zi[:, 1], Zi[:, 3], Zi[:, 5], ui]
    for a, b in zip(got, want, strict=True):
        assert np.abs(a - b).max() <= 2 * rk4_error + 1e-9, JUMP_HINT


# --- outputs ------------------------------------------------------------------------------------


def _expected_header(n: int, p: int) -> list[str]:
    """The lesson's columns, then the gains (issue 13, "Outputs")."""
    return (
        ["t"]
        + [f"x{i}" for i in range(1, n + 1)]
        + [f"xm{i}" for i in range(1, n + 1)]
        + [f"e{i}" for i in range(1, n + 1)]
        + [f"theta_hat{j}" for j in range(1, p + 1)]
        + ["u"]
        + [f"kx_hat{i}" for i in range(1, n + 1)]
        + ["kr_hat"]
    )


@pytest.mark.parametrize("name", SHIPPED)
def test_csv_has_the_gain_columns(name) -> None:
    traj = library_run(name)
    case = CASES[name]
    p = 0 if case.regressor is None else 3
    text = traj.to_csv()
    assert text is not None
    lines = text.splitlines()
    header = lines[0].split(",")
    assert header == _expected_header(len(case.B), p)
    last = np.array([float(v) for v in lines[-1].split(",")])
    n = len(case.B)
    # 15 significant digits (the seed's setprecision(15)).
    assert np.allclose(last[-(n + 1) : -1], traj.kx_hat[-1], rtol=1e-14, atol=0)
    assert np.isclose(last[-1], traj.kr_hat[-1], rtol=1e-14, atol=0)
    assert np.isclose(last[header.index("u")], traj.u[-1], rtol=1e-14, atol=0)


def run_cli(capsys, *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("name", SHIPPED)
def test_certify_json_reports_the_structure(name, capsys) -> None:
    """structure.inputs, Lambda, adapted and the ideal Kx, Kr, Theta (from the true values)."""
    case = CASES[name]
    code, out, err = run_cli(capsys, "certify", "--json", case.source)
    assert code == 0, err
    structure = json.loads(out)["structure"]
    assert structure["inputs"] == ["u"]
    assert case.lam in json.dumps(structure["Lambda"])
    assert set(structure["adapted"]) == case.adapted
    kx, kr, theta = case.ideal(case.params)
    assert np.allclose(np.ravel(structure["Kx"]), kx, rtol=0, atol=1e-12)
    assert np.allclose(np.ravel(structure["Kr"]), [kr], rtol=0, atol=1e-12)
    assert np.allclose(np.ravel(structure["Theta"]), theta, rtol=0, atol=1e-12)


def test_cli_simulate_certify_variants_sweep(tmp_path, capsys) -> None:
    """The user's commands on a shipped direct scenario: exit 0 and their outputs."""
    name = "pc-mrac-siso-lyapunov"
    csv = tmp_path / "run.csv"
    code, out, err = run_cli(capsys, "simulate", name, "--out", str(csv))
    assert code == 0, err
    assert csv.read_text().splitlines()[0].endswith("u,kx_hat1,kr_hat")
    assert "Final tracking-error norm" in out

    code, out, err = run_cli(capsys, "certify", name)
    assert code == 0, err
    assert "Lambda" in out

    code, out, err = run_cli(capsys, "variants", name, "--laws", "gradient", "sigma", "mit")
    assert code == 0, err
    # the MIT rule's comparison options: the reference model's pole (2) as the filter's
    assert "gradient" in out and "sigma" in out and "mit(filter_pole=2.0)" in out

    sweep_csv = tmp_path / "sweep.csv"
    code, out, err = run_cli(
        capsys,
        "sweep",
        name,
        "--vary",
        "adaptation.gamma_x[0]=uniform(0.5,2)",
        "--runs",
        "3",
        "--jobs",
        "1",
        "--out",
        str(sweep_csv),
    )
    assert code == 0, err
    rows = [line.split(",") for line in sweep_csv.read_text().splitlines()]
    assert len(rows) == 4
    header = rows[0]
    assert header[0] == "adaptation.gamma_x[0]" and header[-1] == "status"
    assert all(row[-1] == "ok" for row in rows[1:])
    gammas = [float(row[0]) for row in rows[1:]]
    assert all(0.5 <= g <= 2 for g in gammas) and len(set(gammas)) == 3
    final = [float(row[header.index("final_tracking_error")]) for row in rows[1:]]
    assert len(set(final)) == 3  # the drawn gain reached the runs


@pytest.mark.slow
def test_cli_report_on_a_direct_scenario(tmp_path, capsys) -> None:
    out_dir = tmp_path / "report"
    code, _, err = run_cli(capsys, "report", "wing-rock-direct", "--out", str(out_dir), "--quiet")
    assert code == 0, err
    for name in ("trajectory.csv", "summary.csv", "certificates.json"):
        assert (out_dir / name).stat().st_size > 0, name
    assert list(out_dir.glob("*.pdf"))
    header = (out_dir / "trajectory.csv").read_text().splitlines()[0]
    assert header.endswith("kx_hat1,kx_hat2,kr_hat")


# --- what the analysis refuses ------------------------------------------------------------------

_BASE = """
[plant]
states = {states}
inputs = ["u"]
parameters = {{ {parameters} }}
equations = {equations}
[reference_model]
A = {Am}
B = {Bm}
[command]
r = "sin(t)"
[adaptation]
law = "gradient"
gamma_x = {gx}
gamma_r = [1]
[simulation]
dt = 0.01
t_final = 1.0
"""


def _first_order(parameters: str, equation: str) -> str:
    return _BASE.format(
        states='["x"]',
        parameters=parameters,
        equations=f'["{equation}"]',
        Am="[[-2]]",
        Bm="[[2]]",
        gx="[1]",
    )


_SECOND_ORDER = {
    "states": '["x1", "x2"]',
    "parameters": "c = 0.3, b = { value = 2.0, min = 0.5 }",
    "Am": "[[0, 1], [-4, -2]]",
    "Bm": "[[0], [4]]",
    "gx": "[1, 1]",
}

# name: (refused text, names its message must hold, the smallest edit that is accepted).
REFUSALS = {
    # b multiplies u and nothing declares its sign.
    "unknown sign": (
        _first_order("a = -1.0, b = 0.5", "a*x + b*u"),
        ("b", "sign"),
        _first_order("a = -1.0, b = { value = 0.5, min = 0.05 }", "a*x + b*u"),
    ),
    "unknown sign, bounds across 0": (
        _first_order("a = -1.0, b = { value = 0.5, min = -1, max = 1 }", "a*x + b*u"),
        ("b", "sign"),
        _first_order("a = -1.0, b = { value = 0.5, min = 0.1, max = 1 }", "a*x + b*u"),
    ),
    # c is an unknown entry of A in row 1, which B = [0, 1] does not reach.
    "unknown A entry in an undriven row": (
        _BASE.format(equations='["x2 + c*x1", "b*u"]', **_SECOND_ORDER),
        ("c",),
        _BASE.format(equations='["x2", "b*u + c*x1"]', **_SECOND_ORDER),
    ),
    # The input gain b + d is not a known constant times one parameter.
    "input gain of two parameters": (
        _first_order(
            "a = -1.0, b = { value = 0.5, min = 0.1 }, d = { value = 0.2, min = 0.1 }",
            "a*x + b*u + d*u",
        ),
        ("b", "d"),
        _first_order(
            "a = -1.0, b = { value = 0.5, min = 0.1 }, d = { value = 0.2, min = 0.1 }",
            "a*x + b*u + d*x",
        ),
    ),
    "input gain nonlinear in its parameter": (
        _first_order("a = -1.0, b = { value = 0.5, min = 0.1 }", "a*x + b**2*u"),
        ("b",),
        _first_order("a = -1.0, b = { value = 0.5, min = 0.1 }", "a*x + 2*b*u"),
    ),
}


@pytest.mark.parametrize("case", list(REFUSALS))
def test_refusals_exit_2_naming_the_key(case, tmp_path, capsys) -> None:
    """Each refusal is one line on stderr, exit 2, naming the key (``plant.parameters.<name>`` or
    ``plant.equations``) and the parameters at fault; the smallest edit that removes the fault
    is accepted as a direct design (so the refusal is for that reason, not another)."""
    text, names, accepted = REFUSALS[case]
    assert ma.load_scenario(accepted).structure.form == "direct"
    path = tmp_path / "bad.toml"
    path.write_text(text, "utf-8")
    code, _, err = run_cli(capsys, "simulate", str(path))
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "plant." in lines[0], lines[0]
    for name in names:
        assert re.search(rf"\b{name}\b", lines[0]), (name, lines[0])
