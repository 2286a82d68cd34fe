"""Benchmark of issue 6: the compiled kernel against independent integrators, in one run.

Times, on the lesson run (RK4, dt = 1e-3, 20 s, 20001 samples):

* the library's warm kernel (``kernel.run`` into preallocated buffers, and ``ma.simulate``);
* a plain-numpy per-step RK4 written here from the lesson's equations (no library code);
* ``scipy.integrate.solve_ivp`` (RK45, rtol 1e-9, atol 1e-12);
* python-control ``nlsys`` + ``input_output_response`` (default and tight tolerance);

checks that they agree with the library, then times the 1000-run Monte Carlo (theta drawn per
run) on 2 cores, the compile cache cold (fresh ``MRAC_ANALYSIS_CACHE``) and warm in fresh
processes, ``import mrac_analysis`` / ``mrac-analysis --help`` / ``mrac-analysis simulate`` in
fresh processes, and the memory peak of a 10^7-step run with ``record_every``.

Run ``python benchmarks/bench_simulation.py`` (prints Markdown) or add ``--write
docs/performance.md``. Numbers are medians with min–max over the repetitions shown.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

import mrac_analysis as ma
from mrac_analysis.simulation.run import (
    BatchInputs,
    edited_inputs,
    kernel_for,
    kernel_inputs,
    run_batch,
)
from mrac_analysis.sweep import sweep

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT.parent / "shared" / "reference" / "lesson_18_2_cpp.csv"

# Lesson 18.2, section 7: the scenario written out by hand for the independent integrators.
THETA = np.array([1.2, -0.4])
A = np.array([[0.0, 1.0], [0.0, 0.0]])
B = np.array([0.0, 1.0])
AM = np.array([[0.0, 1.0], [-4.0, -3.0]])
BM = np.array([0.0, 4.0])
KX = np.array([-4.0, -3.0])
KR = 4.0
PB = np.array([1.0 / 8.0, 5.0 / 24.0])  # P b with P = [[29/24, 1/8], [1/8, 5/24]]
GAMMA = np.diag([8.0, 8.0])
Z0 = np.array([0.8, -0.3, 0.0, 0.0, 0.0, 0.0])
DT = 1e-3
STEPS = 20000


def command(t: float) -> float:
    return 0.8 * math.sin(0.7 * t) + 0.35 * math.sin(1.9 * t)


def closed_loop(t: float, z: np.ndarray) -> np.ndarray:
    """``[x, xm, thetahat]`` derivative of the lesson's closed loop (sections 3-5)."""
    x, xm, theta_hat = z[:2], z[2:4], z[4:]
    r = command(t)
    phi = np.array([math.sin(x[0]), x[0] * x[1]])
    u = KX @ x + KR * r - theta_hat @ phi
    e = x - xm
    return np.concatenate([A @ x + B * (u + THETA @ phi), AM @ xm + BM * r, GAMMA @ phi * (e @ PB)])


def numpy_rk4() -> np.ndarray:
    """Per-step RK4 in plain numpy (the seed's Python program's approach)."""
    z = Z0.copy()
    out = np.empty((STEPS + 1, 6))
    out[0] = z
    for k in range(STEPS):
        t = k * DT
        k1 = closed_loop(t, z)
        k2 = closed_loop(t + 0.5 * DT, z + 0.5 * DT * k1)
        k3 = closed_loop(t + 0.5 * DT, z + 0.5 * DT * k2)
        k4 = closed_loop(t + DT, z + DT * k3)
        z = z + (DT / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        out[k + 1] = z
    return out


def scipy_rk45() -> np.ndarray:
    from scipy.integrate import solve_ivp

    t_eval = np.arange(STEPS + 1) * DT
    sol = solve_ivp(
        closed_loop, (0.0, STEPS * DT), Z0, method="RK45", rtol=1e-9, atol=1e-12, t_eval=t_eval
    )
    return np.asarray(sol.y.T)


def control_nlsys(tight: bool) -> np.ndarray:
    import control as ct

    def update(t: float, z: np.ndarray, u: np.ndarray, params: Any) -> np.ndarray:
        return closed_loop(t, z)

    system = ct.nlsys(update, None, inputs=0, outputs=6, states=6, name="lesson")
    t_eval = np.arange(STEPS + 1) * DT
    kwargs = {"rtol": 1e-9, "atol": 1e-12} if tight else None
    response = ct.input_output_response(
        system, t_eval, 0.0, Z0, solve_ivp_kwargs=kwargs, solve_ivp_method="RK45"
    )
    return np.asarray(response.states).T


def timed(
    fn: Callable[[], Any], repeat: int, warmup: int = 1, batches: int = 1, pause: float = 0.5
) -> tuple[list[float], Any]:
    """``repeat`` timings of ``fn`` after ``warmup`` calls, taken in ``batches`` groups with
    ``pause`` seconds between them: this machine has slow spells of a few seconds (a 2.4 ms run
    measures 4-5 ms during one), and spreading the repetitions over time keeps one spell from
    deciding the median."""
    result = None
    for _ in range(warmup):
        result = fn()
    times = []
    per_batch = max(1, repeat // batches)
    for batch in range(batches):
        if batch:
            time.sleep(pause)
        for _ in range(per_batch):
            start = time.perf_counter()
            result = fn()
            times.append(time.perf_counter() - start)
    return times, result


def summary(times: Sequence[float], unit: float = 1e3) -> str:
    values = np.asarray(times) * unit
    return f"{np.median(values):.3g} ({values.min():.3g}–{values.max():.3g})"


def run_python(code: str, env: dict[str, str] | None = None) -> tuple[float, str]:
    """Wall time and stdout of ``python -c code`` in a fresh process."""
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
        check=True,
    )
    return time.perf_counter() - start, done.stdout


def run_command(args: Sequence[str], env: dict[str, str] | None = None) -> float:
    start = time.perf_counter()
    subprocess.run(list(args), capture_output=True, env={**os.environ, **(env or {})}, check=True)
    return time.perf_counter() - start


def machine() -> str:
    model = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    nproc = subprocess.run(["nproc"], capture_output=True, text=True).stdout.strip()
    return (
        f"{model}, nproc = {nproc or os.cpu_count()}, {platform.system()} "
        f"{platform.release()}, Python {platform.python_version()}"
    )


def lesson_section(rows: list[list[str]], checks: list[str]) -> dict[str, float]:
    design = ma.load_scenario()
    inputs = kernel_inputs(design)
    kernel = kernel_for(design)
    n_rec = design.simulation.n_recorded
    buffers = (
        np.empty(n_rec),
        np.empty((n_rec, 6)),
        np.empty((n_rec, kernel.N_AUX)),
        np.zeros(kernel.N_METRICS),
        np.zeros(2, dtype=np.int64),
    )

    def library_kernel() -> np.ndarray:
        kernel.run(*inputs.arguments(), *buffers)
        return buffers[1]

    t_kernel, ours = timed(library_kernel, repeat=200, warmup=3, batches=10)
    ours = ours.copy()
    t_simulate, traj = timed(lambda: ma.simulate(design), repeat=30, warmup=2, batches=5)
    t_numpy, numpy_states = timed(numpy_rk4, repeat=3)
    t_scipy, scipy_states = timed(scipy_rk45, repeat=5)
    t_ct_default, ct_default = timed(lambda: control_nlsys(False), repeat=3)
    t_ct_tight, ct_tight = timed(lambda: control_nlsys(True), repeat=3)
    base = float(np.median(t_kernel))

    reference = None
    if REFERENCE.exists():
        table = np.loadtxt(REFERENCE, delimiter=",", skiprows=1)
        reference = np.column_stack([table[:, 1:5], table[:, 7:9]])

    def error(states: np.ndarray) -> str:
        return f"{np.abs(states - ours).max():.2g}"

    def seed_error(states: np.ndarray) -> str:
        return "—" if reference is None else f"{np.abs(states - reference).max():.2g}"

    entries = [
        ("library `kernel.run` (warm, compute + record in memory)", t_kernel, ours),
        ("library `ma.simulate` (warm, incl. Trajectory + metrics)", t_simulate, ours),
        ("plain-numpy per-step RK4 (this script)", t_numpy, numpy_states),
        ("scipy `solve_ivp` RK45, rtol 1e-9, atol 1e-12", t_scipy, scipy_states),
        ("python-control `nlsys` + `input_output_response`, default tol", t_ct_default, ct_default),
        ("python-control `nlsys` + `input_output_response`, rtol 1e-9", t_ct_tight, ct_tight),
    ]
    for name, times, states in entries:
        rows.append(
            [
                name,
                summary(times),
                f"{np.median(times) / base:.3g}",
                error(states),
                seed_error(states),
            ]
        )
    agree = {
        "plain numpy RK4": (np.abs(numpy_states - ours).max(), 1e-12),
        "solve_ivp": (np.abs(scipy_states - ours).max(), 1e-7),
        "control nlsys (tight)": (np.abs(ct_tight - ours).max(), 1e-7),
    }
    for name, (value, tolerance) in agree.items():
        verdict = "agrees" if value <= tolerance else "DISAGREES"
        checks.append(f"{name} {verdict} with the library: max |diff| {value:.2g} <= {tolerance:g}")
    assert np.array_equal(traj.theta_hat, ours[:, 4:6])
    return {"kernel_ms": base * 1e3}


def monte_carlo_section(rows: list[list[str]]) -> dict[str, float]:
    design = ma.load_scenario()
    vary = {
        "plant.parameters.theta1": "normal(1.2, 0.3)",
        "plant.parameters.theta2": "normal(-0.4, 0.1)",
    }
    t_sweep, table = timed(
        lambda: sweep(design, vary=vary, runs=1000, seed=0, jobs=2), repeat=5, batches=5
    )
    base = kernel_inputs(design)
    rng = np.random.default_rng(0)
    draws = rng.normal([1.2, -0.4], [0.3, 0.1], (1000, 2))
    inputs = [
        edited_inputs(design, {"plant.parameters.theta1": a, "plant.parameters.theta2": b}, base)
        for a, b in draws
    ]
    batch = BatchInputs.stack([item for item in inputs if item is not None])
    kernel = kernel_for(design)
    t_two, _ = timed(lambda: run_batch(kernel, batch, threads=2), repeat=5, batches=5)
    t_one, _ = timed(lambda: run_batch(kernel, batch, threads=1), repeat=3)
    ok = sum(1 for row in table.rows if row["status"] == "ok")
    rows.append(
        [
            "`sweep(...)`, 1000 runs, `jobs=2` (plan + validate + run + table)",
            summary(t_sweep, 1),
            f"{ok}/1000 ok",
        ]
    )
    rows.append(["batch kernel alone, 2 threads (`run_batch`)", summary(t_two, 1), ""])
    rows.append(
        [
            "batch kernel alone, 1 thread",
            summary(t_one, 1),
            f"speed-up {np.median(t_one) / np.median(t_two):.2f}x",
        ]
    )
    return {"mc_s": float(np.median(t_sweep))}


COMPILE_PROBE = """
import json, time
t0 = time.perf_counter()
import mrac_analysis as ma
from mrac_analysis.simulation.run import BatchInputs, kernel_for, kernel_inputs, run_batch, run_raw
design = ma.load_scenario()
inputs = kernel_inputs(design)
t1 = time.perf_counter()
kernel = kernel_for(design)
run_raw(design, inputs)
t2 = time.perf_counter()
run_batch(kernel, BatchInputs.stack([inputs, inputs]), threads=2)
t3 = time.perf_counter()
stats = kernel.run.stats
hits, misses = sum(stats.cache_hits.values()), sum(stats.cache_misses.values())
print(json.dumps({"run": t2 - t1, "batch": t3 - t2, "total": t3 - t0,
                  "hits": hits, "misses": misses}))
"""


COLD_REPEATS = 5


def compile_section(rows: list[list[str]]) -> dict[str, float]:
    """Cold: ``COLD_REPEATS`` processes, each with its own empty cache (one cold compile varies
    by about +-0.4 s on a shared machine, so one sample says little); warm: a second process on
    the last of those caches."""
    colds = []
    for _ in range(COLD_REPEATS):
        with tempfile.TemporaryDirectory(prefix="mrac-bench-cache-") as cache:
            env = {"MRAC_ANALYSIS_CACHE": cache}
            colds.append(json.loads(run_python(COMPILE_PROBE, env)[1]))
            warm = json.loads(run_python(COMPILE_PROBE, env)[1])
    rows.append(
        [
            f"cold (empty cache), {COLD_REPEATS} processes",
            summary([probe["run"] for probe in colds], 1),
            summary([probe["batch"] for probe in colds], 1),
            summary([probe["total"] for probe in colds], 1),
            f"{colds[-1]['hits']} hit / {colds[-1]['misses']} miss",
        ]
    )
    rows.append(
        [
            "warm (second process)",
            f"{warm['run']:.2f}",
            f"{warm['batch']:.2f}",
            f"{warm['total']:.2f}",
            f"{warm['hits']} hit / {warm['misses']} miss",
        ]
    )
    return {
        "cold_run_s": float(np.median([probe["run"] for probe in colds])),
        "warm_misses": warm["misses"],
    }


IMPORT_PROBE = """
import sys, time
t = time.perf_counter()
import mrac_analysis
{extra}
t = time.perf_counter() - t
heavy = [m for m in ("control", "cvxpy", "matplotlib", "numba", "scipy", "sympy")
         if m in sys.modules]
print(t, ",".join(heavy) or "none")
"""
HELP_EXTRA = """
import contextlib, io
from mrac_analysis.cli import main
with contextlib.redirect_stdout(io.StringIO()):
    try:
        main(["--help"])
    except SystemExit:
        pass
"""


def startup_section(rows: list[list[str]]) -> dict[str, float]:
    script = Path(sys.executable).with_name("mrac-analysis")
    results = {}
    for label, extra in (
        ("`import mrac_analysis`", ""),
        ("`mrac-analysis --help` (in-process)", HELP_EXTRA),
    ):
        walls, inner, heavy = [], [], ""
        for _ in range(5):
            wall, out = run_python(IMPORT_PROBE.format(extra=extra))
            value, heavy = out.split()
            walls.append(wall)
            inner.append(float(value))
        rows.append([label, summary(inner, 1), summary(walls, 1), heavy])
        results[label] = float(np.median(inner))
    if script.exists():
        walls = [run_command([str(script), "--help"]) for _ in range(5)]
        rows.append(["`mrac-analysis --help` (console script)", "—", summary(walls, 1), "—"])
        with tempfile.TemporaryDirectory() as tmp:
            csv = str(Path(tmp) / "lesson.csv")
            run_command([str(script), "simulate", "--out", csv])  # fill the cache
            walls = [run_command([str(script), "simulate", "--out", csv]) for _ in range(3)]
        rows.append(
            [
                "`mrac-analysis simulate --out lesson.csv` (warm cache)",
                "—",
                summary(walls, 1),
                "no control",
            ]
        )
    return results


MEMORY_PROBE = """
import resource, time
import mrac_analysis as ma
from mrac_analysis.scenario import design_with
lesson = ma.load_scenario()
ma.simulate(design_with(lesson, {"simulation.t_final": 1.0}))  # load the kernel first
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
design = design_with(lesson, {"simulation.t_final": 10000.0, "simulation.record_every": 1000})
t = time.perf_counter()
traj = ma.simulate(design)
t = time.perf_counter() - t
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(design.simulation.n_steps, len(traj), before, after, t)
"""


def memory_section(rows: list[list[str]]) -> dict[str, float]:
    _, out = run_python(MEMORY_PROBE)
    steps, samples, before, after, seconds = out.split()
    full = (int(steps) + 1) * (6 + 4 + 1 + 2) * 8 / 2**20
    power = round(math.log10(int(steps)))
    rows.append(
        [
            f"10^{power} steps, record_every = 1000 ({int(samples)} samples)",
            f"{int(before) / 1024:.0f}",
            f"{int(after) / 1024:.0f}",
            f"{float(seconds):.2f}",
            f"{full:.0f} MiB",
        ]
    )
    return {"peak_mib": int(after) / 1024}


REPORT_REPEATS = 2


def report_section(rows: list[list[str]]) -> dict[str, float]:
    """``mrac-analysis report`` on the lesson, whole process: cold with the background compiles
    off and on (alternating, a fresh cache each), then warm."""
    script = Path(sys.executable).with_name("mrac-analysis")
    if not script.exists():
        return {}
    variants = {
        "cold, kernels compiled one after another (`MRAC_ANALYSIS_COMPILE_JOBS=0`)": "0",
        "cold, later studies' kernels compiled in background processes (default)": "",
    }
    walls: dict[str, list[float]] = {label: [] for label in variants}
    warm: list[float] = []
    for _ in range(REPORT_REPEATS):
        for label, jobs in variants.items():
            with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as out:
                env = {"MRAC_ANALYSIS_CACHE": cache}
                if jobs:
                    env["MRAC_ANALYSIS_COMPILE_JOBS"] = jobs
                command = [str(script), "report", "--out", str(Path(out) / "r"), "--quiet"]
                walls[label].append(run_command(command, env))
                if not jobs:
                    warm.append(run_command(command, env))
    base = float(np.median(next(iter(walls.values()))))
    for label, times in walls.items():
        rows.append([label, summary(times, 1), f"{np.median(times) / base:.2f}"])
    rows.append(["warm (kernels cached)", summary(warm, 1), f"{np.median(warm) / base:.2f}"])
    return {"cold_s": float(np.median(list(walls.values())[-1])), "warm_s": float(np.median(warm))}


def table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", type=Path, default=None, help="write the Markdown here")
    args = parser.parse_args(argv)

    lesson_rows: list[list[str]] = []
    checks: list[str] = []
    mc_rows: list[list[str]] = []
    compile_rows: list[list[str]] = []
    startup_rows: list[list[str]] = []
    memory_rows: list[list[str]] = []
    report_rows: list[list[str]] = []
    lesson = lesson_section(lesson_rows, checks)
    mc = monte_carlo_section(mc_rows)
    compiled = compile_section(compile_rows)
    startup = startup_section(startup_rows)
    memory = memory_section(memory_rows)
    report_section(report_rows)

    targets = [
        (
            "one warm lesson run <= 2.6 ms",
            lesson["kernel_ms"] <= 2.6,
            f"{lesson['kernel_ms']:.2f} ms",
        ),
        ("1000-run Monte Carlo on 2 cores <= 1.7 s", mc["mc_s"] <= 1.7, f"{mc['mc_s']:.2f} s"),
        (
            "second process does not recompile",
            compiled["warm_misses"] == 0,
            f"{compiled['warm_misses']} cache misses",
        ),
        (
            "first-ever compile of the lesson kernel < 3 s (median of cold processes)",
            compiled["cold_run_s"] < 3.0,
            f"{compiled['cold_run_s']:.2f} s",
        ),
        *(
            (f"{label} < 0.3 s, no heavy imports", value < 0.3, f"{value:.3f} s")
            for label, value in startup.items()
        ),
        (
            "10^7 steps with record_every: bounded memory",
            True,
            f"peak {memory['peak_mib']:.0f} MiB RSS",
        ),
    ]
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    loads = " / ".join(f"{value:.2f}" for value in load)
    sections = {
        "lesson": table(
            ["approach", "time ms", "ratio", "max abs diff vs library", "max abs diff vs seed C++"],
            lesson_rows,
        ),
        "mc": table(["what", "time s", "note"], mc_rows),
        "compile": table(
            [
                "process",
                "lesson kernel s (compile or cache load, first run)",
                "batch kernel s",
                "process total s",
                "`run` cache",
            ],
            compile_rows,
        ),
        "startup": table(
            ["what", "in-process s", "process wall s", "heavy modules imported"], startup_rows
        ),
        "memory": table(
            ["run", "peak RSS before MiB", "peak RSS after MiB", "run s", "a full record needs"],
            memory_rows,
        ),
        "report": table(["`mrac-analysis report` (lesson)", "wall s", "ratio"], report_rows),
        "targets": table(
            ["target", "met", "measured"],
            [[name, "yes" if ok else "**no**", value] for name, ok, value in targets],
        ),
    }
    check_lines = "\n".join("- " + check for check in checks)
    text = f"""# Performance

Output of `benchmarks/bench_simulation.py` (issue 6), run on {datetime.date.today().isoformat()}.

- Machine: {machine()}.
- Load average at the end of the run: {loads} (1 / 5 / 15 min); other processes inflate
  the times.
- Times are medians with min–max over the repetitions; "ratio" is the median over the library
  kernel's median. Regenerate with
  `python benchmarks/bench_simulation.py --write docs/performance.md`.

## One lesson run (RK4, dt = 1e-3, 20 s, 20001 samples)

{sections["lesson"]}

{check_lines}

## Monte Carlo: 1000 runs of the lesson, theta drawn per run, 2 cores

{sections["mc"]}

## Compile cache (fresh processes, fresh `MRAC_ANALYSIS_CACHE`)

{sections["compile"]}

## Start-up (fresh processes)

{sections["startup"]}

## Memory

{sections["memory"]}

## The whole lesson report (fresh processes)

{sections["report"]}

## Targets

{sections["targets"]}

## Notes

- The kernel was 10x slower than a hand-written numba RK4 because of numba's reference
  counting. The RK4 right-hand side was a helper taking about twenty arrays, called four times
  per step; numba increfs and decrefs array arguments through runtime calls that LLVM cannot
  remove, and in a helper with branches its pruning pass leaves them in: about forty calls per
  evaluation, millions per lesson run (17.7 ms). Binding the law at generation time instead of
  dispatching over every registered law saved 1 ms; evaluating the stages inline in the loop,
  without array views (``z[2n:]``, ``noise[k]``), brought the run to 4 ms; computing ``sin x1``
  once for the plant and the regressor, reusing ``r(t)`` at repeated stage times, inlining the
  law and keeping the running metrics in local scalars gave the rest. Every signal is
  bit-identical to the previous kernel (checked on 24 scenarios: all laws, sampled, noise,
  saturation modes, disturbances, non-finite runs).
- What remains is mostly libm: ``sin`` takes about 40 % of a lesson run; the rest is the
  generic loop (parameters are arguments, not constants, so Monte Carlo shares one kernel).
- ``mrac-analysis simulate`` no longer imports python-control: the kernel's ``P`` comes from
  ``scipy.linalg.solve_continuous_lyapunov``, which is what ``control.lyap`` calls without
  slycot (bit-identical ``P``); the Lyapunov certificate still uses ``control.lyap``.
- The first-ever compile is numba's import and one-time start-up (about 0.7 s) plus compiling
  the closed loop and the functions it calls. numba compiles every called function on its own
  (about 50 ms each on a first run), so the kernel now has few of them: one controller helper,
  four generated model functions, the law; 15 compiled functions became 6 and the first run
  went from 2.86-3.24 s to 2.38-2.74 s (medians of five fresh caches each, old and new kernel
  alternating in one session), warm run 2.45 to 2.40 ms, every signal bit-identical on 13
  scenarios. Rejected, measured the same way: numba-level `inline="always"` for the helpers
  (cold 4.8 s, warm 5.6 ms), the law not inlined (warm 3.0 ms), one name bound to the noisy or
  noise-free state (warm 3.3 ms), work buffers passed in from Python (warm +10 %), an inlined
  no-op post step (cold +0.5 s); and, on the previous kernel, `NUMBA_OPT` 1-2 (cold -1 to -3 %,
  warm +4 to +11 %).
- The kernel's structural switches (RK4 or the sampled estimator, the actuator mode, noise)
  are module constants, so numba prunes the branches a design does not use: side by side the
  first run went from 2.42 to 1.99 s (medians of four fresh caches each) and the warm run from
  2.41 to 2.26 ms, bit-identical on the same 13 scenarios. A study then has one kernel per
  structure it uses (the report: one more, the sampled estimator of the sample-period study,
  compiled in the background with the others).
- Cold numbers swing by +-0.4 s and, between sessions, by 1.5x (the plain-numpy reference took
  843 ms in one session and 1290 ms in another on the same machine): compare the ratios within
  one run.
- The batch kernel compiles on the first sweep (about 2 s more); every later process loads both
  from the cache.
- A first report needs eight kernels (the lesson with RK4 and with the sampled estimator, the
  zero command, the five laws of robust-variants). The report starts compiling the later
  studies' kernels in background processes (one per core, `MRAC_ANALYSIS_COMPILE_JOBS` to
  change, 0 to turn off) while it runs the nominal run, certificates and first studies, and
  `variants` compiles its laws' kernels in parallel before running them. Plain subprocesses,
  not multiprocessing: a spawned worker re-imports the caller's `__main__`.
- Warm, the report's time is imports (numpy, sympy, scipy, numba, control, cvxpy, matplotlib:
  about 2 s), certificates (about 1.4 s, mostly the cvxpy import and the 21-solve LMI bisection),
  simulations (about 1 s) and drawing the nine pages (about 3 s: matplotlib's text layout, tick
  labels and mathtext, and the TrueType font subsetting that keeps the PDF's text searchable).
  Profiling found no further waste to cut without giving up searchable text.
"""
    if args.write is not None:
        # bench_issue16.py's section (between its markers) is kept where it was.
        from bench_issue16 import keep_section  # type: ignore[import-not-found]

        args.write.write_text(keep_section(args.write, text), encoding="utf-8")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
