"""Benchmark of issue 16's "scale past one machine": Dask throughput and a streamed sweep's memory.

Two parts, each optional:

* ``--throughput``: the same Monte Carlo sweep (the lesson, theta1 and gamma drawn per run, 20 s
  horizon) on a ``LocalCluster`` of 1 and of 2 worker processes (one thread each), and locally
  with ``jobs=1`` and ``jobs=2`` for reference, in interleaved rounds; reports runs per second
  (median and min-max over rounds) and the median of the per-round 1-worker / 2-worker ratios
  (the speed-up). Both clusters are started once, before the rounds, and warmed by one sweep.
* ``--memory N``: peak resident memory (``ru_maxrss`` of a child process) of ``mrac-analysis
  sweep --out`` with N runs (streamed), of the same with N/10 runs, and of the Python API keeping
  every row (``keep_rows=True``, the pre-streaming behaviour) with N/10 runs: flat in N for the
  streamed sweep, growing with N for the kept table. The horizon is 0.1 s so that planning and
  writing, not integration, dominate.

Run ``python benchmarks/bench_dask.py --throughput --memory 1000000`` (prints Markdown). The
machine's load average is printed with each part: other processes on a shared machine inflate
times and flatten the speed-up, so read ratios measured in the same run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SWEEP = {
    "vary": {"plant.parameters.theta1": "normal(1.2, 0.2)", "adaptation.gamma": "uniform(2, 20)"},
    "seed": 1,
}


def _load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.2f} (1 min), {five:.2f} (5 min) on {os.cpu_count()} cores"


def throughput(runs: int, rounds: int) -> list[str]:
    import distributed

    import mrac_analysis as ma
    from mrac_analysis.sweep import sweep

    design = ma.load_scenario("lesson-18-2")
    clusters = {
        n: distributed.LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        )
        for n in (1, 2)
    }
    configs = {
        "local, jobs=1": {"jobs": 1},
        "local, jobs=2": {"jobs": 2},
        "Dask, 1 worker": {"scheduler": clusters[1].scheduler_address},
        "Dask, 2 workers": {"scheduler": clusters[2].scheduler_address},
    }
    times: dict[str, list[float]] = {name: [] for name in configs}
    reference = None
    try:
        for options in configs.values():  # warm: kernels loaded in every worker
            table = sweep(design, **SWEEP, runs=runs, **options)
            reference = reference or table.to_csv()
            assert table.to_csv() == reference, "a Dask sweep differs from the local one"
        for _ in range(rounds):
            for name, options in configs.items():
                start = time.perf_counter()
                sweep(design, **SWEEP, runs=runs, **options)
                times[name].append(time.perf_counter() - start)
    finally:
        for cluster in clusters.values():
            cluster.close()
    lines = [
        f"### Throughput: {runs} lesson runs (20,000 steps each), {rounds} rounds",
        "",
        _load(),
        "",
        "| executor | runs/s median | min-max |",
        "|---|---|---|",
    ]
    for name, values in times.items():
        rates = [runs / t for t in values]
        lines.append(
            f"| {name} | {statistics.median(rates):.0f} | {min(rates):.0f}-{max(rates):.0f} |"
        )
    ratios = [a / b for a, b in zip(times["Dask, 1 worker"], times["Dask, 2 workers"], strict=True)]
    lines += [
        "",
        f"Speed-up of 2 workers over 1: {statistics.median(ratios):.2f}x "
        f"(min-max {min(ratios):.2f}-{max(ratios):.2f} over rounds).",
        "",
    ]
    return lines


def _peak_rss_mib(command: list[str]) -> tuple[float, float]:
    """Peak resident memory (MiB) and wall time of ``command`` in a child process."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    start = time.perf_counter()
    child = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(child.pid, 0)
    elapsed = time.perf_counter() - start
    if status != 0:
        raise RuntimeError(f"{command} exited with status {status}")
    return usage.ru_maxrss / 1024, elapsed


def memory(runs: int) -> list[str]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        # The lesson with a 0.1 s horizon (the sweep's work limit counts the scenario's steps).
        lesson = (ROOT / "mrac_analysis" / "scenarios" / "lesson-18-2.toml").read_text()
        scenario = Path(tmp) / "lesson-short.toml"
        scenario.write_text(lesson.replace("t_final = 20.0", "t_final = 0.1"))
        for n in (runs // 10, runs):
            command = [sys.executable, "-m", "mrac_analysis", "sweep", str(scenario), "--vary"]
            command += ["plant.parameters.theta1=uniform(1,1.4)", "--runs", str(n)]
            command += ["--seed", "1", "--jobs", "2", "--quiet", "--out", f"{tmp}/mc-{n}.csv"]
            rss, elapsed = _peak_rss_mib(command)
            size = os.path.getsize(f"{tmp}/mc-{n}.csv") / 2**20
            rows.append(
                f"| `sweep --out`, streamed | {n:,} | {rss:.0f} | {elapsed:.0f} | {size:.0f} |"
            )
        n = runs // 10
        code = (
            "import mrac_analysis as ma; from mrac_analysis.sweep import sweep; "
            f"d = ma.load_scenario('{scenario}'); "
            f"sweep(d, vary={{'plant.parameters.theta1': 'uniform(1,1.4)'}}, runs={n}, seed=1, "
            f"jobs=2, out='{tmp}/kept.csv')"
        )
        rss, elapsed = _peak_rss_mib([sys.executable, "-c", code])
        size = os.path.getsize(f"{tmp}/kept.csv") / 2**20
        rows.append(
            f"| `sweep(...)` keeping every row | {n:,} | {rss:.0f} | {elapsed:.0f} | {size:.0f} |"
        )
    return [
        "### Memory of a streamed sweep (lesson, 0.1 s horizon, 2 threads)",
        "",
        _load(),
        "",
        "| how | runs | peak RSS MiB | wall s | CSV MiB |",
        "|---|---|---|---|---|",
        *rows,
        "",
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--throughput", action="store_true", help="1 and 2 local Dask workers")
    parser.add_argument("--runs", type=int, default=400, help="runs per throughput sweep")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved throughput rounds")
    parser.add_argument(
        "--memory", type=int, default=0, metavar="N", help="streamed sweep of N runs"
    )
    args = parser.parse_args()
    lines: list[str] = []
    if args.throughput:
        lines += throughput(args.runs, args.rounds)
    if args.memory:
        lines += memory(args.memory)
    print("\n".join(lines) if lines else "nothing to do: give --throughput and/or --memory N")


if __name__ == "__main__":
    main()
