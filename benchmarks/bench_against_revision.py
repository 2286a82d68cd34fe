"""Side-by-side speed of this checkout against another revision: is the warm lesson run slower?

Starts one worker process per tree (this checkout and a clean worktree of ``--base``), each with
its own tree first on ``sys.path`` and its own kernel cache, warms both up, then asks them in
turn (old, new, old, new, ...) to time a batch of warm runs. Each round gives a ratio
new/old of the batch medians; the report is the median of the per-round ratios with their
spread, which a shared, noisy machine moves far less than absolute times::

    python benchmarks/bench_against_revision.py --base main
    python benchmarks/bench_against_revision.py --base 36923a7 --rounds 15 --runs 40

Timed per tree: ``simulate`` (the public call: validation, kernel, Trajectory, checks) and
``run_raw`` (the kernel into fresh buffers).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent

WORKER = r"""
import json, sys, time, statistics
import mrac_analysis as ma
from mrac_analysis.simulation.run import run_raw
design = ma.load_scenario()
calls = {"simulate": lambda: ma.simulate(design), "run_raw": lambda: run_raw(design)}
for f in calls.values():
    for _ in range(5):
        f()
print("ready", flush=True)
for line in sys.stdin:
    name, runs = line.split()
    f = calls[name]
    times = []
    for _ in range(int(runs)):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    print(json.dumps(statistics.median(times)), flush=True)
"""


@contextmanager
def revision_tree(base: str, work: Path) -> Iterator[Path]:
    """A clean, detached git worktree of ``base`` under ``work``, removed afterwards."""
    tree = work / "base"
    subprocess.run(
        ["git", "worktree", "add", "-q", "--detach", str(tree), base], cwd=HERE, check=True
    )
    try:
        yield tree
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=HERE)


def load_average() -> float:
    """The machine's one-minute load average (NaN where the platform has none)."""
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


TABLE_HEADER = (
    "| {what} | old median | new median | new/old, median of rounds | min-max |\n"
    "|---|---|---|---|---|"
)


def table_row(label: str, rows: dict[str, list[float]], *, scale: float, unit: str) -> str:
    """One Markdown row: the medians of ``rows["old"]`` and ``rows["new"]`` (times ``scale``, in
    ``unit``) and the median and range of the per-round ``rows["ratio"]``."""
    ratios = rows["ratio"]
    return (
        f"| {label} | {statistics.median(rows['old']) * scale:.3f} {unit} "
        f"| {statistics.median(rows['new']) * scale:.3f} {unit} "
        f"| {statistics.median(ratios):.3f} | {min(ratios):.3f}-{max(ratios):.3f} |"
    )


def _worker(tree: Path, cache: Path) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONPATH": str(tree), "MRAC_ANALYSIS_CACHE": str(cache)}
    process = subprocess.Popen(
        [sys.executable, "-c", WORKER],
        cwd=tree,
        env=env,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert process.stdout is not None
    if process.stdout.readline().strip() != "ready":
        raise RuntimeError(f"the worker for {tree} did not start")
    return process


def _ask(process: subprocess.Popen[str], name: str, runs: int) -> float:
    assert process.stdin is not None and process.stdout is not None
    process.stdin.write(f"{name} {runs}\n")
    process.stdin.flush()
    return float(json.loads(process.stdout.readline()))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default="main", help="revision to compare with (default main)")
    parser.add_argument("--rounds", type=int, default=12)
    parser.add_argument("--runs", type=int, default=30, help="warm runs per batch")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-revision-") as tmp:
        work = Path(tmp)
        with revision_tree(args.base, work) as old_tree:
            old = _worker(old_tree, work / "cache-old")
            new = _worker(HERE, work / "cache-new")
            results: dict[str, dict[str, list[float]]] = {}
            for name in ("simulate", "run_raw"):
                rows = results.setdefault(name, {"old": [], "new": [], "ratio": []})
                for _ in range(args.rounds):
                    a = _ask(old, name, args.runs)
                    b = _ask(new, name, args.runs)
                    rows["old"].append(a)
                    rows["new"].append(b)
                    rows["ratio"].append(b / a)
                    time.sleep(0.2)
            for process in (old, new):
                assert process.stdin is not None
                process.stdin.close()
                process.wait(timeout=30)
    load = load_average()
    print(f"base {args.base}, {args.rounds} rounds x {args.runs} warm runs, load {load:.2f}")
    print(TABLE_HEADER.format(what="call"))
    for name, rows in results.items():
        print(table_row(f"`{name}`", rows, scale=1e3, unit="ms"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
