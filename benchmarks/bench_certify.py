"""Side-by-side wall time of a warm ``mrac-analysis certify``: this checkout against a revision.

Each call is a fresh process (``python -m mrac_analysis certify SCENARIO --json``), as a user runs
it: imports, scenario, the nominal run from the kernel cache, every certificate, the JSON. Both
trees (this checkout and a clean worktree of ``--base``, see ``bench_against_revision.py``) get
their own kernel cache, warmed by one untimed call per scenario; then every round times old and
new in turn, alternating which goes first. The report is per scenario: the absolute medians and
the median of the per-round ratios new/old with their spread, which a shared machine moves far
less than the absolute times, and the load average before and after::

    python benchmarks/bench_certify.py --base 43e3670
    python benchmarks/bench_certify.py --base main --rounds 9 --scenarios all
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_against_revision import (  # a sibling script, not a package
    HERE,
    TABLE_HEADER,
    load_average,
    revision_tree,
    table_row,
)

LESSON = "lesson-18-2"


def _shipped() -> list[str]:
    """The built-in scenarios of this checkout (the files in mrac_analysis/scenarios/)."""
    return sorted(p.stem for p in (HERE / "mrac_analysis" / "scenarios").glob("*.toml"))


def _certify(tree: Path, cache: Path, scenario: str) -> tuple[float, float, int]:
    """Wall time, CPU time (user + system) and exit code of one fresh ``certify --json``
    process on ``tree``. The CPU time is what other processes on a shared machine move least."""
    env = {
        **os.environ,
        "PYTHONPATH": str(tree),
        "MRAC_ANALYSIS_CACHE": str(cache),
        "MPLBACKEND": "Agg",
    }
    command = [sys.executable, "-m", "mrac_analysis", "certify", scenario, "--json"]
    t0 = time.perf_counter()
    process = subprocess.Popen(command, cwd=tree, env=env, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(process.pid, 0)
    wall = time.perf_counter() - t0
    process.returncode = os.waitstatus_to_exitcode(status)
    return wall, usage.ru_utime + usage.ru_stime, process.returncode


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default="43e3670", help="revision to compare with")
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument(
        "--scenarios",
        nargs="+",
        default=[LESSON],
        help=f"built-in scenario names, or 'all' (default {LESSON})",
    )
    args = parser.parse_args()
    scenarios = _shipped() if args.scenarios == ["all"] else args.scenarios
    load_before = load_average()
    results: dict[str, dict[str, list[float]]] = {}
    cpu: dict[str, dict[str, list[float]]] = {}
    with tempfile.TemporaryDirectory(prefix="bench-certify-") as tmp:
        work = Path(tmp)
        with revision_tree(args.base, work) as old_tree:
            trees = {"old": (old_tree, work / "cache-old"), "new": (HERE, work / "cache-new")}
            for scenario in scenarios:  # warm: compile (or load) each tree's kernels once
                codes = {side: _certify(*trees[side], scenario)[2] for side in trees}
                if codes["old"] != codes["new"]:
                    print(f"note: {scenario} exits {codes['old']} on the base, {codes['new']} here")
            for round_ in range(args.rounds):
                order = ("old", "new") if round_ % 2 == 0 else ("new", "old")
                for scenario in scenarios:
                    measured = {side: _certify(*trees[side], scenario) for side in order}
                    for table, k in ((results, 0), (cpu, 1)):
                        rows = table.setdefault(scenario, {"old": [], "new": [], "ratio": []})
                        rows["old"].append(measured["old"][k])
                        rows["new"].append(measured["new"][k])
                        rows["ratio"].append(measured["new"][k] / measured["old"][k])
    print(
        f"warm `certify --json`, fresh processes: base {args.base}, {args.rounds} rounds, "
        f"load {load_before:.2f} before, {load_average():.2f} after, {os.cpu_count()} cores"
    )
    print(TABLE_HEADER.format(what="scenario, wall time"))
    for scenario, rows in results.items():
        print(table_row(f"`{scenario}`", rows, scale=1.0, unit="s"))
    print()
    print(TABLE_HEADER.format(what="scenario, CPU time (user + system)"))
    for scenario, rows in cpu.items():
        print(table_row(f"`{scenario}`", rows, scale=1.0, unit="s"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
