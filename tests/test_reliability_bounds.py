"""Issue 11: work is bounded before it is done, and the PE certificate means what it says.

Reproducers of ``shared/reliability`` (time bombs, PE memory bombs, sample period overflow,
t_final rounding, the stride gap, the constant command) and other inputs of the same classes.
Numbers come from closed forms or from an independent brute-force computation (every window by
its own cumulative sum), with the tolerance stated beside them.
"""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest
from guards import assert_refused as refused
from scenario_docs import LESSON_TEXT

import mrac_analysis as ma
from mrac_analysis.certificates.excitation import DECAY_RATIO, excitation_certificate
from mrac_analysis.cli import main
from mrac_analysis.exceptions import ScenarioError
from mrac_analysis.limits import Limits
from mrac_analysis.scenario import design_with
from mrac_analysis.simulation import run as run_module
from mrac_analysis.sweep import sweep

LESSON_SIMULATION = 'dt = 0.001\nt_final = 20.0\nmethod = "rk4"\n'


def _must_not_run(*args, **kwargs):
    raise AssertionError("a kernel was compiled or run before the work was refused")


def lesson_text(simulation: str) -> str:
    """The lesson scenario with its ``[simulation]`` table body replaced."""
    assert LESSON_SIMULATION in LESSON_TEXT
    return LESSON_TEXT.replace(LESSON_SIMULATION, simulation)


# --- simulation steps (time bombs) ----------------------------------------------------------


@pytest.mark.parametrize(
    "simulation, steps",
    [
        # time_bomb_1e12_steps.toml and time_bomb_dt1e-12.toml
        ("dt = 1e-6\nt_final = 1e6\nrecord_every = 1000000000\n", "1e+12"),
        ("dt = 1e-12\nt_final = 1.0\nrecord_every = 1000000000\n", "1e+12"),
        # the same class: just past the default, and past any float
        ("dt = 1e-3\nt_final = 100000.001\nrecord_every = 1000000000\n", "1e+08"),
        ("dt = 5e-324\nt_final = 1e308\n", "inf"),
    ],
)
def test_too_many_steps_are_refused_when_the_scenario_loads(simulation, steps):
    message = refused(lesson_text(simulation), "simulation.max_steps = 1e+08", steps)
    assert "integration steps" in message


def test_max_steps_is_overridable_and_the_default_admits_1e8_steps():
    big = lesson_text("dt = 1e-6\nt_final = 1e6\nrecord_every = 1000000000\nmax_steps = 1e12\n")
    assert ma.load_scenario(big).simulation.n_steps == 10**12  # loaded, not run
    edge = lesson_text("dt = 1e-3\nt_final = 1e5\nrecord_every = 1000\n")
    settings = ma.load_scenario(edge).simulation
    assert settings.n_steps == Limits().max_steps == 10**8
    assert settings.limits == Limits()


@pytest.mark.parametrize(
    "key, value, fragment",
    [
        ("max_steps", 0, "simulation.max_steps: must be > 0"),
        ("max_steps", 1.5, "simulation.max_steps: expected a whole number"),
        ("max_memory_gib", -1, "simulation.max_memory_gib: must be > 0"),
        ("max_sweep_steps", "many", "simulation.max_sweep_steps: expected a number"),
        ("max_certificate_dimension", math.inf, "simulation.max_certificate_dimension"),
    ],
)
def test_bad_limits_are_refused(key, value, fragment):
    text = "inf" if value == math.inf else repr(value).replace("'", '"')
    refused(lesson_text(f"{LESSON_SIMULATION}{key} = {text}\n"), fragment)


def test_cli_refuses_the_time_bomb_with_one_line(tmp_path, capsys):
    path = tmp_path / "bomb.toml"
    path.write_text(lesson_text("dt = 1e-12\nt_final = 1.0\nrecord_every = 1000000000\n"))
    assert main(["simulate", str(path), "--out", str(tmp_path / "x.csv")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert f"{path}: simulation: t_final/dt = 1e+12 integration steps" in err
    assert not (tmp_path / "x.csv").exists()


# --- horizon and sample period --------------------------------------------------------------


@pytest.mark.parametrize(
    "t_final, nearest",
    [
        ("600.0004", "use 600 or 600.001"),  # tfinal_not_multiple.toml: was run as 600 s silently
        ("20.0004", "use 20 or 20.001"),
        ("1e5 + 1e-4", None),
    ],
)
def test_a_horizon_that_is_not_whole_steps_is_refused_naming_both(t_final, nearest):
    if nearest is None:  # 50000.0001 s: 2e-9 relative, far above rounding (1e-16)
        t_final, nearest = "50000.0001", "use 50000 or 50000.001"
    message = refused(
        lesson_text(f"dt = 0.001\nt_final = {t_final}\nrecord_every = 1000\n"),
        "simulation.t_final: ",
        "is not a whole number of steps dt = 0.001",
        nearest,
    )
    assert t_final in message


def test_rounding_of_the_division_is_not_a_fraction():
    # 0.1 * 3 = 0.30000000000000004 and 20 / 1e-3 = 20000.000000000004: rounding, not intent.
    assert ma.load_scenario(lesson_text("dt = 0.1\nt_final = 0.30000000000000004\n")).simulation
    assert ma.load_scenario(lesson_text(LESSON_SIMULATION)).simulation.n_steps == 20_000


@pytest.mark.parametrize("period", ["1e20", "1e16", "20.001"])
def test_a_sample_period_beyond_the_horizon_is_refused(period):
    # sample_period_overflow.toml (1e20) was an internal error in the compiled kernel.
    refused(
        lesson_text(f'dt = 0.001\nt_final = 20.0\nmethod = "sampled"\nsample_period = {period}\n'),
        "simulation.sample_period: ",
        "longer than the horizon simulation.t_final = 20.0",
    )


def test_a_sample_period_of_the_whole_horizon_is_accepted():
    text = lesson_text('dt = 0.001\nt_final = 20.0\nmethod = "sampled"\nsample_period = 20.0\n')
    assert ma.load_scenario(text).simulation.sample_ratio == 20_000


# --- memory ---------------------------------------------------------------------------------

SCALAR_P6 = """
name = "p6"
[plant]
states = ["x1"]
parameters = { a = 0.1, b = 0.1, c = 0.1, d = 0.1, e = 0.1, f = 0.1 }
equations = ["a*sin(x1) + b*cos(x1) + c*tanh(x1) + d*sin(2*x1) + e*cos(2*x1) + f*x1 + u"]
initial_state = [0.5]
[reference_model]
A = [[-1]]
B = [1]
[command]
r = "sin(t) + 0.5*sin(3.1*t)"
[adaptation]
gamma = [1, 1, 1, 1, 1, 1]
[simulation]
dt = 0.001
t_final = 10.0
"""


def test_the_pe_gram_sums_are_bounded_before_simulating(monkeypatch):
    # n = 1, p = 6, 10001 samples. One run keeps 2n + 2p + 5 = 19 signals (1,520,152 bytes);
    # the PE certificate's two cumulative sums and phi 2 p^2 + p = 78 (6,240,624 bytes).
    limit_gib = 3e6 / 1024**3
    design = ma.load_scenario(
        SCALAR_P6.replace("t_final = 10.0", f"t_final = 10.0\nmax_memory_gib = {limit_gib!r}")
    )
    with monkeypatch.context() as patch:  # refused before any kernel is compiled or run
        patch.setattr(run_module, "kernel_for", _must_not_run)
        expected = r"10,001 samples x 6 parameters need 6,240,624 bytes"
        with pytest.raises(ScenarioError, match=expected):
            ma.certify(design)
    small = limit_gib / 2
    refused(
        SCALAR_P6.replace("t_final = 10.0", f"t_final = 10.0\nmax_memory_gib = {small!r}"),
        "simulation: 10,001 recorded samples x 152 bytes need 1,520,152 bytes",
    )


def _many_parameters(count: int, simulation_extra: str = "") -> str:
    names = [f"th{i}" for i in range(count)]
    terms = " + ".join(f"{n}*sin({i + 1}*x1)" for i, n in enumerate(names))
    text = SCALAR_P6.replace(
        "parameters = { a = 0.1, b = 0.1, c = 0.1, d = 0.1, e = 0.1, f = 0.1 }",
        "parameters = { " + ", ".join(f"{n} = 0.01" for n in names) + " }",
    )
    text = text.replace(
        '"a*sin(x1) + b*cos(x1) + c*tanh(x1) + d*sin(2*x1) + e*cos(2*x1) + f*x1 + u"',
        f'"{terms} + u"',
    ).replace("gamma = [1, 1, 1, 1, 1, 1]", "gamma = 1.0")
    return text.replace("t_final = 10.0", "t_final = 10.0" + simulation_extra)


def test_too_many_parameters_for_the_sdp_are_refused_before_simulating():
    # pe_memory_p60.toml / pe_memory_bomb_p200.toml: 60 and 200 parameters. Here 33, one past
    # the default max_certificate_dimension = 32.
    design = ma.load_scenario(_many_parameters(33))
    with pytest.raises(ScenarioError, match=r"plant.parameters: 33 parameters.*= 32"):
        ma.certify(design)
    t = np.linspace(0.0, 10.0, 1001)
    phi = np.sin(np.outer(t, np.arange(1, 34)))
    with pytest.raises(ScenarioError, match="max_certificate_dimension = 32"):
        excitation_certificate(t, phi, window=2.0)
    # Without the SDP cross-check only memory bounds it; a raised limit admits the SDP.
    assert excitation_certificate(t, phi, window=2.0, use_cvxpy=False).alpha_cvxpy is None


def test_a_plant_too_large_to_analyse_is_refused_before_the_structure_analysis():
    """pe_memory_bomb_p200.toml spent 23 s in sympy before any limit ran; the plant's size is
    now checked first (the default limits are 64 states and 128 parameters)."""
    refused(
        _many_parameters(200),
        "plant: 200 parameters, more than simulation.max_parameters = 128",
    )
    refused(_many_parameters(129), "129 parameters", "raise simulation.max_parameters")
    states = [f"x{i}" for i in range(1, 66)]
    chain = ", ".join(f'"{s}"' for s in states[1:]) + ', "theta1*sin(x1) + u"'
    text = (
        f'name = "chain"\n[plant]\nstates = [{", ".join(repr(s) for s in states)}]\n'
        f"parameters = {{ theta1 = 1.0 }}\nequations = [{chain}]\n"
    ).replace("'", '"')
    refused(text, "plant: 65 states, more than simulation.max_states = 64")
    # A raised limit admits the plant (it is then bounded by the next limits: the SDP's size).
    design = ma.load_scenario(_many_parameters(129, "\nmax_parameters = 129"))
    assert design.structure.n_parameters == 129


def test_pe_memory_stays_at_two_cumulative_sums():
    """N = 20001, p = 16: the two sums are 2 N p^2 8 = 82 MB; the old code held about seven
    (N, p, p) arrays at once (290 MB). Allow the sums, phi and 64 MiB of batches."""
    t = np.linspace(0.0, 20.0, 20_001)
    phi = np.sin(np.outer(t, np.linspace(1.0, 4.0, 16)) + np.arange(16))
    tracemalloc.start()
    try:
        excitation_certificate(t, phi, window=5.0, use_cvxpy=False)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 2 * 20_001 * 16 * 16 * 8 + 64 * 1024**2, peak


# --- sweeps ---------------------------------------------------------------------------------


def test_a_huge_monte_carlo_is_refused_before_drawing(lesson):
    tracemalloc.start()
    try:
        with pytest.raises(ScenarioError, match=r"1,000,000,000 runs x 20,000 steps = 2e\+13"):
            sweep(lesson, vary={"plant.parameters.theta1": "uniform(0, 1)"}, runs=10**9)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 16 * 1024**2, peak  # the draws alone would be 8 GB


def test_a_huge_grid_is_refused_without_building_its_product(lesson):
    grid = {f"plant.parameters.theta{i % 2 + 1}": list(range(100)) for i in range(2)}
    grid["adaptation.gamma"] = [float(g) for g in range(1, 101)]
    grid["plant.initial_state[0]"] = [0.1 * k for k in range(100)]
    grid["plant.initial_state[1]"] = [0.1 * k for k in range(100)]
    with pytest.raises(ScenarioError, match=r"10,000,000,000 runs x 20,000 steps"):
        sweep(lesson, grid=grid)


def test_the_planned_total_counts_each_run_own_steps(lesson):
    short = design_with(lesson, {"simulation.t_final": 2.0, "simulation.max_sweep_steps": 5000})
    # 2 runs x 2000 steps passes the first check; dt = 5e-4 doubles one run's steps: 6000 in all.
    with pytest.raises(ScenarioError, match=r"2 runs, 6e\+03 in all, integration steps"):
        sweep(short, grid={"simulation.dt": [1e-3, 5e-4]})
    with pytest.raises(ScenarioError, match=r"3 runs x 2,000 steps = 6e\+03"):
        sweep(short, vary={"plant.parameters.theta1": "uniform(0, 1)"}, runs=3)


# --- the PE certificate checks every start --------------------------------------------------


def _every_start_levels(t: np.ndarray, phi: np.ndarray, m: int) -> np.ndarray:
    """Independent brute force: lambda_min of the trapezoid Gram of every window of m steps."""
    outer = np.einsum("ki,kj->kij", phi, phi)
    cum = np.concatenate(
        [
            np.zeros((1, *outer.shape[1:])),
            np.cumsum(0.5 * np.diff(t)[:, None, None] * (outer[:-1] + outer[1:]), axis=0),
        ]
    )
    return np.linalg.eigvalsh(cum[m:] - cum[:-m])[:, 0]


def _stride_gap() -> tuple[np.ndarray, np.ndarray]:
    """pe_stride_gap.py: bumps every 0.5 s but none in (4.003, 9.005) s but at 4.001 and 9.005."""
    t = np.round(np.arange(20_001) * 1e-3, 12)
    s = np.zeros_like(t)
    bumps = [k for k in range(0, 20_001, 500) if not 4003 < k < 9005] + [4001, 9005]
    for b in bumps:
        s[b : b + 3] = 1.0
    return t, np.column_stack([np.ones_like(t), s])


def test_the_stride_gap_is_found():
    t, phi = _stride_gap()
    levels = _every_start_levels(t, phi, 5000)
    # Independently: exactly one start, 4.004 s, sees no bump (W = [[5, 0], [0, 0]]).
    assert np.flatnonzero(levels <= 1e-9).tolist() == [4004]
    cert = excitation_certificate(t, phi, window=5.0)
    assert not cert.persistently_exciting and not cert.verified
    assert cert.weakest_window_start == pytest.approx(4.004, abs=1e-12)
    assert cert.alpha == pytest.approx(0.0, abs=1e-12)  # W exactly diag(5, 0) up to rounding
    assert "cannot identify 1.00*theta2" in cert.explanation
    assert cert.starts_total == 15_001
    assert cert.alpha_cvxpy is not None and abs(cert.alpha_cvxpy) < 1e-6 * 5.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_lower_bound_holds_for_every_start(seed):
    """Random smooth regressors: lower bound <= brute-force minimum over every start <= alpha."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 30.0, 15_001)
    freqs = rng.uniform(0.2, 3.0, size=(3, 4))
    phi = np.column_stack(
        [np.sin(np.outer(t, f) + rng.uniform(0, 6, 4)).sum(axis=1) for f in freqs]
    )
    window = 4.0
    levels = _every_start_levels(t, phi, 2000)
    cert = excitation_certificate(t, phi, window=window, use_cvxpy=False)
    # Same quadrature, different summation: agreement to rounding of |W| ~ 10 (1e-9 is ample).
    assert cert.alpha_lower_bound <= levels.min() + 1e-9
    assert levels.min() <= cert.alpha + 1e-9
    assert cert.starts_total == levels.shape[0]
    evaluated = np.round(cert.window_starts / 2e-3).astype(int)
    np.testing.assert_allclose(cert.levels, levels[evaluated], rtol=0, atol=1e-9)


# --- sustained excitation -------------------------------------------------------------------


def test_an_excitation_that_decays_is_not_persistent_even_above_the_threshold():
    """phi = e^{-0.2 t} [sin 3t, cos 3t]: each window of 2 pi/3 s is lambda I with
    lambda = int e^{-0.4 s} sin^2 ~ (pi/3) e^{-0.4 t}, far above 1e-6 of the strongest everywhere
    in 20 s (e^{-8} = 3e-4) but decaying: the old certificate said PE."""
    t = np.linspace(0.0, 20.0, 20_001)
    phi = np.exp(-0.2 * t)[:, None] * np.column_stack([np.sin(3 * t), np.cos(3 * t)])
    window = 2 * np.pi / 3
    cert = excitation_certificate(t, phi, window=window)
    assert cert.alpha > cert.threshold  # every window is excited...
    assert not cert.sustained and not cert.persistently_exciting and not cert.verified
    # ...but phi(t + c) = e^{-0.2 c} R(3c) phi(t), so W(t + c) = e^{-0.4 c} R W(t) R^T and the
    # level scales exactly by e^{-0.4 c}. The weakest first window starts at T, the weakest last
    # one at 20 - T: ratio e^{-0.4 (20 - 2T)} = 1.8e-3 (1e-2: starts on the 1 ms grid, O(h^2)).
    expected = math.exp(-0.4 * (20 - 2 * window))
    assert cert.decay_ratio == pytest.approx(expected, rel=1e-2)
    assert "decays over the horizon" in cert.explanation
    assert cert.margin < 0


def test_a_growing_excitation_is_sustained():
    t = np.linspace(0.0, 20.0, 20_001)
    phi = (1 + 0.1 * t)[:, None] * np.column_stack([np.sin(3 * t), np.cos(3 * t)])
    cert = excitation_certificate(t, phi, window=2 * np.pi / 3)
    assert cert.sustained and cert.persistently_exciting and cert.verified
    assert cert.decay_ratio > 1  # (1 + 0.1 * 17.9)^2 / 1 ~ 7.8 at the last windows


@pytest.mark.parametrize(
    "command, t_final",
    [
        ("1", 20.0),  # pe_constant_command.toml: was PE (exit 0 with --require-pe)
        ("1", 40.0),  # pe_constant_command_40s.toml
        ("exp(-t)", 20.0),
        ("(0.8*sin(0.7*t) + 0.35*sin(1.9*t))*(1 - sign(t - 10))/2", 20.0),  # stops at t = 10
        ("0", 20.0),  # lesson problem 5
    ],
)
def test_commands_whose_excitation_dies_out_are_not_pe(lesson, command, t_final):
    design = design_with(lesson, {"command.r": command, "simulation.t_final": t_final})
    cert = ma.certify(design).excitation
    assert not cert.persistently_exciting and not cert.verified
    assert not cert.sustained  # each also decays
    assert cert.decay_ratio < DECAY_RATIO
    assert cert.window <= t_final / 4


def test_a_constant_command_is_not_pe_at_half_the_horizon_either(lesson):
    design = design_with(lesson, {"command.r": "1"})
    cert = ma.certify(design, pe_window=10.0).excitation
    assert cert.alpha > cert.threshold  # the old verdict: every window above the threshold
    assert not cert.persistently_exciting
    assert "not shown to be persistently exciting: the excitation decays" in cert.explanation


def test_the_lesson_two_sine_command_stays_pe(lesson, lesson_run):
    cert = ma.certify(lesson, trajectory=lesson_run).excitation
    assert cert.persistently_exciting and cert.verified and cert.sustained
    assert cert.starts_total == math.floor((20.0 - cert.window) / 1e-3 + 1e-6) + 1
    assert cert.alpha_cvxpy == pytest.approx(cert.alpha, rel=1e-6)  # Clarabel ~1e-8
    assert "every one of the" in cert.checked and "sustained" in cert.checked


def test_certify_require_pe_fails_for_the_constant_command(tmp_path, capsys):
    path = tmp_path / "constant.toml"
    path.write_text(LESSON_TEXT.replace('r = "0.8*sin(0.7*t) + 0.35*sin(1.9*t)"', 'r = "1"'))
    assert 'r = "1"' in path.read_text()
    assert main(["certify", str(path), "--require-pe"]) == 1
    assert "persistent excitation: no" in capsys.readouterr().out


def _circle() -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, 10 * 2 * np.pi, 10_001)
    return t, np.column_stack([np.sin(t), np.cos(t)])


def test_a_threshold_between_overlap_and_window_refines_down_to_neighbours():
    """phi = [sin t, cos t]: every 2 pi window is pi I, an overlap of a few samples less is
    (L - |sin L|)/2 < pi - 1e-3. With the threshold at pi - 1e-4 only exact windows clear it,
    so the certificate must evaluate every one of the 9001 starts."""
    t, phi = _circle()
    cert = excitation_certificate(t, phi, window=2 * np.pi, threshold=np.pi - 1e-4)
    assert cert.persistently_exciting and cert.verified
    assert cert.window_starts.shape[0] == cert.starts_total == 9001
    assert cert.alpha_lower_bound == pytest.approx(np.pi, abs=1e-9)  # trapezoid exact, ~1e-13


def test_past_the_evaluation_limit_the_verdict_is_not_shown(monkeypatch):
    from mrac_analysis.certificates import excitation

    monkeypatch.setattr(excitation, "MAX_EVALUATIONS", 3000)
    t, phi = _circle()
    cert = excitation_certificate(t, phi, window=2 * np.pi, threshold=np.pi - 1e-4)
    assert cert.alpha > cert.threshold  # no evaluated window fails...
    assert cert.starts_unresolved > 0  # ...but the bound could not be closed everywhere
    assert not cert.persistently_exciting and not cert.verified
    assert "not shown to be persistently exciting" in cert.explanation
    assert "the limit of 3000" in cert.explanation
