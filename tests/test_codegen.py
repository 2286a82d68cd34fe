"""The generated C is the analysed controller (issue 17): compiled with the system C compiler
under ``-std=c99 -pedantic -Wall -Wextra -Werror`` and loaded with ctypes, it reproduces the
library's sampled simulation (``reference_model = "discrete"``) sample by sample.

Two proofs per case: a replay (the simulation's recorded ``x_k``, ``r_k`` in, ``u_k``, the
estimates and ``xm[k]`` compared, at most 1e-12 relative to each signal's peak) and, for one
and for several inputs, a co-simulation (the plant integrated here by RK4 from the kernel's
printed ``plant_rhs``, the C controller in the loop) equal to the library's run to 1e-12. The
cases cover the lesson, the laws of robust-variants, a direct-form scenario and the two-input
``aircraft-lateral-direct``, every supported law and the three saturation modes. Concurrent
learning (a law with a state of its own: the ring of samples, the history stack, ``S``, ``v``
and, in the direct form, ``mu``) is also compared through its state: ``mu`` at every sample and
the final stack against :func:`~mrac_analysis.certificates.stack_history` (the law's
``post_step`` replayed in Python over the run's samples).
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from test_concurrent_learning import KNOWN_H as CL_KNOWN_H

import mrac_analysis as ma
from mrac_analysis.ccode import codegen_design, generate_c, write_c
from mrac_analysis.ccode.measure import (
    Controller,
    c_compiler,
    compile_c,
    replay,
    sample_records,
)
from mrac_analysis.certificates.stack_history import stack_history
from mrac_analysis.cli import main
from mrac_analysis.exceptions import ScenarioError
from mrac_analysis.laws import LAWS, register_law
from mrac_analysis.laws.concurrent import ConcurrentLearning
from mrac_analysis.laws.concurrent_kernels import H_COUNT, H_EVENTS, H_LAMBDA, H_MU
from mrac_analysis.scenario import design_with

needs_cc = pytest.mark.skipif(c_compiler() is None, reason="no C compiler (cc or $CC) found")

TS = 0.01
CL = {"adaptation.law": "concurrent-learning"}
# The lesson's plant with a known matched term h(x) = 0.5 x1^2 + cos(x2) (the stack records h),
# the concurrent-learning tests' scenario.
KNOWN_H = tomllib.loads(CL_KNOWN_H)
LIMIT = {"actuator.limit": 1.0}
SMALL = {"actuator.limit": 0.3}  # the two-input loop's peak |u| is about 0.7
CASES: dict[str, tuple[str, dict[str, Any]]] = {
    "lesson-gradient": ("lesson-18-2", {}),
    "lesson-sigma-switching-hedge": (
        "lesson-18-2",
        {
            "adaptation.law": "sigma",
            "adaptation.sigma": 0.2,
            "adaptation.switching": True,
            "adaptation.M0": 1.0,
            **LIMIT,
            "actuator.mode": "hedge",
        },
    ),
    "lesson-deadzone-smooth-freeze": (
        "lesson-18-2",
        {
            "adaptation.law": "dead-zone",
            "adaptation.dead_zone": 0.02,
            "adaptation.smooth": True,
            **LIMIT,
            "actuator.mode": "freeze",
        },
    ),
    "lesson-normalized-clip": ("lesson-18-2", {"adaptation.law": "normalized", **LIMIT}),
    "lesson-projection-box-exact": (
        "lesson-18-2",
        {
            "adaptation.law": "projection",
            "adaptation.lower": [-1.0, -1.0],
            "adaptation.upper": [1.0, 0.2],
            "adaptation.method": "exact",
        },
    ),
    # robust-variants' [experiments.variants] laws with its options.
    "robust-gradient": ("robust-variants", {}),
    "robust-projection": (
        "robust-variants",
        {"adaptation.law": "projection", "adaptation.bound": 2.0},
    ),
    "robust-sigma": ("robust-variants", {"adaptation.law": "sigma", "adaptation.sigma": 0.05}),
    "robust-e-mod": ("robust-variants", {"adaptation.law": "e-mod", "adaptation.mu": 0.5}),
    "robust-dead-zone": (
        "robust-variants",
        {"adaptation.law": "dead-zone", "adaptation.dead_zone": 0.05},
    ),
    "wing-rock-direct": ("wing-rock-direct", {}),
    "wing-rock-direct-projection": (
        "wing-rock-direct",
        {"adaptation.law": "projection", "adaptation.bound": 30.0},
    ),
    # Concurrent learning: estimated derivatives (default options); the oracle's exact xdot with
    # a small stack; the other options with the exact projection ball binding and freeze; the
    # direct form (gamma_c = 0.3: the default 1 diverges there, docs/laws.md) estimating mu
    # (with the oracle, at gamma_mu = 2); a known h.
    "lesson-concurrent": ("lesson-18-2", CL),
    "lesson-concurrent-exact": (
        "lesson-18-2",
        {**CL, "adaptation.xdot": "exact", "adaptation.stack_size": 5, "adaptation.novelty": 0.0},
    ),
    "lesson-concurrent-options-freeze": (
        "lesson-18-2",
        {
            **CL,
            "adaptation.gamma_c": 0.5,
            "adaptation.delay": 3,
            "adaptation.bound": 1.0,
            "adaptation.stack_size": 5,
            "actuator.limit": 1.5,
            "actuator.mode": "freeze",
        },
    ),
    "wing-rock-direct-concurrent": ("wing-rock-direct", {**CL, "adaptation.gamma_c": 0.3}),
    "wing-rock-direct-concurrent-exact": (
        "wing-rock-direct",
        {**CL, "adaptation.gamma_c": 0.3, "adaptation.xdot": "exact", "adaptation.gamma_mu": 2.0},
    ),
    "known-h-concurrent": ("lesson-known-h", CL),
    "aircraft-lateral-direct": ("aircraft-lateral-direct", {}),
    "aircraft-e-mod-freeze": (
        "aircraft-lateral-direct",
        {"adaptation.law": "e-mod", "adaptation.mu": 0.1, **SMALL, "actuator.mode": "freeze"},
    ),
    "aircraft-sigma-hedge": (
        "aircraft-lateral-direct",
        {"adaptation.law": "sigma", "adaptation.sigma": 0.1, **SMALL, "actuator.mode": "hedge"},
    ),
}
T_FINAL = {"robust-variants": 100.0}
# Each case compiles a kernel of its own (a few seconds, more on a loaded machine): the lesson,
# a direct-form and the two-input case run in the quick suite, the others are marked slow.
QUICK = (
    "lesson-gradient",
    "robust-projection",
    "wing-rock-direct",
    "aircraft-lateral-direct",
    "lesson-concurrent",
)
NODES, WEIGHTS = (0.0, 0.5, 0.5, 1.0), (1.0, 2.0, 2.0, 1.0)  # the kernel's RK4


def case_design(case: str) -> ma.Design:
    name, changes = CASES[case]
    changes = {**changes, "simulation.t_final": T_FINAL.get(name, 20.0)}
    if name == "aircraft-lateral-direct":
        changes["simulation.t_final"] = 10.0
    scenario = ma.load_scenario(KNOWN_H if name == "lesson-known-h" else name)
    return design_with(scenario, changes)


def relative(a: np.ndarray, b: np.ndarray) -> float:
    scale = float(np.max(np.abs(b)))
    return float(np.max(np.abs(a - b))) / (scale if scale > 0 else 1.0)


@needs_cc
@pytest.mark.parametrize(
    "case", [c if c in QUICK else pytest.param(c, marks=pytest.mark.slow) for c in CASES]
)
def test_replay_equals_the_sampled_simulation(case: str, tmp_path) -> None:
    design = case_design(case)
    code = generate_c(design, sample_period=TS)
    target = codegen_design(design, TS)
    records = sample_records(target)
    u, theta, xm, law = replay(Controller(compile_c(code, tmp_path), code), records)
    assert relative(u, records.u) <= 1e-12
    assert relative(theta, records.theta) <= 1e-12
    assert relative(xm, records.xm) <= 1e-12
    # The case is not idle: the estimate moved and, with a limit, the actuator saturated.
    assert np.max(np.abs(theta - theta[0])) > 1e-3
    limit = CASES[case][1].get("actuator.limit")
    if limit is not None:
        assert np.max(np.abs(records.u)) == pytest.approx(limit)
    if isinstance(design.law, ConcurrentLearning):
        _check_the_law_state(target, law, theta)


def _check_the_law_state(target: ma.Design, law: np.ndarray, theta: np.ndarray) -> None:
    """The C law's own state against stack_history's replay of the law's post_step over the
    library's run. The replay rebuilds the control the law saw from the record (u_cmd plus
    the update's change, rounded differently from the kernel's), so it is an independent
    reference equal to rounding: 1e-12 relative (measured at most 9.4e-16 for S, 6.6e-16 for v,
    6.1e-15 for lambda_min, 4.3e-15 for mu; the events and the stack size equal)."""
    history = stack_history(target, ma.simulate(target))
    stack = history.stack
    assert law[-1, H_COUNT] == stack.phi.shape[0] > 0
    assert law[-1, H_EVENTS] == stack.events > stack.phi.shape[0]  # points were replaced
    assert law[-1, H_LAMBDA] == pytest.approx(stack.lambda_min, rel=1e-12)
    layout = target.law.layout(target.plant.n_states, target.plant.n_parameters)
    q = layout.q
    assert relative(law[-1, layout.s : layout.v].reshape(q, q), stack.S) <= 1e-12
    assert relative(law[-1, layout.v : layout.last], stack.v) <= 1e-12
    if history.mu is not None:  # the direct form: mu at every sample, and it learned 1/Lambda
        assert law.shape[0] == history.mu.shape[0]
        assert relative(law[:, H_MU], history.mu) <= 1e-12
        assert law[-1, H_MU] == pytest.approx(1.0 / 3.0, rel=0.05)
    if target.law.bound is not None:  # the exact projection ball binds
        assert np.max(np.linalg.norm(theta, axis=1)) == pytest.approx(target.law.bound, rel=1e-12)


def _co_simulation(design: ma.Design, controller: Controller) -> np.ndarray:
    """The plant by the kernel's RK4 (its printed model_calls / plant_rhs, the kernel's order
    of operations) at dt with u held, the C controller every Ts; returns x at every step."""
    from mrac_analysis.simulation.inputs import kernel_inputs
    from mrac_analysis.simulation.kernels import kernel_for

    kernel = kernel_for(design)
    inputs = kernel_inputs(design)
    dt, ratio, steps = inputs.dt, inputs.sample_ratio, inputs.n_steps
    n, ni = design.plant.n_states, design.plant.n_inputs
    z = inputs.z0.copy()
    calls = np.zeros(kernel.N_CALLS)
    kd, acc, ztmp = np.zeros_like(z), np.zeros_like(z), np.zeros_like(z)
    u = np.zeros(ni)
    xs = np.empty((steps + 1, n))
    controller.init()
    for k in range(steps + 1):
        t = k * dt
        if k % ratio == 0:
            r = np.atleast_1d(np.asarray(kernel.command(t), dtype=np.float64))
            u = controller.step(z[:n], r)
        xs[k] = z[:n]
        if k == steps:
            break
        for s, (node, weight) in enumerate(zip(NODES, WEIGHTS, strict=True)):
            ztmp[:] = z if s == 0 else z + node * dt * kd
            kernel.model_calls(ztmp, calls)
            kd[:] = 0.0
            kernel.plant_rhs(ztmp, u[0] if ni == 1 else u, inputs.theta, t + node * dt, calls, kd)
            kd[n:] = 0.0
            acc[:] = kd if s == 0 else acc + weight * kd
        z = z + (dt / 6.0) * acc
    return xs


@needs_cc
@pytest.mark.parametrize(
    "case",
    [
        "lesson-gradient",
        "wing-rock-direct",
        "aircraft-lateral-direct",
        pytest.param("lesson-concurrent", marks=pytest.mark.slow),
        pytest.param("wing-rock-direct-concurrent", marks=pytest.mark.slow),
    ],
)
def test_co_simulation_equals_the_library_run(case: str, tmp_path) -> None:
    target = codegen_design(case_design(case), TS)
    code = generate_c(target)
    xs = _co_simulation(target, Controller(compile_c(code, tmp_path), code))
    run = ma.simulate(target)
    assert xs.shape == run.x.shape
    assert relative(xs, run.x) <= 1e-12


@needs_cc
def test_adapt_zero_holds_the_estimates(tmp_path) -> None:
    design = case_design("lesson-gradient")
    code = generate_c(design, sample_period=TS)
    controller = Controller(compile_c(code, tmp_path), code)
    records = sample_records(codegen_design(design, TS))
    kx, kr = np.asarray(design.gains.kx), float(design.gains.kr)
    for k in range(0, 200, 7):
        u = controller.step(records.x[k], records.r[k], adapt=False)
        # thetahat(0) = 0: u = kx^T x + kr r exactly as the kernel sums it (1e-15 relative).
        expected = kr * records.r[k, 0] + kx[0] * records.x[k, 0] + kx[1] * records.x[k, 1]
        assert u[0] == pytest.approx(expected, rel=1e-15, abs=1e-15)
        assert np.all(controller.theta == 0.0)


@needs_cc
@pytest.mark.parametrize(
    "case", ["lesson-gradient", pytest.param("lesson-concurrent", marks=pytest.mark.slow)]
)
def test_single_precision_states_its_measured_error(case: str, tmp_path) -> None:
    design = case_design(case)
    code = generate_c(design, sample_period=TS, single=True)
    stated = re.search(r"max \|u_float - u_double\| / max \|u_double\|\s+= (\S+)", code.header)
    assert stated is not None, code.header
    double = generate_c(design, sample_period=TS)
    records = sample_records(codegen_design(design, TS))
    (tmp_path / "s").mkdir()
    (tmp_path / "d").mkdir()
    u_f = replay(Controller(compile_c(code, tmp_path / "s"), code), records).u
    u_d = replay(Controller(compile_c(double, tmp_path / "d"), double), records).u
    error = relative(u_f, u_d)
    assert f"{error:.3g}" == stated.group(1)
    assert 0 < error < 1e-4  # float's 2^-24 rounding, amplified little by the loop
    assert "float" in code.source and "double" not in code.source


@pytest.mark.parametrize("case", ["robust-projection", "wing-rock-direct-concurrent"])
def test_the_code_is_self_contained(case: str) -> None:
    code = generate_c(case_design(case), sample_period=TS)
    includes = re.findall(r"#include\s+(\S+)", code.source)
    assert includes == ["<math.h>", '"mrac.h"']
    assert re.findall(r"#include\s+(\S+)", code.header) == ["<stddef.h>"]
    assert not re.search(r"\b(malloc|calloc|realloc|free)\s*\(", code.source)
    for line in code.source.splitlines():  # file scope: constants and functions only
        if line.startswith("static ") and "(" not in line:
            assert line.startswith("static const "), line
    assert "mrac_law_post" in code.source  # the exact projection's / the stack's post-step


def test_prefix_names_everything() -> None:
    code = generate_c(case_design("lesson-gradient"), "ctl_a", sample_period=TS)
    assert "void ctl_a_step(ctl_a_state *s, const double *x, const double *r, int adapt, " in (
        code.header
    )
    assert "CTL_A_N_STATES" in code.header
    assert "mrac" not in code.source.replace("mrac_analysis", "").replace("mrac-analysis", "")


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["pc-mrac-siso-mit", "--sample-period", "0.01"], "adaptation.law: codegen cannot"),
        ([], "simulation.method: codegen generates the sampled controller"),
        (["--sample-period", "0.01", "--prefix", "1x"], "--prefix"),
        (["--sample-period", "0.0105"], "simulation.sample_period"),
    ],
)
def test_refusals_are_exit_2_by_name(args, fragment, tmp_path, capsys) -> None:
    code = main(["codegen", *args, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and len(err.splitlines()) == 1 and fragment in err, err
    assert not (tmp_path / "out").exists()


class RenamedConcurrentLearning(ConcurrentLearning):
    """Concurrent learning's equations under another name: a law without a C translation."""

    name = "renamed-concurrent-learning"


@pytest.fixture
def renamed() -> Iterator[None]:
    saved = dict(LAWS)
    try:
        register_law(RenamedConcurrentLearning)
        yield
    finally:
        LAWS.clear()
        LAWS.update(saved)


def test_what_has_no_translation_is_refused_by_name(lesson: ma.Design, renamed) -> None:
    """The MIT rule (its filters) and a law the C does not translate, named, with the laws
    that are generated (concurrent learning among them); the several-input concurrent
    learning never reaches codegen (the design refuses it, tests/test_concurrent_learning.py)."""
    mit = ma.load_scenario("pc-mrac-siso-mit")
    with pytest.raises(ScenarioError, match="MIT rule integrates sensitivity filters"):
        generate_c(mit, sample_period=TS)
    design = design_with(lesson, {"adaptation.law": RenamedConcurrentLearning.name})
    with pytest.raises(ScenarioError, match=r"'renamed-concurrent-learning': it has no C trans"):
        generate_c(design, sample_period=TS)
    with pytest.raises(ScenarioError, match=r"generated laws: .*concurrent-learning"):
        generate_c(design, sample_period=TS)


def test_cli_writes_both_files(tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["codegen", "--sample-period", "0.01"]) == 0
    out = capsys.readouterr().out
    assert (tmp_path / "codegen" / "lesson-18-2" / "mrac.h").is_file()
    assert "mrac.c" in out
    assert main(["codegen", "--sample-period", "0.01", "--out", "c", "--prefix", "p"]) == 0
    assert sorted(path.name for path in (tmp_path / "c").iterdir()) == ["p.c", "p.h"]


def test_a_continuous_sampled_scenario_is_generated_for_the_discrete_model(
    lesson: ma.Design, tmp_path
) -> None:
    sampled = design_with(
        lesson, {"simulation.method": "sampled", "simulation.sample_period": 0.02}
    )
    target = codegen_design(sampled)
    assert target.simulation.reference_model == "discrete"
    assert target.simulation.sample_period == 0.02
    code = generate_c(sampled)
    assert "simulates the continuous reference model" in code.header
    assert "MRAC_TS = 0.02;" in code.source
    paths = write_c(code, tmp_path / "new")
    assert [p.read_text() for p in paths] == [code.header, code.source]
