"""Adaptive laws: numba contract, reduction to the gradient law, each modification's property.

Every test that is parametrized over :data:`LAWS` picks up a newly registered law automatically,
with the option sets the law declares: :meth:`~mrac_analysis.laws.AdaptiveLaw.examples` (every
branch of its update) and :meth:`~mrac_analysis.laws.AdaptiveLaw.gradient_options` (the reduction
to the gradient law).
"""

from __future__ import annotations

import importlib
import json
import math
import zlib
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from mrac_analysis.exceptions import ScenarioError
from mrac_analysis.laws import LAWS, AdaptiveLaw, Projection, law_from_options
from mrac_analysis.laws._kernels import jit_law_function, law_context
from mrac_analysis.laws.gradient import gradient_update

LAW_NAMES = list(LAWS)
BOX_LOWER = (-1.0, 0.5, -3.0)
BOX_UPPER = (2.0, 1.5, -1.0)
BALL_BOUND = 2.0


def box(p: int, **extra: Any) -> dict[str, Any]:
    return {"lower": list(BOX_LOWER[:p]), "upper": list(BOX_UPPER[:p]), **extra}


def valid_laws(name: str, p: int) -> list[AdaptiveLaw]:
    return [law_from_options(name, o) for o in LAWS[name].examples(p)]


def seed(*labels: object) -> int:
    """A seed stable across runs (``hash`` of a string is randomized per process)."""
    return zlib.crc32(repr(labels).encode())


def spd(rng: np.random.Generator, p: int) -> np.ndarray:
    a = rng.normal(size=(p, p))
    return a @ a.T + 0.5 * np.eye(p)


def norm(v: np.ndarray) -> float:
    """The summation order of the laws' own loops, so 'inside' means the same thing here."""
    acc = 0.0
    for x in v:
        acc += float(x) * float(x)
    return math.sqrt(acc)


def call(law: AdaptiveLaw, theta, phi, e, sigma, gamma, params) -> np.ndarray:
    out = np.full(len(phi), np.nan)
    law.update(law_context(theta, phi, e, float(sigma), gamma, params), out)
    return out


def random_inputs(rng: np.random.Generator, p: int) -> tuple[Any, ...]:
    scale = 10.0 ** rng.uniform(-3, 3, size=4)
    theta = rng.normal(size=p) * scale[0]
    phi = rng.normal(size=p) * scale[1]
    e = rng.normal(size=int(rng.integers(1, 4))) * scale[2]
    sigma = float(rng.normal() * scale[3])
    return theta, phi, e, sigma, spd(rng, p)


_COMPILED: dict[tuple[str, str], Any] = {}


def compiled(fn: Callable[..., None]) -> Any:
    """Compile ``fn`` the way the simulation kernel does: import by module and name, njit (with
    the shared helpers it calls compiled, ``laws._kernels.jit_law_function``)."""
    key = (fn.__module__, fn.__name__)
    if key not in _COMPILED:
        source = getattr(importlib.import_module(fn.__module__), fn.__name__)
        _COMPILED[key] = jit_law_function(source, inline=False)
    return _COMPILED[key]


# --- the contract --------------------------------------------------------------------------------


@pytest.mark.parametrize("p", [2, 3])
@pytest.mark.parametrize("name", LAW_NAMES)
def test_numba_agrees_with_python_and_is_finite(name: str, p: int) -> None:
    rng = np.random.default_rng(seed(name, p))
    for law in valid_laws(name, p):
        jit_update = compiled(type(law).update)
        jit_post = compiled(type(law).post_step)
        params = law.pack(p)
        for _ in range(40):
            theta, phi, e, sigma, gamma = random_inputs(rng, p)
            frozen = [a.copy() for a in (theta, phi, e, gamma, params)]
            py = call(law, theta, phi, e, sigma, gamma, params)
            jit = np.full(p, np.nan)
            jit_update(law_context(theta, phi, e, sigma, gamma, params), jit)
            assert np.all(np.isfinite(py)), (law, theta, phi, e, sigma)
            np.testing.assert_allclose(jit, py, rtol=1e-15, atol=1e-15)
            for before, after in zip(frozen, (theta, phi, e, gamma, params), strict=True):
                np.testing.assert_array_equal(before, after)
            theta_py, theta_jit = theta.copy(), theta.copy()
            law.post_step(law_context(theta_py, phi, e, sigma, gamma, params))
            jit_post(law_context(theta_jit, phi, e, sigma, gamma, params))
            assert np.all(np.isfinite(theta_py))
            np.testing.assert_allclose(theta_jit, theta_py, rtol=1e-15, atol=1e-15)


@pytest.mark.parametrize("p", [2, 3])
@pytest.mark.parametrize("name", LAW_NAMES)
def test_reduces_to_gradient_when_modification_is_zero(name: str, p: int) -> None:
    zero_options = LAWS[name].gradient_options(p)
    if not zero_options:
        pytest.skip(f"law {name!r} declares no options under which it is the gradient law")
    rng = np.random.default_rng(7 + p)
    for options in zero_options:
        law = law_from_options(name, options)
        params = law.pack(p)
        for _ in range(40):
            theta, phi, e, sigma, gamma = random_inputs(rng, p)
            ref = np.empty(p)
            gradient_update(law_context(theta, phi, e, sigma, gamma, params), ref)
            np.testing.assert_array_equal(call(law, theta, phi, e, sigma, gamma, params), ref)


@pytest.mark.parametrize("name", LAW_NAMES)
def test_metadata_and_settings_round_trip(name: str) -> None:
    cls = LAWS[name]
    assert cls.name == name
    assert cls.guarantee and cls.reference
    for law in valid_laws(name, 3):
        settings = law.settings()
        json.dumps(settings)
        assert law_from_options(name, settings) == law
        assert law.describe().startswith(name)
        assert law.pack(3).dtype == np.float64


@pytest.mark.parametrize("name", LAW_NAMES)
def test_unknown_keyword_and_positional_arguments_are_rejected(name: str) -> None:
    cls: Any = LAWS[name]
    with pytest.raises((TypeError, ScenarioError)):
        cls(not_an_option=1.0)
    with pytest.raises(TypeError):
        cls(1.0)


@pytest.mark.parametrize("name", LAW_NAMES)
def test_unknown_option_names_the_key(name: str) -> None:
    with pytest.raises(ScenarioError, match=r"adaptation\.not_an_option"):
        law_from_options(name, {"not_an_option": 1.0})


OTHER_LAW_OPTIONS = [
    (name, key)
    for name in LAW_NAMES
    for other in LAW_NAMES
    for key in LAWS[other].options
    if key not in LAWS[name].options
]


@pytest.mark.parametrize(("name", "key"), OTHER_LAW_OPTIONS)
def test_option_of_another_law_is_an_error(name: str, key: str) -> None:
    with pytest.raises(ScenarioError, match=rf"adaptation\.{key}\b"):
        law_from_options(name, {key: 1.0})


def test_sigma_rejects_projection_bound() -> None:
    with pytest.raises(ScenarioError, match=r"adaptation\.bound"):
        law_from_options("sigma", {"bound": 1})


NAN, INF = float("nan"), float("inf")
BAD_OPTIONS: list[tuple[str, dict[str, Any], str]] = [
    *[("projection", {"bound": v}, "bound") for v in (-1.0, 0.0, NAN, INF, "1", True, [1.0])],
    ("projection", {}, "bound"),
    ("projection", {"bound": 1.0, "lower": [0.0, 0.0], "upper": [1.0, 1.0]}, "bound"),
    ("projection", {"bound": 1.0, "upper": [1.0, 1.0]}, "bound"),
    ("projection", {"lower": [0.0, 0.0]}, "upper"),
    ("projection", {"upper": [0.0, 0.0]}, "lower"),
    ("projection", {"lower": [0.0, 1.0], "upper": [1.0, 1.0]}, "upper"),
    ("projection", {"lower": [0.0, 2.0], "upper": [1.0, 1.0]}, "upper"),
    ("projection", {"lower": [0.0, 0.0], "upper": [1.0, 1.0, 1.0]}, "upper"),
    ("projection", {"lower": [], "upper": []}, "lower"),
    ("projection", {"lower": "01", "upper": [1.0, 1.0]}, "lower"),
    ("projection", {"lower": 0.0, "upper": [1.0]}, "lower"),
    *[
        ("projection", {"lower": [0.0, v], "upper": [1.0, 1.0]}, "lower")
        for v in (NAN, -INF, "0", True, None)
    ],
    ("projection", {"lower": [0.0, 0.0], "upper": [1.0, INF]}, "upper"),
    *[("projection", {"bound": 1.0, "epsilon": v}, "epsilon") for v in (0.0, -0.1, 1.5, NAN)],
    *[("projection", {"bound": 1.0, "epsilon": v}, "epsilon") for v in (INF, "0.1", True)],
    ("projection", {"bound": 1.0, "method": "exact", "epsilon": 0.1}, "epsilon"),
    *[("projection", {"bound": 1.0, "method": v}, "method") for v in ("Smooth", "", 1, True)],
    *[("sigma", {"sigma": v}, "sigma") for v in (-0.1, NAN, INF, -INF, "0.1", True, [0.1])],
    ("sigma", {}, "sigma"),
    *[("sigma", {"sigma": 0.1, "switching": v, "M0": 1.0}, "switching") for v in (1, "true")],
    ("sigma", {"sigma": 0.1, "M0": 1.0}, "M0"),
    ("sigma", {"sigma": 0.1, "switching": False, "M0": 1.0}, "M0"),
    ("sigma", {"sigma": 0.1, "switching": True}, "M0"),
    *[
        ("sigma", {"sigma": 0.1, "switching": True, "M0": v}, "M0")
        for v in (0.0, -1.0, NAN, INF, "1", True)
    ],
    *[("e-mod", {"mu": v}, "mu") for v in (-1.0, NAN, INF, "0.5", True, None)],
    ("e-mod", {}, "mu"),
    *[("dead-zone", {"dead_zone": v}, "dead_zone") for v in (-0.1, NAN, INF, "0.1", False)],
    ("dead-zone", {}, "dead_zone"),
    *[("dead-zone", {"dead_zone": 0.1, "smooth": v}, "smooth") for v in (1, 0.0, "yes")],
    *[("normalized", {"m2_offset": v}, "m2_offset") for v in (0.0, -1.0, NAN, INF, "1", True)],
    *[("normalized", {"m2_weight": v}, "m2_weight") for v in (-1.0, NAN, INF, "1", False)],
]


@pytest.mark.parametrize(("name", "options", "key"), BAD_OPTIONS)
def test_invalid_option_names_the_key(name: str, options: dict[str, Any], key: str) -> None:
    with pytest.raises(ScenarioError, match=rf"adaptation\.{key}\b"):
        law_from_options(name, options)


# --- projection ----------------------------------------------------------------------------------


def test_projection_pack_checks_the_box_against_the_parameter_count() -> None:
    law = law_from_options("projection", box(3))
    assert law.pack(3).shape == (4 + 2 * 3,)
    for p in (2, 4):
        with pytest.raises(ScenarioError, match=r"adaptation\.lower"):
            law.pack(p)
    assert law_from_options("projection", {"bound": 1.0}).pack(5).shape == (4,)


def test_projection_check_initial() -> None:
    ball = Projection(bound=BALL_BOUND)
    ball.check_initial([BALL_BOUND, 0.0])
    ball.check_initial(np.zeros(3))
    cube = Projection(**box(3))
    cube.check_initial(list(BOX_LOWER))
    bad: list[tuple[Projection, Any]] = [
        (ball, [BALL_BOUND, 1e-6]),
        (ball, [NAN, 0.0]),
        (cube, [0.0, 1.0, -2.0, 0.0]),
        (cube, [0.0, 1.6, -2.0]),
        (cube, [-1.01, 1.0, -2.0]),
    ]
    for law, theta0 in bad:
        with pytest.raises(ScenarioError, match=r"adaptation\.initial_estimate"):
            law.check_initial(theta0)


def _set(kind: str, p: int, method: str) -> Projection:
    if kind == "ball":
        return Projection(bound=BALL_BOUND, method=method)
    return Projection(**box(p, method=method))


def _inside(law: Projection, theta: np.ndarray) -> bool:
    if law.bound is not None:
        return norm(theta) <= law.bound
    assert law.lower is not None and law.upper is not None
    return bool(np.all(np.asarray(law.lower) <= theta) and np.all(theta <= np.asarray(law.upper)))


def _centre(law: Projection, p: int) -> np.ndarray:
    if law.bound is not None:
        return np.zeros(p)
    return 0.5 * (np.asarray(law.lower) + np.asarray(law.upper))


@pytest.mark.parametrize("p", [2, 3])
@pytest.mark.parametrize("gamma_kind", ["identity", "spd"])
@pytest.mark.parametrize("integrator", ["euler", "rk4"])
@pytest.mark.parametrize("method", ["smooth", "exact"])
@pytest.mark.parametrize("kind", ["ball", "box"])
def test_projection_estimate_never_leaves_the_set(
    kind: str, method: str, integrator: str, gamma_kind: str, p: int
) -> None:
    rng = np.random.default_rng(seed(kind, method, integrator, gamma_kind, p))
    law = _set(kind, p, method)
    params = law.pack(p)
    gamma = np.eye(p) if gamma_kind == "identity" else 5.0 * spd(rng, p)
    centre = _centre(law, p)
    theta = centre.copy()
    e = np.ones(2)
    dt = 0.02
    closest = 0.0
    for _ in range(300):
        # Push away from the centre, hard and at random: Gamma phi sigma = push.
        push = (theta - centre + 0.5 * rng.normal(size=p)) * 10.0 ** rng.uniform(0, 2.5)
        phi = np.linalg.solve(gamma, push)
        sigma = 10.0 ** rng.uniform(0, 1)

        def f(th: np.ndarray, phi: np.ndarray = phi, sigma: float = sigma) -> np.ndarray:
            return call(law, th, phi, e, sigma, gamma, params)

        if integrator == "euler":
            theta = theta + dt * f(theta)
        else:
            k1 = f(theta)
            k2 = f(theta + 0.5 * dt * k1)
            k3 = f(theta + 0.5 * dt * k2)
            k4 = f(theta + dt * k3)
            theta = theta + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        law.post_step(law_context(theta, params=params))
        assert _inside(law, theta), theta
        law.check_initial(theta)
        if law.bound is not None:
            closest = max(closest, norm(theta) / law.bound)
        else:
            half = 0.5 * (np.asarray(law.upper) - np.asarray(law.lower))
            closest = max(closest, float(np.max(np.abs(theta - centre) / half)))
    assert closest > 0.99


@pytest.mark.parametrize("p", [2, 3])
@pytest.mark.parametrize("kind", ["ball", "box"])
def test_smooth_projection_is_the_gradient_inside_the_inner_set(kind: str, p: int) -> None:
    rng = np.random.default_rng(11)
    law = _set(kind, p, "smooth")
    params = law.pack(p)
    centre = _centre(law, p)
    shrink = 1.0 / math.sqrt(1.0 + law.epsilon)
    for _ in range(200):
        if law.bound is not None:
            u = rng.normal(size=p)
            theta = u / norm(u) * law.bound * shrink * rng.uniform(0, 0.999)
        else:
            half = 0.5 * (np.asarray(law.upper) - np.asarray(law.lower))
            theta = centre + half * shrink * rng.uniform(-0.999, 0.999, size=p)
        _, phi, e, sigma, gamma = random_inputs(rng, p)
        ref = np.empty(p)
        gradient_update(law_context(theta, phi, e, sigma, gamma, params), ref)
        np.testing.assert_array_equal(call(law, theta, phi, e, sigma, gamma, params), ref)


@pytest.mark.parametrize("p", [2, 3])
@pytest.mark.parametrize("gamma_kind", ["identity", "spd"])
def test_smooth_ball_never_points_outwards_on_the_boundary(gamma_kind: str, p: int) -> None:
    rng = np.random.default_rng(13 + p)
    law = Projection(bound=BALL_BOUND)
    params = law.pack(p)
    for _ in range(300):
        gamma = np.eye(p) if gamma_kind == "identity" else spd(rng, p)
        u = rng.normal(size=p)
        theta = u / norm(u) * BALL_BOUND
        _, phi, e, sigma, _ = random_inputs(rng, p)
        out = call(law, theta, phi, e, sigma, gamma, params)
        grad = gamma @ phi * sigma
        assert theta @ out <= 1e-12 * np.linalg.norm(theta) * np.linalg.norm(grad)
        # Inside the boundary layer the outward rate is only attenuated, never reversed.
        inner = theta * rng.uniform(1.0 / math.sqrt(1.0 + law.epsilon), 1.0)
        out = call(law, inner, phi, e, sigma, gamma, params)
        outward = inner @ grad
        tol = 1e-12 * np.linalg.norm(inner) * np.linalg.norm(grad)
        assert min(0.0, outward) - tol <= inner @ out <= max(0.0, outward) + tol


@pytest.mark.parametrize("gamma_kind", ["identity", "spd"])
def test_smooth_box_never_points_outwards_on_a_face(gamma_kind: str) -> None:
    p = 3
    rng = np.random.default_rng(17)
    law = Projection(**box(p))
    params = law.pack(p)
    lower, upper = np.asarray(BOX_LOWER), np.asarray(BOX_UPPER)
    for _ in range(300):
        gamma = np.eye(p) if gamma_kind == "identity" else spd(rng, p)
        theta = rng.uniform(lower, upper)
        face = int(rng.integers(p))
        theta[face] = upper[face] if rng.uniform() < 0.5 else lower[face]
        _, phi, e, sigma, _ = random_inputs(rng, p)
        out = call(law, theta, phi, e, sigma, gamma, params)
        grad = gamma @ phi * sigma
        outward = np.sign(theta[face] - 0.5 * (lower[face] + upper[face]))
        assert outward * out[face] <= 1e-12 * abs(grad[face])


@pytest.mark.parametrize("p", [2, 3])
@pytest.mark.parametrize("kind", ["ball", "box"])
def test_smooth_projection_keeps_the_lyapunov_inequality(kind: str, p: int) -> None:
    """``(thetahat - theta)^T Gamma^-1 (Proj(thetahat, Gamma y) - Gamma y) <= 0``.

    For any SPD Gamma with the ball, for diagonal Gamma with the box (Lavretsky & Wise, ch. 11),
    whenever the true theta lies in the inner set and thetahat in the outer set.
    """
    rng = np.random.default_rng(19 + p)
    law = _set(kind, p, "smooth")
    params = law.pack(p)
    centre = _centre(law, p)
    shrink = 1.0 / math.sqrt(1.0 + law.epsilon)
    for _ in range(500):
        if law.bound is not None:
            gamma = spd(rng, p)
            theta_true = rng.normal(size=p)
            theta_true *= law.bound * shrink * rng.uniform() / norm(theta_true)
            theta_hat = rng.normal(size=p)
            theta_hat *= law.bound * rng.uniform(shrink, 1.0) / norm(theta_hat)
        else:
            gamma = np.diag(rng.uniform(0.1, 10.0, size=p))
            half = 0.5 * (np.asarray(law.upper) - np.asarray(law.lower))
            theta_true = centre + half * shrink * rng.uniform(-1.0, 1.0, size=p)
            theta_hat = centre + half * rng.uniform(-1.0, 1.0, size=p)
        _, phi, e, sigma, _ = random_inputs(rng, p)
        out = call(law, theta_hat, phi, e, sigma, gamma, params)
        grad = gamma @ phi * sigma
        change = np.linalg.solve(gamma, out - grad)
        gradient_size = np.linalg.norm(np.linalg.solve(gamma, grad))
        scale = np.linalg.norm(theta_hat - theta_true) * gradient_size
        assert (theta_hat - theta_true) @ change <= 1e-12 * scale


def test_exact_projection_keeps_the_gradient_direction() -> None:
    rng = np.random.default_rng(23)
    law = Projection(bound=BALL_BOUND, method="exact")
    params = law.pack(3)
    for _ in range(50):
        theta, phi, e, sigma, gamma = random_inputs(rng, 3)
        ref = np.empty(3)
        gradient_update(law_context(theta, phi, e, sigma, gamma, params), ref)
        np.testing.assert_array_equal(call(law, theta, phi, e, sigma, gamma, params), ref)


def test_projection_post_step_is_the_euclidean_projection() -> None:
    rng = np.random.default_rng(29)
    ball = Projection(bound=BALL_BOUND)
    cube = Projection(**box(3))
    for _ in range(200):
        theta = rng.normal(size=3) * 10.0 ** rng.uniform(-1, 3)
        projected = theta.copy()
        ball.post_step(law_context(projected, params=ball.pack(3)))
        expected = theta if norm(theta) <= BALL_BOUND else theta * BALL_BOUND / norm(theta)
        np.testing.assert_allclose(projected, expected, rtol=1e-13)
        assert norm(projected) <= BALL_BOUND
        clipped = theta.copy()
        cube.post_step(law_context(clipped, params=cube.pack(3)))
        np.testing.assert_array_equal(clipped, np.clip(theta, BOX_LOWER, BOX_UPPER))


# --- sigma-modification and e-modification -------------------------------------------------------


def test_sigma_modification_decays_at_rate_sigma_lambda_gamma() -> None:
    """With phi = 0, thetahat(t) = expm(-s Gamma t) thetahat(0); one RK4 step of size h."""
    rng = np.random.default_rng(31)
    s, h = 0.3, 0.01
    law = law_from_options("sigma", {"sigma": s})
    params = law.pack(3)
    zero, e = np.zeros(3), np.ones(2)
    for gamma in (np.diag([0.5, 2.0, 8.0]), spd(rng, 3)):
        theta0 = rng.normal(size=3)
        np.testing.assert_allclose(
            call(law, theta0, zero, e, 0.7, gamma, params), -s * gamma @ theta0, rtol=1e-14
        )

        def f(th: np.ndarray, gamma: np.ndarray = gamma) -> np.ndarray:
            return call(law, th, zero, e, 0.7, gamma, params)

        k1 = f(theta0)
        k2 = f(theta0 + 0.5 * h * k1)
        k3 = f(theta0 + 0.5 * h * k2)
        k4 = f(theta0 + h * k3)
        step = theta0 + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        lam, vecs = np.linalg.eigh(gamma)
        exact = vecs @ (np.exp(-s * lam * h) * (vecs.T @ theta0))
        # RK4 local error is (s lambda h)^5 / 120 relative: below 1e-9 while s lambda h < 0.05.
        assert s * lam.max() * h < 0.05
        np.testing.assert_allclose(step, exact, rtol=0, atol=1e-9 * float(np.linalg.norm(theta0)))
    diagonal = np.diag([0.5, 2.0, 8.0])
    theta0 = np.array([1.0, -2.0, 0.5])
    rates = -call(law, theta0, zero, e, 0.7, diagonal, params) / theta0
    np.testing.assert_allclose(rates, s * np.diag(diagonal), rtol=1e-15)


def test_switching_sigma_leakage_is_zero_inside_full_outside_continuous_between() -> None:
    s, m0 = 0.4, 1.5
    law = law_from_options("sigma", {"sigma": s, "switching": True, "M0": m0})
    params = law.pack(2)
    direction = np.array([0.6, -0.8])
    zero, e, gamma = np.zeros(2), np.ones(2), np.eye(2)

    def leakage(radius: float) -> float:
        theta = direction * radius
        return float(-(theta @ call(law, theta, zero, e, 1.0, gamma, params)) / (theta @ theta))

    radii = np.linspace(1e-3, 3.5 * m0, 3001)
    leaks = np.array([leakage(r) for r in radii])
    assert np.all(leaks[radii <= m0 * (1 - 1e-12)] == 0.0)
    np.testing.assert_allclose(leaks[radii >= 2 * m0 * (1 + 1e-12)], s, rtol=1e-14)
    ramp = (radii > m0) & (radii < 2 * m0)
    np.testing.assert_allclose(leaks[ramp], s * (radii[ramp] / m0 - 1.0), rtol=1e-12, atol=1e-15)
    step = radii[1] - radii[0]
    assert np.max(np.abs(np.diff(leaks))) <= s / m0 * step * (1 + 1e-9)
    for edge in (m0, 2 * m0):
        assert abs(leakage(edge * (1 + 1e-9)) - leakage(edge * (1 - 1e-9))) < 1e-8


def test_emod_leakage_vanishes_with_the_error_signal_but_sigma_leakage_does_not() -> None:
    rng = np.random.default_rng(37)
    emod = law_from_options("e-mod", {"mu": 2.0})
    sigma_mod = law_from_options("sigma", {"sigma": 2.0})
    theta, phi, e, _, gamma = random_inputs(rng, 3)
    assert np.all(call(emod, theta, phi, e, 0.0, gamma, emod.pack(3)) == 0.0)
    assert np.any(call(sigma_mod, theta, phi, e, 0.0, gamma, sigma_mod.pack(3)) != 0.0)
    np.testing.assert_allclose(
        call(emod, theta, np.zeros(3), e, -0.5, gamma, emod.pack(3)),
        -2.0 * 0.5 * gamma @ theta,
        rtol=1e-14,
    )


# --- dead zone -----------------------------------------------------------------------------------


def _with_error_norm(rng: np.random.Generator, size: float) -> np.ndarray:
    u = rng.normal(size=2)
    return u / np.linalg.norm(u) * size


def test_hard_dead_zone_is_off_inside_and_the_gradient_outside() -> None:
    rng = np.random.default_rng(41)
    d = 0.3
    law = law_from_options("dead-zone", {"dead_zone": d})
    params = law.pack(3)
    for _ in range(200):
        theta, phi, _, sigma, gamma = random_inputs(rng, 3)
        inside = _with_error_norm(rng, d * rng.uniform(0.0, 0.999))
        assert np.all(call(law, theta, phi, inside, sigma, gamma, params) == 0.0)
        outside = _with_error_norm(rng, d * rng.uniform(1.001, 100.0))
        ref = np.empty(3)
        gradient_update(law_context(theta, phi, outside, sigma, gamma, params), ref)
        np.testing.assert_array_equal(call(law, theta, phi, outside, sigma, gamma, params), ref)


def test_smooth_dead_zone_ramps_continuously_from_d_to_2d() -> None:
    rng = np.random.default_rng(43)
    d = 0.3
    law = law_from_options("dead-zone", {"dead_zone": d, "smooth": True})
    params = law.pack(3)
    theta, phi, _, sigma, gamma = random_inputs(rng, 3)
    ref = np.empty(3)
    gradient_update(law_context(theta, phi, np.ones(2), sigma, gamma, params), ref)
    direction = _with_error_norm(rng, 1.0)

    def scale(size: float) -> float:
        out = call(law, theta, phi, direction * size, sigma, gamma, params)
        return float(out @ ref / (ref @ ref))

    sizes = np.linspace(0.0, 3.0 * d, 901)
    scales = np.array([scale(r) for r in sizes])
    assert np.all(scales[sizes <= d * (1 - 1e-12)] == 0.0)
    np.testing.assert_allclose(scales[sizes >= 2 * d * (1 + 1e-12)], 1.0, rtol=1e-14)
    assert np.all(np.diff(scales) >= -1e-14)
    assert np.max(np.abs(np.diff(scales))) <= (sizes[1] - sizes[0]) / d * (1 + 1e-9)
    for edge in (d, 2 * d):
        assert abs(scale(edge * (1 + 1e-9)) - scale(edge * (1 - 1e-9))) < 1e-8
    mid = call(law, theta, phi, direction * 1.5 * d, sigma, gamma, params)
    np.testing.assert_allclose(mid, 0.5 * ref, rtol=1e-13, atol=1e-300)


# --- normalized ----------------------------------------------------------------------------------


def test_normalized_divides_by_m2_and_bounds_the_rate() -> None:
    rng = np.random.default_rng(47)
    c0, c1 = 2.0, 0.5
    law = law_from_options("normalized", {"m2_offset": c0, "m2_weight": c1})
    params = law.pack(3)
    for _ in range(200):
        theta, phi, e, sigma, gamma = random_inputs(rng, 3)
        out = call(law, theta, phi, e, sigma, gamma, params)
        ref = np.empty(3)
        gradient_update(law_context(theta, phi, e, sigma, gamma, params), ref)
        np.testing.assert_allclose(out, ref / (c0 + c1 * phi @ phi), rtol=1e-14)
        bound = np.linalg.norm(gamma, 2) * abs(sigma) / (2.0 * math.sqrt(c0 * c1))
        assert np.linalg.norm(out) <= bound * (1 + 1e-12)
