"""The command line: outputs, exit codes (0 ok, 1 failed, 2 bad input), readable errors."""

from __future__ import annotations

import inspect
import json
import subprocess
import sys

import numpy as np
import pytest
import sympy

import mrac_analysis as ma
from mrac_analysis.cli import main


def run_cli(*args, capsys):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_simulate_prints_like_the_seed(tmp_path, capsys, reference_csv):
    out_csv = tmp_path / "run.csv"
    code, out, _ = run_cli("simulate", "--out", str(out_csv), capsys=capsys)
    assert code == 0
    assert "Final tracking-error norm: 9.163768e-03" in out
    assert "Final parameter estimates: [1.018797, -0.281992]" in out
    code, out, _ = run_cli("compare", str(out_csv), str(reference_csv), capsys=capsys)
    assert code == 0
    assert "within atol = 1e-09" in out


def test_compare_fails_over_tolerance(tmp_path, capsys, reference_csv):
    lines = reference_csv.read_text().splitlines()
    fields = lines[5].split(",")
    fields[1] = str(float(fields[1]) + 1e-6)
    lines[5] = ",".join(fields)
    other = tmp_path / "other.csv"
    other.write_text("\n".join(lines) + "\n")
    code, out, _ = run_cli("compare", str(other), str(reference_csv), capsys=capsys)
    assert code == 1
    assert "x1" in out and "over tolerance" in out


def test_certify_json_keys(capsys):
    code, out, _ = run_cli("certify", "--json", capsys=capsys)
    assert code == 0
    doc = json.loads(out)
    assert doc["structure"]["parameters"] == ["theta1", "theta2"]
    assert doc["structure"]["regressor"] == ["sin(x1)", "x1*x2"]
    assert doc["structure"]["A"] == [[0.0, 1.0], [0.0, 0.0]]
    assert doc["structure"]["b"] == [0.0, 1.0]
    assert doc["gains"] == {"kx": [-4.0, -3.0], "kr": 4.0}
    assert doc["lyapunov"]["P_exact"] == [["29/24", "1/8"], ["1/8", "5/24"]]
    assert doc["lyapunov"]["verified"] is True
    assert doc["lyapunov"]["residual"] < 1e-14
    for key in ("status", "solver", "verified", "P", "decay_rate"):
        assert key in doc["lmi"]
    assert doc["lmi"]["verified"] is True
    for key in ("window", "alpha", "persistently_exciting", "weakest_direction"):
        assert key in doc["pe"]
    for key in ("max_increase", "dissipation_gap"):
        assert key in doc["lyapunov_decrease"]


def test_require_pe_fails_for_problem_5(tmp_path, capsys):
    from mrac_analysis.scenario import scenario_text

    text, _ = scenario_text()
    path = tmp_path / "zero.toml"
    path.write_text(text.replace('r = "0.8*sin(0.7*t) + 0.35*sin(1.9*t)"', 'r = "0"'))
    code, out, _ = run_cli("certify", str(path), "--require-pe", capsys=capsys)
    assert code == 1
    assert "persistent excitation: no" in out
    code, _, _ = run_cli("certify", str(path), capsys=capsys)
    assert code == 0


@pytest.mark.parametrize(
    "args, message",
    [
        (["simulate", "missing.toml"], "missing.toml: no such scenario file"),
        (["simulate", "--out", "/nonexistent-dir/x.csv"], "does not exist"),
        (["compare", "a.csv", "b.csv"], "a.csv: no such file"),
        (["certify", "--solver", "NOT_A_SOLVER"], "NOT_A_SOLVER"),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, args, message):
    code, _, err = run_cli(*args, capsys=capsys)
    assert code == 2
    assert message in err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) <= 2


def test_bad_scenario_value_exits_2(tmp_path, capsys):
    from mrac_analysis.scenario import scenario_text

    text, _ = scenario_text()
    path = tmp_path / "bad.toml"
    path.write_text(text.replace("dt = 0.001", "dt = -0.001"))
    code, _, err = run_cli("simulate", str(path), capsys=capsys)
    assert code == 2
    assert "bad.toml: simulation.dt: must be > 0" in err


def test_usage_errors_exit_2(capsys):
    with pytest.raises(SystemExit) as info:
        main(["simulate", "--no-such-flag"])
    assert info.value.code == 2
    assert main([]) == 2


def test_debug_shows_traceback(capsys):
    code, _, err = run_cli("--debug", "simulate", "missing.toml", capsys=capsys)
    assert code == 2
    assert "Traceback" in err


def test_help_and_import_stay_light():
    """`--help` and `import mrac_analysis` must not load control, cvxpy, matplotlib or numba."""
    code = (
        "import sys, mrac_analysis, mrac_analysis.cli as c\n"
        "p = c.build_parser(); p.format_help()\n"
        "heavy = [m for m in ('control', 'cvxpy', 'matplotlib', 'numba', 'sympy') "
        "if m in sys.modules]\n"
        "print(heavy)"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    assert result.stdout.strip() == "[]"


def test_python_m_entry_point():
    result = subprocess.run(
        [sys.executable, "-m", "mrac_analysis", "--version"], capture_output=True, text=True
    )
    assert result.returncode == 0
    assert ma.__version__ in result.stdout


def _public_callables():
    for name in ma.__all__:
        obj = getattr(ma, name)
        if inspect.isfunction(obj):
            yield name, obj


def _valid_arguments(name):
    """Valid required arguments of each public function (a new one must be added here)."""
    lesson = ma.load_scenario()
    x1, x2, u, theta1 = sympy.symbols("x1 x2 u theta1")
    t = np.linspace(0.0, 1.0, 11)
    arguments = {
        "analyse_structure": (([x1, x2], u, {theta1: 1.2}, [x2, theta1 * sympy.sin(x1) + u]), {}),
        "certify": ((lesson,), {}),
        "compare_csv": (("a.csv", "b.csv"), {}),
        "decrease_certificate": ((t, np.zeros(11), np.zeros((11, 2)), np.eye(2)), {}),
        "excitation_certificate": ((t, np.ones((11, 2))), {}),
        "ideal_gains": ((lesson.plant.A, lesson.plant.b, lesson.reference), {}),
        "lmi_certificate": ((lesson.reference.Am,), {}),
        "load_scenario": ((), {}),
        "lyapunov_certificate": ((lesson,), {}),
        "make_design": (
            (),
            {
                "states": ["x1", "x2"],
                "equations": ["x2", "theta1*sin(x1) + u"],
                "parameters": {"theta1": 1.2},
                "reference_model": ([[0, 1], [-4, -3]], [0, 4]),
                "command": "sin(t)",
                "gamma": [8],
                "dt": 1e-3,
                "t_final": 1.0,
            },
        ),
        "simulate": ((lesson,), {}),
    }
    return arguments[name]


@pytest.mark.parametrize("name, function", list(_public_callables()))
def test_public_functions_reject_unknown_keywords(name, function):
    """No public function swallows **kwargs: valid required arguments plus one misspelt keyword
    is a TypeError naming that keyword (the arguments alone bind, so it cannot come from a
    missing one; the call fails before the function body runs)."""
    kinds = [p.kind for p in inspect.signature(function).parameters.values()]
    assert inspect.Parameter.VAR_KEYWORD not in kinds, name
    args, kwargs = _valid_arguments(name)
    inspect.signature(function).bind(*args, **kwargs)
    with pytest.raises(TypeError, match="unexpected keyword argument 'not_a_parameter'"):
        function(*args, **kwargs, not_a_parameter=1)
