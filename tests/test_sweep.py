"""Sweeps and Monte Carlo (issue 6): parsing, bad input, reproducibility, executors, CLI."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mrac_analysis.cli import main
from mrac_analysis.exceptions import ScenarioError
from mrac_analysis.experiments import METRIC_COLUMNS, run_row
from mrac_analysis.scenario import design_with
from mrac_analysis.sweep import (
    Normal,
    Uniform,
    parse_distribution,
    parse_grid,
    parse_value,
    parse_vary,
    sweep,
)

# A short horizon keeps each run at a few milliseconds; the kernel is the lesson's.
SHORT = {"simulation.t_final": 2.0}


@pytest.fixture(scope="module")
def short(lesson):
    return design_with(lesson, SHORT)


# --- parsing ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("adaptation.gamma=1,8,32", ("adaptation.gamma", [1, 8, 32])),
        ("adaptation.gamma=0.5, 2e1", ("adaptation.gamma", [0.5, 20.0])),
        ("plant.initial_state=[0.8,-0.3],[1,0]", ("plant.initial_state", [[0.8, -0.3], [1, 0]])),
        ("adaptation.gamma=[[4,1],[1,3]]", ("adaptation.gamma", [[[4, 1], [1, 3]]])),
        ("adaptation.law=gradient,sigma", ("adaptation.law", ["gradient", "sigma"])),
        ("command.r=0,'sin(t), 2'", ("command.r", [0, "sin(t), 2"])),
        ('command.r="0.5*sin(2*t)",0', ("command.r", ["0.5*sin(2*t)", 0])),
        ("adaptation.smooth=true,false", ("adaptation.smooth", [True, False])),
        ("plant.initial_state[1]=-1,1", ("plant.initial_state[1]", [-1, 1])),
    ],
)
def test_parse_grid(text, expected):
    assert parse_grid(text) == expected


def test_parse_value_never_evaluates():
    assert parse_value("__import__('os').system('true')") == "__import__('os').system('true')"
    assert parse_value("1+1") == "1+1"


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("plant.parameters.theta1=uniform(1,1.4)", Uniform(1.0, 1.4)),
        ("plant.parameters.theta1 = normal( 1.2 , 0.2 )", Normal(1.2, 0.2)),
        ("adaptation.gamma=uniform(-1e1,+2.5E1)", Uniform(-10.0, 25.0)),
    ],
)
def test_parse_vary(text, expected):
    assert parse_vary(text) == (text.partition("=")[0].strip(), expected)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("adaptation.gamma", "expected KEY=VALUES"),
        ("adaptation.gamma=", "expected KEY=VALUES"),
        ("=1,2", "not a dotted scenario key"),
        ("adaptation..gamma=1", "not a dotted scenario key"),
        ("adaptation.gamma=1,,2", "empty value"),
        ("adaptation.gamma=[1,2", "unclosed bracket"),
        ("adaptation.gamma=1],2", "unbalanced"),
    ],
)
def test_malformed_grid(text, message):
    with pytest.raises(ScenarioError, match=message):
        parse_grid(text)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("k.x=gauss(0,1)", "not a distribution; use uniform"),
        ("k.x=uniform(1)", "takes 2 numbers"),
        ("k.x=uniform(1,2,3)", "takes 2 numbers"),
        ("k.x=uniform(2,1)", "low < high"),
        ("k.x=uniform(a,b)", "'a' is not a number"),
        ("k.x=normal(0,-1)", "standard deviation > 0"),
        ("k.x=normal(0,0)", "standard deviation > 0"),
        ("k.x=normal(0,1", "not a distribution"),
        ("k.x=uniform(0,inf)", "'inf' is not a number"),
    ],
)
def test_malformed_distribution(text, message):
    with pytest.raises(ScenarioError, match=message):
        parse_vary(text)


def test_distribution_text_is_accepted_by_sweep(short):
    table = sweep(short, vary={"plant.parameters.theta1": "uniform(1, 1.4)"}, runs=3, jobs=1)
    assert all(1 <= v < 1.4 for v in table.column("plant.parameters.theta1"))
    assert parse_distribution("normal(0, 1)") == Normal(0.0, 1.0)


# --- bad input -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"grid": {"adaptation.gama": [1, 2]}}, "did you mean 'gamma'"),
        ({"grid": {"plant.parameters.theta3": [1]}}, "did you mean 'theta"),
        ({"grid": {"plnt.initial_state": [[0, 0]]}}, "did you mean 'plant'"),
        ({"vary": {"adaptation.sigma": "uniform(0,1)"}}, "not an option of law 'gradient'"),
        ({"grid": {"plant.initial_state[5]": [1.0]}}, "has 2 entries"),
        ({"grid": {"adaptation.law[0]": [1.0]}}, "not a list"),
        ({}, "nothing to vary"),
        ({"grid": {"adaptation.gamma": [1]}, "runs": 3}, "^runs: .* without vary every run"),
        ({"grid": {"adaptation.gamma": []}}, "non-empty list"),
        ({"vary": {"adaptation.gamma": "uniform(1,2)"}, "runs": 0}, "^runs: expected a whole"),
        ({"vary": {"adaptation.gamma": "uniform(1,2)"}, "seed": -1}, "^seed: expected a whole"),
        ({"grid": {"adaptation.gamma": [1]}, "scheduler": "localhost"}, "^scheduler: 'localhost'"),
        ({"grid": {"adaptation.gamma": [1]}, "jobs": 0}, "^jobs: expected a whole"),
        ({"grid": {"adaptation.gamma": [1]}, "chunk_size": 0}, "^chunk_size: expected a whole"),
        ({"grid": {"adaptation.gamma": [1]}, "timeout": 0}, "^timeout: expected a finite"),
        (
            {"grid": {"adaptation.gamma": [1]}, "vary": {"adaptation.gamma": "uniform(1,2)"}},
            "varied twice",
        ),
    ],
)
def test_bad_sweep_input(short, kwargs, message):
    with pytest.raises(ScenarioError, match=message) as info:
        sweep(short, **kwargs)
    # The Python API names its own arguments, never a command-line flag.
    assert "--" not in str(info.value)


def test_nothing_to_vary_names_the_python_arguments(short):
    with pytest.raises(ScenarioError) as info:
        sweep(short)
    assert str(info.value) == (
        "sweep: nothing to vary; give grid={KEY: [V1, V2, ...]} or vary={KEY: 'uniform(a,b)'}"
    )


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["sweep"], "sweep: nothing to vary; give --grid KEY=V1,V2,... or --vary KEY=..."),
        (
            ["sweep", "--grid", "adaptation.gamma=1,2", "--runs", "3"],
            "--runs: repeats random draws; without --vary every run is the same",
        ),
        (
            ["sweep", "--grid", "adaptation.gamma=1", "--scheduler", "localhost"],
            "--scheduler: 'localhost' is not a scheduler address such as tcp://host:8786",
        ),
        (
            ["sweep", "--grid", "adaptation.gamma=1", "--vary", "adaptation.gamma=uniform(1,2)"],
            "adaptation.gamma: varied twice (give each key once, in --grid or --vary)",
        ),
    ],
)
def test_cli_sweep_errors_name_the_flags(argv, message, capsys):
    assert main(argv) == 2
    assert capsys.readouterr().err == f"mrac-analysis: error: {message}\n"


def test_invalid_draw_names_the_run_and_key(short):
    with pytest.raises(ScenarioError) as info:
        sweep(short, vary={"adaptation.gamma": "normal(1, 3)"}, runs=50, seed=0, jobs=1)
    text = str(info.value)
    assert text.startswith("run ")
    run = int(text.split()[1])
    draws = np.random.default_rng(0).normal(1, 3, 50)
    assert draws[run] <= 0 and np.all(draws[:run] > 0)
    assert "adaptation.gamma" in text and "positive definite" in text


def test_invalid_grid_value_on_the_slow_path(short):
    with pytest.raises(ScenarioError, match=r"run 1 \(command.r = 'sin\(q\)'\): command.r"):
        sweep(short, grid={"command.r": ["0", "sin(q)"]}, jobs=1)


# --- results ---------------------------------------------------------------------------------


def test_table_columns_and_rows_match_single_runs(short):
    grid = {"adaptation.gamma": [2.0, 8.0], "plant.initial_state[0]": [0.8, -0.5]}
    table = sweep(short, grid=grid, jobs=2)
    assert table.columns == (*grid, *METRIC_COLUMNS, "status")
    assert [(r["adaptation.gamma"], r["plant.initial_state[0]"]) for r in table] == [
        (2.0, 0.8),
        (2.0, -0.5),
        (8.0, 0.8),
        (8.0, -0.5),
    ]
    for row in table:
        changes = {
            "adaptation.gamma": row["adaptation.gamma"],
            "plant.initial_state": [row["plant.initial_state[0]"], -0.3],
        }
        single = run_row(design_with(short, changes))
        assert {c: row[c] for c in (*METRIC_COLUMNS, "status")} == {
            c: single[c] for c in (*METRIC_COLUMNS, "status")
        }


def test_slow_path_keys_are_rebuilt_per_value(short):
    table = sweep(
        short,
        grid={"command.r": ["0", "sin(t)"], "adaptation.law": ["e-mod"]},
        vary={"adaptation.mu": "uniform(0, 1)"},
        runs=3,
        jobs=1,
    )
    assert len(table) == 6
    assert all(row["status"] == "ok" for row in table)
    for row in table:
        changes = {k: row[k] for k in ("command.r", "adaptation.law", "adaptation.mu")}
        single = run_row(design_with(short, changes))
        assert row["final_tracking_error"] == single["final_tracking_error"]
        assert row["peak_control"] == single["peak_control"]


def test_law_options_need_their_law(short):
    with pytest.raises(ScenarioError, match=r"run 0 .*not an option of law 'gradient'"):
        sweep(short, grid={"adaptation.law": ["gradient", "e-mod"], "adaptation.mu": [0.5]})


def test_random_draws_are_reproducible(short):
    vary = {
        "plant.parameters.theta1": "normal(1.2, 0.3)",
        "plant.parameters.theta2": "uniform(-1,0)",
    }
    a = sweep(short, vary=vary, runs=6, seed=11, jobs=2, chunk_size=4)
    b = sweep(short, vary=vary, runs=6, seed=11, jobs=1, chunk_size=1)
    c = sweep(short, vary=vary, runs=6, seed=12, jobs=2)
    assert a.to_csv() == b.to_csv()
    assert a.to_csv() != c.to_csv()
    rng = np.random.default_rng(11)
    np.testing.assert_array_equal(a.column("plant.parameters.theta1"), rng.normal(1.2, 0.3, 6))
    np.testing.assert_array_equal(a.column("plant.parameters.theta2"), rng.uniform(-1, 0, 6))


def test_nonfinite_runs_are_rows(short):
    design = design_with(short, {"simulation.dt": 0.01})
    table = sweep(design, grid={"adaptation.gamma": [8.0, 1e9, 20.0]}, jobs=2)
    statuses = table.column("status")
    assert statuses[0] == statuses[2] == "ok"
    assert statuses[1].startswith("non-finite at t=")
    assert all(math.isnan(v) for v in (table.rows[1][c] for c in METRIC_COLUMNS))
    assert not math.isnan(table.rows[2]["final_tracking_error"])


def test_csv_output_is_atomic(short, tmp_path, monkeypatch):
    out = tmp_path / "runs.csv"
    table = sweep(short, grid={"adaptation.gamma": [2.0, 4.0]}, jobs=1, out=out)
    assert out.read_text() == table.to_csv()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs.csv"]

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("mrac_analysis.sweep.runner.execute_local", interrupted)
    with pytest.raises(KeyboardInterrupt):
        sweep(short, grid={"adaptation.gamma": [3.0]}, jobs=1, out=tmp_path / "new.csv")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs.csv"]
    with pytest.raises(ScenarioError, match="does not exist"):
        sweep(short, grid={"adaptation.gamma": [3.0]}, out=tmp_path / "no" / "x.csv")


def test_progress_reports_every_run(short):
    calls = []
    sweep(
        short,
        vary={"adaptation.gamma": "uniform(1, 10)"},
        runs=10,
        jobs=1,
        chunk_size=3,
        progress=lambda done, total: calls.append((done, total)),
    )
    assert calls == [(0, 10), (3, 10), (6, 10), (9, 10), (10, 10)]


# --- command line ----------------------------------------------------------------------------


def test_cli_sweep_writes_csv_and_exits_0(tmp_path, capsys):
    out = tmp_path / "runs.csv"
    code = main(
        [
            "sweep",
            "--vary",
            "plant.parameters.theta1=normal(1.2,0.2)",
            "--grid",
            "simulation.t_final=1.0",
            "--runs",
            "4",
            "--seed",
            "7",
            "--quiet",
            "--out",
            str(out),
        ]
    )
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "4 runs, 4 ok, 0 non-finite" in captured.out
    lines = out.read_text().splitlines()
    assert lines[0].split(",")[:2] == ["simulation.t_final", "plant.parameters.theta1"]
    assert len(lines) == 5


def test_cli_sweep_nonfinite_runs_are_rows_and_exit_1(capsys):
    code = main(
        [
            "sweep",
            "--grid",
            "adaptation.gamma=8,1e9",
            "--grid",
            "simulation.dt=0.01",
            "--grid",
            "simulation.t_final=2.0",
            "--quiet",
        ]
    )
    captured = capsys.readouterr()
    assert code == 1, captured.err
    assert "non-finite at t=" in captured.out
    assert "2 runs, 1 ok, 1 non-finite" in captured.err


@pytest.mark.parametrize(
    "argv",
    [
        ["sweep", "--grid", "adaptation.gama=1,2"],
        ["sweep", "--vary", "adaptation.gamma=gauss(1,2)"],
        ["sweep", "--vary", "adaptation.gamma=normal(1,3)", "--runs", "30"],
        [
            "sweep",
            "--grid",
            "adaptation.gamma=1",
            "--scheduler",
            "tcp://127.0.0.1:9",
            "--timeout",
            "1",
        ],
        ["sweep", "--grid", "adaptation.gamma=1", "--out", "/nonexistent-dir/x.csv"],
        ["sweep", "no-such-scenario.toml", "--grid", "adaptation.gamma=1"],
    ],
)
def test_cli_sweep_bad_input_exits_2(argv, capsys):
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("mrac-analysis: error:")
    assert "Traceback" not in err


def test_help_lists_sweep(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    assert "sweep" in capsys.readouterr().out


def test_sweep_is_in_the_public_commands():
    from mrac_analysis.cli import COMMANDS

    assert "sweep" in COMMANDS
