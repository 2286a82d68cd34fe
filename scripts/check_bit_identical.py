"""Check that every signal is bit-identical to another revision (a refactor's safety net).

Runs every shipped scenario and a set of test scenarios under every registered law and every
kernel structure (RK4 and the sampled estimator, noise, matched and unmatched disturbances, each
actuator mode), plus the studies (gain sweep, excitation, sample period, variants) and a grid
sweep and Monte Carlo batch, in this checkout and in a clean worktree of ``--base`` (default
``origin/main`` if it exists, else ``main``), and compares every array byte for byte::

    python scripts/check_bit_identical.py                 # against main
    python scripts/check_bit_identical.py --base HEAD~3   # against any revision
    python scripts/check_bit_identical.py --quick         # laws x structures on the lesson only
    python scripts/check_bit_identical.py --quick --save-base base.npz   # keep the base's capture
    python scripts/check_bit_identical.py --quick --base-file base.npz   # compare with a kept one

Exit 0 when everything is identical, 1 when anything differs (each difference listed with its
largest absolute deviation), 2 on a usage error. Each side runs in its own interpreter with its
own tree first on ``sys.path`` and its own kernel cache, so neither can see the other's code.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent.parent

# Structures: scenario edits that switch the kernel's compiled-in branches and its inputs.
STRUCTURES: dict[str, dict[str, Any]] = {
    "rk4": {},
    "sampled": {"simulation.method": "sampled", "simulation.sample_period": 0.002},
    "noise": {"uncertainty.noise": {"std": [0.01, 0.01], "seed": 7}},
    "noise+sampled": {
        "uncertainty.noise": {"std": [0.01, 0.01], "seed": 7},
        "simulation.method": "sampled",
        "simulation.sample_period": 0.002,
    },
    "matched": {"uncertainty.matched": "0.3 + 0.2*sin(0.5*t) + 0.05*x1**3"},
    "unmatched": {"uncertainty.unmatched": ["0.01*sin(t)", "0"]},
    "clip": {"actuator": {"limit": 3.0, "mode": "clip"}},
    "freeze": {"actuator": {"limit": 3.0, "mode": "freeze"}},
    "hedge": {"actuator": {"limit": 3.0, "mode": "hedge"}},
    "freeze+sampled": {
        "actuator": {"limit": 3.0, "mode": "freeze"},
        "simulation.method": "sampled",
        "simulation.sample_period": 0.002,
    },
}

# Options that make each law do something on the lesson (the variants study's defaults, or
# bounds that bind); a law registered later without an entry runs with its own defaults.
LAW_OPTIONS: dict[str, dict[str, Any]] = {
    "gradient": {},
    "projection": {"bound": 1.3},
    "mit": {"filter_pole": 2.0},
    "sigma": {"sigma": 0.1},
    "e-mod": {"mu": 0.5},
    "dead-zone": {"dead_zone": 0.05},
    "normalized": {},
}

# Test scenarios beyond the shipped ones: other orders, regressors and known terms.
EXTRA_SCENARIOS: dict[str, dict[str, Any]] = {
    "first-order": {
        "name": "first-order",
        "plant": {
            "states": ["x1"],
            "parameters": {"a": 1.5, "c": -0.7},
            "equations": ["a*x1 + c*sin(x1) + u"],
            "initial_state": [0.5],
        },
        "reference_model": {"A": [[-2.0]], "B": [2.0]},
        "command": {"r": "sin(0.9*t) + 0.5*sin(2.3*t)"},
        "adaptation": {"gamma": [5, 5]},
        "simulation": {"dt": 0.001, "t_final": 10.0},
    },
    "third-order": {
        "name": "third-order",
        "plant": {
            "states": ["x1", "x2", "x3"],
            "parameters": {"a": 0.8, "c": -0.5},
            "equations": ["x2", "x3", "a*x1*cos(x2) + c*tanh(x3) - x1**3 + u"],
            "initial_state": [0.3, 0.0, -0.2],
        },
        "reference_model": {"A": [[0, 1, 0], [0, 0, 1], [-6, -11, -6]], "B": [0, 0, 6]},
        "command": {"r": "0.5*sin(0.8*t)"},
        "adaptation": {"gamma": [4, 4]},
        "simulation": {"dt": 0.001, "t_final": 10.0},
    },
}


def _arrays(prefix: str, obj: Any, out: dict[str, np.ndarray]) -> None:
    """Every ndarray attribute of a result object, and its metrics, under ``prefix``."""
    for name, value in sorted(vars(obj).items()):
        if isinstance(value, np.ndarray):
            out[f"{prefix}/{name}"] = value
    metrics = obj.metrics().to_dict()
    out[f"{prefix}/metrics"] = np.array([metrics[k] for k in sorted(metrics)])
    out[f"{prefix}/V"] = np.asarray(obj.V)


def _text(prefix: str, text: str, out: dict[str, np.ndarray]) -> None:
    out[prefix] = np.frombuffer(text.encode("utf-8"), dtype=np.uint8)


def capture(quick: bool) -> dict[str, np.ndarray]:
    """Run every case in this interpreter (whichever tree is first on ``sys.path``)."""
    import mrac_analysis as ma
    from mrac_analysis.exceptions import ScenarioError
    from mrac_analysis.scenario import design_with

    warnings.simplefilter("ignore")
    out: dict[str, np.ndarray] = {}
    lesson = ma.load_scenario()
    names = sorted(ma.LAWS)
    bases: dict[str, Any] = {"lesson": lesson}
    # The direct form's shipped scenarios, where the tree has them (issue 13 on).
    from mrac_analysis.scenario_source import BUILTIN_SCENARIOS

    # (aircraft-lateral-direct, two inputs, from the several-inputs change of issue 13 on.)
    for name in ("pc-mrac-siso-lyapunov", "wing-rock-direct", "aircraft-lateral-direct"):
        if name in BUILTIN_SCENARIOS:
            bases[name] = design_with(
                ma.load_scenario(name), {"simulation.dt": 0.001, "simulation.t_final": 5.0}
            )
    if not quick:
        bases["robust-variants"] = design_with(
            ma.load_scenario("robust-variants"), {"simulation.t_final": 40.0}
        )
        for name, doc in EXTRA_SCENARIOS.items():
            bases[name] = ma.load_scenario(doc)
    for base_name, base in bases.items():
        n = len(base.document["plant"]["states"])
        for structure, edits in STRUCTURES.items():
            if base_name != "lesson" and structure not in ("rk4", "sampled", "clip"):
                continue
            changes = dict(edits)
            if "uncertainty.noise" in changes:
                changes["uncertainty.noise"] = {"std": [0.01] * n, "seed": 7}
            if "uncertainty.unmatched" in changes:
                changes["uncertainty.unmatched"] = ["0.01*sin(t)"] + ["0"] * (n - 1)
            direct = getattr(base.structure, "is_direct", False)
            for law in names:
                if getattr(ma.LAWS[law], "direct_only", False) and not direct:
                    continue
                several = getattr(base.structure, "n_inputs", 1) > 1
                if getattr(ma.LAWS[law], "filters", False) and (structure != "rk4" or several):
                    continue  # a law with filters runs with RK4 and one input only
                law_changes = {"adaptation.law": law}
                law_changes.update(
                    {f"adaptation.{k}": v for k, v in LAW_OPTIONS.get(law, {}).items()}
                )
                try:
                    design = design_with(base, {**changes, **law_changes})
                except ScenarioError as exc:
                    # A law this plant refuses by design (concurrent learning and a known h):
                    # nothing to compare on either side.
                    print(f"skipped {base_name}/{structure}/{law}: {exc}", file=sys.stderr)
                    continue
                trajectory = ma.simulate(design)
                key = f"{base_name}/{structure}/{law}"
                _arrays(key, trajectory, out)
                _text(f"{key}/csv", str(trajectory.to_csv()), out)
    if quick:
        return out
    from mrac_analysis import experiments
    from mrac_analysis.sweep import sweep

    studies = {
        "gain_sweep": experiments.gain_sweep(lesson, keep_trajectories=False),
        "excitation": experiments.excitation_study(lesson, keep_trajectories=False),
        "sample_period": experiments.sample_period_study(lesson, keep_trajectories=False),
        "variants": experiments.variant_comparison(bases["robust-variants"]),
        "sweep_grid": sweep(lesson, grid={"adaptation.gamma": [[2, 2], [8, 8], [30, 30]]}),
        "sweep_monte_carlo": sweep(
            lesson, vary={"plant.parameters.theta1": "uniform(0.5, 2.0)"}, runs=16, seed=3
        ),
    }
    for name, result in studies.items():
        table = result if hasattr(result, "to_csv") else result.table
        _text(f"study/{name}", str(table.to_csv()), out)
    return out


def _run_side(tree: Path, quick: bool, target: Path, cache: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(tree), "MRAC_ANALYSIS_CACHE": str(cache)}
    env["MPLBACKEND"] = "Agg"
    command = [sys.executable, str(Path(__file__).resolve()), "--capture", str(target)]
    if quick:
        command.append("--quick")
    subprocess.run(command, env=env, check=True, cwd=tree)


def compare(old: dict[str, np.ndarray], new: dict[str, np.ndarray]) -> list[str]:
    # Signals only the new tree has (a new scenario or law) are additions, listed by main().
    problems = [f"missing in the new tree: {k}" for k in sorted(set(old) - set(new))]
    for key in sorted(set(old) & set(new)):
        a, b = old[key], new[key]
        if a.shape != b.shape or a.dtype != b.dtype:
            problems.append(f"{key}: {a.dtype}{a.shape} -> {b.dtype}{b.shape}")
        elif a.tobytes() != b.tobytes():
            detail = ""
            if a.dtype.kind == "f":
                detail = f" (max |diff| {np.nanmax(np.abs(a - b)):.3g})"
            problems.append(f"{key}: differs{detail}")
    return problems


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default=None, help="revision to compare with (default main)")
    parser.add_argument("--quick", action="store_true", help="the lesson's laws x structures only")
    parser.add_argument(
        "--save-base", type=Path, help="also keep the base's capture in this .npz file"
    )
    parser.add_argument(
        "--base-file",
        type=Path,
        help="compare with a capture kept by --save-base instead of running the base again",
    )
    parser.add_argument("--capture", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.capture is not None:
        np.savez(args.capture, **capture(args.quick))
        return 0
    if args.base_file is not None:
        if not args.base_file.is_file():
            print(f"--base-file {args.base_file}: no such file", file=sys.stderr)
            return 2
        with tempfile.TemporaryDirectory(prefix="bit-identical-") as tmp:
            _run_side(HERE, args.quick, Path(tmp) / "new.npz", Path(tmp) / "cache-new")
            with np.load(args.base_file) as o, np.load(Path(tmp) / "new.npz") as n:
                return _report(
                    str(args.base_file), {k: o[k] for k in o.files}, {k: n[k] for k in n.files}
                )
    base = args.base
    if base is None:
        known = subprocess.run(
            ["git", "rev-parse", "--verify", "-q", "origin/main"], cwd=HERE, capture_output=True
        )
        base = "origin/main" if known.returncode == 0 else "main"
    with tempfile.TemporaryDirectory(prefix="bit-identical-") as tmp:
        work = Path(tmp)
        old_tree = work / "base"
        try:
            subprocess.run(
                ["git", "worktree", "add", "-q", "--detach", str(old_tree), base],
                cwd=HERE,
                check=True,
            )
        except subprocess.CalledProcessError:
            print(f"--base {base}: not a revision of this repository", file=sys.stderr)
            return 2
        try:
            _run_side(old_tree, args.quick, work / "old.npz", work / "cache-old")
            _run_side(HERE, args.quick, work / "new.npz", work / "cache-new")
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(old_tree)], cwd=HERE)
        if args.save_base is not None:
            args.save_base.write_bytes((work / "old.npz").read_bytes())
        with np.load(work / "old.npz") as o, np.load(work / "new.npz") as n:
            old = {k: o[k] for k in o.files}
            new = {k: n[k] for k in n.files}
    return _report(base, old, new)


def _report(base: str, old: dict[str, np.ndarray], new: dict[str, np.ndarray]) -> int:
    problems = compare(old, new)
    added = sorted(set(new) - set(old))
    summary = {"base": base, "arrays": len(old), "differences": len(problems)}
    summary["new_arrays"] = len(added)
    print(json.dumps(summary))
    for key in added:
        print(f"new in the new tree (not compared): {key}")
    for line in problems:
        print(line)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
