"""Direct MRAC with several inputs (issue 13) on a lateral-directional aircraft model.

The closed loop is written here again from Lavretsky & Wise (2013), ch. 10, in matrix form,
with the plant's equations typed by hand and ``P`` from the Kronecker form
(``tests/direct_reference.lyapunov_kron``), and integrated by ``solve_ivp`` (DOP853, rtol 1e-11):
nothing is shared with the library's kernel.

    xdot = f(x, u),  u = Kx^T x + Kr^T r - Theta^T Phi(x),  sigma = B^T P e sgn(Lambda)
    Kx_dot = -Gamma_x x sigma^T,  Kr_dot = -Gamma_r r sigma^T,  Theta_dot = Gamma_theta Phi sigma^T
"""

from __future__ import annotations

import numpy as np
import pytest
from direct_reference import lyapunov_kron
from scipy.integrate import solve_ivp

from mrac_analysis import load_scenario, simulate
from mrac_analysis.exceptions import ScenarioError
from mrac_analysis.scenario import design_with

SCENARIO = "aircraft-lateral-direct"  # built in
# Smooth commands (the shipped file's square wave jumps; solve_ivp would need splitting).
SMOOTH = {
    "command.r": ["0.5*sin(0.7*t)", "0.3*cos(0.4*t)"],
    "simulation.t_final": 8.0,
}

B = np.array([[0.0, 0.0], [10.0, 2.0], [-0.5, -3.0]])
LAMBDA = np.array([0.7, 0.5])
AM = np.array([[-0.3, 0.05, -1.0], [-1.0, -4.0, 0.0], [2.0, 0.0, -3.0]])
BM = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 3.0]])


def _plant(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    beta, p, r = x
    da, dr = u
    return np.array(
        [
            -0.3 * beta + 0.05 * p - r,
            -8.0 * beta - 2 * p + 0.5 * r + 0.4 * abs(beta) * p + 10 * 0.7 * da + 2 * 0.5 * dr,
            3.0 * beta - 0.05 * p - 0.4 * r - 0.5 * 0.7 * da - 3 * 0.5 * dr,
        ]
    )


def _reference(t_grid: np.ndarray, d: float = 0.0) -> dict[str, np.ndarray]:
    """The closed loop by solve_ivp; ``d`` a constant matched disturbance on every input."""
    P = lyapunov_kron(AM, np.eye(3))
    gx, gr, gt = np.eye(3), np.eye(2), 2.0

    def command(t: float) -> np.ndarray:
        return np.array([0.5 * np.sin(0.7 * t), 0.3 * np.cos(0.4 * t)])

    def unpack(z: np.ndarray):
        x, xm = z[:3], z[3:6]
        Kx = z[6:12].reshape(3, 2)
        Kr = z[12:16].reshape(2, 2)
        Th = z[16:18].reshape(1, 2)
        return x, xm, Kx, Kr, Th

    def control(z: np.ndarray, r: np.ndarray) -> np.ndarray:
        x, _, Kx, Kr, Th = unpack(z)
        phi = np.array([abs(x[0]) * x[1]])
        return Kx.T @ x + Kr.T @ r - Th.T @ phi

    def rhs(t: float, z: np.ndarray) -> np.ndarray:
        x, xm, _, _, _ = unpack(z)
        r = command(t)
        u = control(z, r)
        sigma = B.T @ P @ (x - xm) * np.sign(LAMBDA)
        phi = np.array([abs(x[0]) * x[1]])
        return np.concatenate(
            [
                _plant(x, u + d),
                AM @ xm + BM @ r,
                (-(gx @ x)[:, None] * sigma[None, :]).reshape(-1),
                (-(gr @ r)[:, None] * sigma[None, :]).reshape(-1),
                (gt * phi[:, None] * sigma[None, :]).reshape(-1),
            ]
        )

    z0 = np.zeros(18)
    z0[0] = 0.05
    sol = solve_ivp(
        rhs, (0.0, t_grid[-1]), z0, method="DOP853", rtol=1e-11, atol=1e-12, t_eval=t_grid
    )
    assert sol.success
    Z = sol.y.T
    u = np.array([control(z, command(t)) for t, z in zip(t_grid, Z, strict=True)])
    return {
        "x": Z[:, :3],
        "xm": Z[:, 3:6],
        "kx_hat": Z[:, 6:12].reshape(-1, 3, 2),
        "kr_hat": Z[:, 12:16].reshape(-1, 2, 2),
        "theta_hat": Z[:, 16:18],
        "u": u,
    }


@pytest.fixture(scope="module")
def design():
    return design_with(load_scenario(SCENARIO), SMOOTH)


def test_the_closed_loop_of_two_inputs_matches_an_independent_integration(design):
    run = simulate(design)
    ref = _reference(run.t)
    # RK4 at dt = 1e-3 against DOP853 at rtol 1e-11: the loop's fastest mode is about 4 1/s,
    # so RK4's global error is of order (4 dt)^4 * t ~ 1e-9; 1e-7 leaves margin and still
    # catches any wrong sign, gain or index (those change the signals at order 1e-2).
    for name in ("x", "xm", "kx_hat", "kr_hat", "theta_hat", "u"):
        np.testing.assert_allclose(getattr(run, name), ref[name], atol=1e-7, err_msg=name)
    assert run.u.shape == (run.t.shape[0], 2)
    np.testing.assert_allclose(run.r[:, 0], 0.5 * np.sin(0.7 * run.t), atol=1e-15)


def test_V_decreases_along_the_run_of_two_inputs(design):
    """V = e^T P e + sum_c |lambda_c| w~_c^T Gamma^-1 w~_c never increases (Vdot = -e^T Q e):
    an independent check of the update signs and of the |lambda_c| weights."""
    run = simulate(design)
    dV = np.diff(run.V)
    # RK4's per-step error on V is of order 1e-13 here; an increase beyond it is a defect.
    assert dV.max() <= 1e-12
    # V(0) - V(T) = int e^T Q e dt (Q = I): the trapezoid rule at dt = 1e-3 is within 1e-6
    # of the integral of this smooth integrand.
    dissipated = np.trapezoid(np.einsum("ki,ki->k", run.e, run.e), run.t)
    assert abs((run.V[0] - run.V[-1]) - dissipated) <= 1e-6 * run.V[0]


def test_the_csv_names_every_input(design, tmp_path):
    run = simulate(design)
    text = run.to_csv()
    assert text is not None
    header = text.splitlines()[0].split(",")
    assert header[10:16] == ["theta_hat1_1", "theta_hat1_2", "u1", "u2", "r1", "r2"]
    assert header[16:18] == ["kx_hat1_1", "kx_hat1_2"]
    assert header[-1] == "kr_hat2_2"
    last = np.array(text.splitlines()[-1].split(","), dtype=float)
    np.testing.assert_allclose(last[16:22], run.kx_hat[-1].reshape(-1), rtol=1e-14)


def _sampled_reference(dt: float, ratio: int, n_steps: int) -> dict[str, np.ndarray]:
    """Section 8.1 with two inputs, written out: at each sample the estimates take one Euler
    step of Ts = ratio * dt, then u is computed and held; plant and reference model by RK4."""
    P = lyapunov_kron(AM, np.eye(3))
    ts = ratio * dt

    def command(t: float) -> np.ndarray:
        return np.array([0.5 * np.sin(0.7 * t), 0.3 * np.cos(0.4 * t)])

    def f(t: float, y: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.concatenate([_plant(y[:3], u), AM @ y[3:] + BM @ command(t)])

    y = np.array([0.05, 0, 0, 0, 0, 0.0])
    Kx, Kr, Th = np.zeros((3, 2)), np.zeros((2, 2)), np.zeros((1, 2))
    out = {"x": [], "kx_hat": [], "u": []}
    u = np.zeros(2)
    for k in range(n_steps + 1):
        t = k * dt
        if k % ratio == 0:
            x, xm, r = y[:3], y[3:], command(t)
            phi = np.array([abs(x[0]) * x[1]])
            sigma = B.T @ P @ (x - xm)
            Kx = Kx - ts * np.outer(x, sigma)
            Kr = Kr - ts * np.outer(r, sigma)
            Th = Th + ts * 2.0 * np.outer(phi, sigma)
            u = Kx.T @ x + Kr.T @ r - Th.T @ phi
        out["x"].append(y[:3].copy())
        out["kx_hat"].append(Kx.copy())
        out["u"].append(u.copy())
        k1 = f(t, y, u)
        k2 = f(t + dt / 2, y + dt / 2 * k1, u)
        k3 = f(t + dt / 2, y + dt / 2 * k2, u)
        k4 = f(t + dt, y + dt * k3, u)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return {name: np.array(values) for name, values in out.items()}


def test_the_sampled_estimator_of_two_inputs_matches_a_written_out_loop(design):
    sampled = design_with(
        design,
        {"simulation.method": "sampled", "simulation.sample_period": 0.01, "simulation.t_final": 4},
    )
    run = simulate(sampled)
    ref = _sampled_reference(1e-3, 10, 4000)
    # The same discrete equations in another order of operations: rounding only (1e-12).
    for name in ("x", "kx_hat", "u"):
        np.testing.assert_allclose(getattr(run, name), ref[name], atol=1e-12, err_msg=name)


def test_a_matched_disturbance_enters_every_input(design):
    run = simulate(design_with(design, {"uncertainty.matched": "0.1"}))
    ref = _reference(run.t, d=0.1)
    # As in the undisturbed comparison: RK4 at dt = 1e-3 against DOP853 at rtol 1e-11.
    for name in ("x", "kx_hat", "u"):
        np.testing.assert_allclose(getattr(run, name), ref[name], atol=1e-7, err_msg=name)


def test_a_law_with_a_state_or_filters_is_refused_by_name(design):
    with pytest.raises(ScenarioError, match=r"adaptation\.law: .*law 'mit'"):
        simulate(design_with(design, {"adaptation.law": "mit", "adaptation.filter_pole": 1.0}))


def test_a_command_list_must_have_one_formula_per_input(design):
    with pytest.raises(ScenarioError, match=r"command\.r: the plant has 2 inputs"):
        design_with(design, {"command.r": ["sin(t)"]})
    with pytest.raises(ScenarioError, match=r"reference_model\.B: must be 3 x 2"):
        design_with(design, {"reference_model.B": [[0], [4], [0]]})


def _cli(capsys, *args: str) -> tuple[int, str, str]:
    from mrac_analysis.cli import main

    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_certify_reports_every_input(capsys):
    import json

    code, out, err = _cli(capsys, "certify", SCENARIO, "--json")
    assert code == 0, err
    document = json.loads(out)
    structure = document["structure"]
    assert structure["inputs"] == ["da", "dr"]
    assert [g["parameter"] for g in structure["Lambda"]] == ["l1", "l2"]
    assert [g["value"] for g in structure["Lambda"]] == [0.7, 0.5]
    assert np.shape(structure["Kx"]) == (3, 2) and np.shape(structure["Kr"]) == (2, 2)
    # Kr* from B Lambda Kr*^T = Bm on the rows B reaches, solved here (1e-12: a 2x2 solve).
    Kr = np.linalg.solve(B[1:] * LAMBDA, BM[1:]).T
    np.testing.assert_allclose(structure["Kr"], Kr, rtol=1e-12, atol=1e-15)
    assert document["stability_verified"] and document["decrease_verified"]


def test_cli_variants_and_sweep_run_two_inputs(capsys, tmp_path):
    code, out, err = _cli(capsys, "variants", SCENARIO, "--laws", "gradient", "sigma")
    assert code == 0, err
    assert "sigma" in out
    runs = tmp_path / "runs.csv"
    code, _, err = _cli(
        capsys, "sweep", SCENARIO, "--grid", "plant.parameters.k1=0.2,0.6", "--out", str(runs)
    )
    assert code == 0, err
    rows = runs.read_text().splitlines()
    assert len(rows) == 3 and all(row.endswith(",ok") for row in rows[1:])


@pytest.mark.slow
def test_cli_report_on_two_inputs(tmp_path, capsys):
    out_dir = tmp_path / "report"
    code, out, err = _cli(capsys, "report", SCENARIO, "--out", str(out_dir))
    assert code == 0, err
    assert "not available" not in out + err
    header = (out_dir / "trajectory.csv").read_text().splitlines()[0]
    assert header.endswith("kr_hat2_1,kr_hat2_2")


def test_projection_takes_its_box_from_the_declared_bounds_of_every_input(design):
    """Every parameter bounded: the default box is the hull, over the box's corners and over
    the inputs, of the ideal blocks [Theta_j; Kx[:, j]; Kr[:, j]], each solved here by numpy."""
    import itertools

    bounded = design_with(
        design,
        {
            "plant.parameters.Lb": {"value": -8.0, "min": -9.0, "max": -7.0},
            "plant.parameters.Nb": {"value": 3.0, "min": 2.5, "max": 3.5},
            "plant.parameters.k1": {"value": 0.4, "min": 0.3, "max": 0.5},
            "plant.parameters.l1": {"value": 0.7, "min": 0.6, "max": 0.8},
            "plant.parameters.l2": {"value": 0.5, "min": 0.4, "max": 0.6},
            "adaptation.law": "projection",
        },
    )
    blocks = []
    for Lb, Nb, k1, l1, l2 in itertools.product(
        (-9.0, -7.0), (2.5, 3.5), (0.3, 0.5), (0.6, 0.8), (0.4, 0.6)
    ):
        A = np.array([[-0.3, 0.05, -1.0], [Lb, -2.0, 0.5], [Nb, -0.05, -0.4]])
        BL = B[1:] * [l1, l2]
        Kx = np.linalg.solve(BL, (AM - A)[1:]).T
        Kr = np.linalg.solve(BL, BM[1:]).T
        theta = np.linalg.solve(BL, [k1, 0.0])
        for j in range(2):
            blocks.append(np.concatenate([[theta[j]], Kx[:, j], Kr[:, j]]))
    blocks.append(np.zeros(6))  # the initial estimate, which the box must contain
    lower, upper = np.min(blocks, axis=0), np.max(blocks, axis=0)
    # 1e-12: 2x2 solves at each corner, the same arithmetic up to rounding.
    np.testing.assert_allclose(bounded.law.settings()["lower"], lower, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(bounded.law.settings()["upper"], upper, rtol=1e-12, atol=1e-15)
    run = simulate(bounded)
    w = run.estimate.reshape(len(run.t), 2, 6)
    assert np.all(w >= lower - 1e-9) and np.all(w <= upper + 1e-9)


def test_a_dask_sweep_of_two_inputs_equals_the_local_one(design):
    """Monte Carlo over a parameter and a gain of the two-input design, on a local Dask
    cluster (threads) and on local threads: the same table, byte for byte."""
    distributed = pytest.importorskip("distributed")
    from mrac_analysis.sweep import sweep

    short = design_with(design, {"simulation.t_final": 2.0})
    plan = {
        "vary": {"plant.parameters.k1": "uniform(0.2, 0.6)"},
        "grid": {"adaptation.gamma_r": [[1, 1], [2, 2]]},
        "runs": 2,
        "seed": 5,
    }
    local = sweep(short, **plan, jobs=2)
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=False,
        host="127.0.0.1",
        protocol="tcp://",
        dashboard_address=None,
    ) as cluster:
        remote = sweep(short, **plan, scheduler=cluster.scheduler_address)
    assert remote.to_csv() == local.to_csv()
    assert local.to_csv().count(",ok") == 4
