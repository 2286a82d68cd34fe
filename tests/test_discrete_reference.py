"""``simulation.reference_model = "discrete"``: the sampled controller's own reference model,
discretised exactly for a zero-order-held command (issue 17).

Independent sources: python-control's ``c2d(..., "zoh")`` and the eigen-decomposition closed form
for ``Ad``, ``Bd``; a sampled loop written out here by hand (the lesson's plant by RK4 at ``dt``,
the controller, its Euler estimator and the recursion ``xm[k+1] = Ad xm[k] + Bd r[k]`` every
``Ts``) for the simulation; the recursion itself on the recorded signals for several inputs and
for the hedge.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

import mrac_analysis as ma
from mrac_analysis.design import discrete_reference
from mrac_analysis.exceptions import ScenarioError
from mrac_analysis.scenario import design_with
from mrac_analysis.simulation.inputs import kernel_inputs
from mrac_analysis.simulation.run import run_raw

TS = 0.01
SAMPLED = {"simulation.method": "sampled", "simulation.sample_period": TS}
DISCRETE = {**SAMPLED, "simulation.reference_model": "discrete"}


@pytest.fixture(scope="module")
def lesson_discrete(lesson: ma.Design) -> ma.Design:
    return design_with(lesson, {**DISCRETE, "simulation.t_final": 3.0})


def test_zoh_matrices_equal_c2d_and_the_closed_form(lesson: ma.Design) -> None:
    control = pytest.importorskip("control")
    Am, bm = lesson.reference.Am, lesson.reference.bm
    Ad, Bd, Bh = discrete_reference(Am, bm, lesson.plant.b, TS)
    system = control.c2d(control.ss(Am, bm.reshape(-1, 1), np.eye(2), 0), TS, "zoh")
    # c2d uses the same augmented exponential: equal to rounding (1e-14 absolute).
    np.testing.assert_allclose(Ad, system.A, rtol=0, atol=1e-14)
    np.testing.assert_allclose(Bd, system.B.ravel(), rtol=0, atol=1e-14)
    # Closed form: Ad = V exp(L Ts) V^-1, Bd = Am^-1 (Ad - I) bm (Am is invertible), 1e-12.
    values, vectors = np.linalg.eig(Am)
    closed = (vectors @ np.diag(np.exp(values * TS)) @ np.linalg.inv(vectors)).real
    np.testing.assert_allclose(Ad, closed, rtol=0, atol=1e-12)
    np.testing.assert_allclose(Bd, np.linalg.solve(Am, (closed - np.eye(2)) @ bm), atol=1e-12)
    # The hedge's column is the same integral applied to b.
    np.testing.assert_allclose(Bh, np.linalg.solve(Am, (closed - np.eye(2)) @ lesson.plant.b))


def test_the_sampled_run_equals_a_hand_written_loop(lesson_discrete: ma.Design) -> None:
    """The lesson (gradient law, theta = (1.2, -0.4)) sampled at Ts = 10 dt with the discrete
    reference model, written out: agreement to 1e-12 relative (the same operations; only the
    order of a few sums may differ)."""
    design = lesson_discrete
    dt, ratio = design.simulation.dt, design.simulation.sample_ratio
    n_steps = design.simulation.n_steps
    Ad, Bd, _ = design.discrete_reference
    theta1, theta2 = 1.2, -0.4
    kx, kr = np.asarray(design.gains.kx), float(design.gains.kr)
    Pb = design.P @ design.plant.b
    gamma = np.asarray(design.gamma)

    def plant(x: np.ndarray, u: float) -> np.ndarray:
        return np.array([x[1], theta1 * math.sin(x[0]) + theta2 * x[0] * x[1] + u])

    def command(t: float) -> float:
        return 0.8 * math.sin(0.7 * t) + 0.35 * math.sin(1.9 * t)

    x = np.array([0.8, -0.3])
    xm = np.zeros(2)
    th = np.zeros(2)
    u = 0.0
    r_held = 0.0
    xs, xms, ths = [], [], []
    for k in range(n_steps + 1):
        t = k * dt
        if k % ratio == 0:
            if k > 0:
                xm = Ad @ xm + Bd * r_held
            r_held = command(t)
            e = x - xm
            phi = np.array([math.sin(x[0]), x[0] * x[1]])
            th = th + ratio * dt * (gamma @ phi) * float(e @ Pb)
            u = float(kx @ x + kr * r_held - th @ phi)
        xs.append(x.copy())
        xms.append(xm.copy())
        ths.append(th.copy())
        if k == n_steps:
            break
        k1 = plant(x, u)
        k2 = plant(x + 0.5 * dt * k1, u)
        k3 = plant(x + 0.5 * dt * k2, u)
        k4 = plant(x + dt * k3, u)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    run = ma.simulate(design)
    for mine, theirs in ((xs, run.x), (xms, run.xm), (ths, run.theta_hat)):
        mine_ = np.array(mine)
        scale = np.max(np.abs(theirs))
        assert np.max(np.abs(mine_ - theirs)) <= 1e-12 * scale


def test_xm_is_held_between_samples_and_lags_the_continuous_one(
    lesson_discrete: ma.Design,
) -> None:
    run = ma.simulate(lesson_discrete)
    ratio = lesson_discrete.simulation.sample_ratio
    xm = run.xm[: (run.xm.shape[0] - 1) // ratio * ratio].reshape(-1, ratio, 2)
    assert np.all(xm == xm[:, :1, :])  # zero-order hold of xm[k] over each period
    continuous = ma.simulate(
        design_with(lesson_discrete, {"simulation.reference_model": "continuous"})
    )
    # Different models of the same reference: close (a sample's lag), not equal.
    gap = np.max(np.abs(run.xm - continuous.xm))
    assert 0 < gap < 0.05


def test_continuous_is_the_default_and_unchanged(lesson: ma.Design) -> None:
    sampled = design_with(lesson, {**SAMPLED, "simulation.t_final": 2.0})
    explicit = design_with(sampled, {"simulation.reference_model": "continuous"})
    assert sampled.simulation.reference_model == "continuous"
    a, b = run_raw(sampled), run_raw(explicit)
    assert np.array_equal(a.z, b.z) and np.array_equal(a.aux, b.aux)
    assert kernel_inputs(sampled).discrete_ref is False


def _recursion(design: ma.Design, hedge: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The recorded xm at the samples and the recursion from the recorded r, u, u_cmd."""
    ratio = design.simulation.sample_ratio
    inputs = replace(kernel_inputs(design), record_every=ratio)
    raw = run_raw(design, inputs)
    n, m = design.plant.n_states, design.plant.n_inputs
    Ad, Bd, Bh = (np.asarray(a).reshape(n, -1) for a in design.discrete_reference)
    xm = raw.z[:, n : 2 * n]
    r, u, ucmd = (raw.aux[:, k * m : (k + 1) * m] for k in (3, 0, 1))
    step = xm[:-2] @ Ad.T + r[:-2] @ Bd.T
    if hedge:
        step += (u[:-2] - ucmd[:-2]) @ Bh.T
    return xm[1:-1], step


def test_several_inputs_follow_the_recursion() -> None:
    design = design_with(
        ma.load_scenario("aircraft-lateral-direct"), {**DISCRETE, "simulation.t_final": 5.0}
    )
    recorded, recursion = _recursion(design)
    np.testing.assert_allclose(recorded, recursion, rtol=0, atol=1e-13)


def test_the_hedge_enters_the_discrete_update(lesson: ma.Design) -> None:
    design = design_with(
        lesson,
        {**DISCRETE, "simulation.t_final": 5.0, "actuator.limit": 1.0, "actuator.mode": "hedge"},
    )
    recorded, recursion = _recursion(design, hedge=True)
    np.testing.assert_allclose(recorded, recursion, rtol=0, atol=1e-13)
    plain, _ = _recursion(design_with(design, {"actuator.mode": "clip"}))
    assert np.max(np.abs(plain - recorded)) > 1e-3  # the limit is active: the hedge matters


@pytest.mark.parametrize(
    ("changes", "fragment"),
    [
        ({"simulation.reference_model": "discrete"}, "with method = 'rk4'"),
        ({**SAMPLED, "simulation.reference_model": "zoh"}, "got 'zoh'"),
    ],
)
def test_refused_by_name(lesson: ma.Design, changes: dict, fragment: str) -> None:
    with pytest.raises(ScenarioError, match=r"^simulation\.reference_model: ") as info:
        design_with(lesson, changes)
    assert fragment in str(info.value) and "'continuous' or 'discrete'" in str(info.value)


def test_cli_refusal_is_exit_2(tmp_path, capsys) -> None:
    from importlib import resources

    from mrac_analysis.cli import main

    text = resources.files("mrac_analysis.scenarios").joinpath("lesson-18-2.toml").read_text()
    path = tmp_path / "bad.toml"
    path.write_text(text.replace('method = "rk4"', 'method = "rk4"\nreference_model = "discrete"'))
    code = main(["simulate", str(path), "--out", str(tmp_path / "x.csv")])
    err = capsys.readouterr().err
    assert code == 2 and len(err.splitlines()) == 1 and "simulation.reference_model" in err
