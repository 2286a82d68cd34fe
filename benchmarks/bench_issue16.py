"""Issue 16's table, measured side by side with the seed's C++ on this machine.

    .venv/bin/python benchmarks/bench_issue16.py                            # print Markdown
    .venv/bin/python benchmarks/bench_issue16.py --write docs/performance.md

It builds the baselines of ``../shared/baselines`` (``g++ -O2`` ``cpp_timed.cpp``,
``g++ -O2 -fopenmp`` ``cpp_batch.cpp`` with theta files of 1000 and 10 draws) and measures each
row in interleaved rounds (C++, ours, C++, ours, ...): a ratio is the median of the per-round
ratios, given with their min-max; the 1-minute load average is read at every round. The rows
with an absolute target (reports, ``certify``, a first ``simulate``) are fresh processes; their
round's C++ one-run time is listed beside them as the machine's speed at that moment, and the
CPU time (user + sys of the process and its children) beside the wall time, which the load of
other processes inflates far more. ``--write`` replaces the issue-16 section of the Markdown
file (between its markers) and keeps the rest.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASELINES = ROOT.parent / "shared" / "baselines"
if not BASELINES.is_dir():  # a worktree beside the main checkout
    BASELINES = Path("/work/shared/baselines")
BEGIN = "<!-- bench_issue16: begin -->"
END = "<!-- bench_issue16: end -->"

WORKER = r"""
import json, statistics, sys, time
import numpy as np
import mrac_analysis as ma
from mrac_analysis.sweep import sweep
design = ma.load_scenario()
vary = {"plant.parameters.theta1": "normal(1.2, 0.3)",
        "plant.parameters.theta2": "normal(-0.4, 0.1)"}
def one(runs):
    times = []
    for _ in range(runs):
        t0 = time.perf_counter(); ma.simulate(design); times.append(time.perf_counter() - t0)
    return statistics.median(times)
def mc(n, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter(); sweep(design, vary=vary, runs=n, seed=0, jobs=2)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)
one(5); mc(10, 1); mc(1000, 1)
print("ready", flush=True)
for line in sys.stdin:
    name, a, b = line.split()
    print(json.dumps(one(int(a)) if name == "one" else mc(int(a), int(b))), flush=True)
"""

REPORT_PROBE = r"""
import json, sys, time
t0 = time.perf_counter()
from mrac_analysis import load_scenario
from mrac_analysis.report import build_report
result = build_report(load_scenario(), sys.argv[1])
timings = dict(result.timings); timings["in_process"] = time.perf_counter() - t0
print(json.dumps(timings))
"""


def say(text: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')} load {load():.2f}] {text}", file=sys.stderr, flush=True)


def load() -> float:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


def build_baselines(work: Path) -> tuple[Path, Path]:
    timed = work / "timed"
    batch = work / "batch"
    subprocess.run(["g++", "-O2", "-o", str(timed), str(BASELINES / "cpp_timed.cpp")], check=True)
    subprocess.run(
        ["g++", "-O2", "-fopenmp", "-o", str(batch), str(BASELINES / "cpp_batch.cpp")],
        check=True,
    )
    return timed, batch


def theta_file(path: Path, n: int) -> Path:
    """``n`` theta pairs drawn like the sweep's: normal(1.2, 0.3), normal(-0.4, 0.1)."""
    import numpy as np

    draws = np.random.default_rng(0).normal([1.2, -0.4], [0.3, 0.1], (n, 2))
    path.write_text("".join(f"{float(a)!r} {float(b)!r}\n" for a, b in draws))
    return path


def cpp_one_run(timed: Path, reps: int = 50) -> float:
    """Seconds: the C++ median of ``integrate + log to memory``."""
    out = subprocess.run([str(timed), str(reps)], capture_output=True, text=True, check=True)
    match = re.search(r"integrate \+ log to memory\s+n=\d+ median=([0-9.]+) ms", out.stdout)
    if match is None:
        raise RuntimeError(f"cpp_timed printed no 'integrate + log' line:\n{out.stdout}")
    return float(match.group(1)) * 1e-3


def cpp_batch(batch: Path, thetas: Path, reps: int = 3) -> float:
    """Seconds: the C++ OpenMP median with 2 threads."""
    out = subprocess.run(
        [str(batch), str(reps)],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, "THETA_FILE": str(thetas)},
    )
    match = re.search(r"threads=2 reps=\d+ median=([0-9.]+) ms", out.stdout)
    if match is None:
        raise RuntimeError(f"cpp_batch printed no 2-thread line:\n{out.stdout}")
    return float(match.group(1)) * 1e-3


def child(args: Sequence[str], env: dict[str, str]) -> tuple[float, float, str]:
    """Wall s, CPU s (user + sys of the process and its waited-for children) and stdout."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(
        list(args), capture_output=True, text=True, env={**os.environ, **env}, check=True
    )
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, done.stdout


@dataclass
class Row:
    what: str
    target: str
    limit: float  # the target: ratio or seconds
    unit: str  # "x" (ratio to C++) or "s"
    values: list[float] = field(default_factory=list)  # ratio or wall s per round
    cpu: list[float] = field(default_factory=list)
    cpp: list[float] = field(default_factory=list)  # C++ seconds in the same rounds
    loads: list[float] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def median(self) -> float:
        return statistics.median(self.values)

    def met(self) -> bool:
        return self.median() <= self.limit


def spread(values: Sequence[float], digits: str = ".3g") -> str:
    return f"{statistics.median(values):{digits}} ({min(values):{digits}}–{max(values):{digits}})"


def ratio_row(
    row: Row, rounds: int, cpp: Callable[[], float], ours: Callable[[], float], pause: float
) -> None:
    for k in range(rounds):
        say(f"{row.what[:40]}: round {k + 1}/{rounds}")
        row.loads.append(load())
        c = cpp()
        o = ours()
        row.cpp.append(c)
        row.values.append(o / c)
        row.notes.append(f"{o * 1e3:.3g}/{c * 1e3:.3g}")
        time.sleep(pause)


def process_row(
    row: Row,
    rounds: int,
    timed: Path,
    command: Callable[[int], tuple[Sequence[str], dict[str, str]]],
    prepare: Callable[[int], None] | None = None,
) -> list[str]:
    outputs = []
    for k in range(rounds):
        say(f"{row.what[:40]}: round {k + 1}/{rounds}")
        if prepare is not None:
            prepare(k)
        row.loads.append(load())
        row.cpp.append(cpp_one_run(timed, 20))
        args, env = command(k)
        wall, cpu, out = child(args, env)
        row.values.append(wall)
        row.cpu.append(cpu)
        outputs.append(out)
    return outputs


def add_stages(
    stages: dict[str, list[float]], outputs: Sequence[str], walls: Sequence[float]
) -> dict[str, list[float]]:
    """Per-stage seconds of report probes (their printed timings) and the process walls."""
    for out, wall in zip(outputs, walls, strict=True):
        timings = json.loads(out.strip().splitlines()[-1])
        timings.pop("in_process")
        stages.setdefault("imports and start-up (process wall minus the stages)", []).append(
            wall - sum(timings.values())
        )
        for name, value in timings.items():
            stages.setdefault(name, []).append(value)
        stages.setdefault("whole process", []).append(wall)
        stages.setdefault("whole process minus certificates", []).append(
            wall - timings.get("certificates", 0.0)
        )
    return stages


def markdown(rows: Sequence[Row], stages: dict[str, dict[str, list[float]]], header: str) -> str:
    lines = [BEGIN, "", "## Issue 16: side by side with the seed's C++", "", header, ""]
    lines += [
        "| what | target | measured (median, min–max over rounds) | CPU s | C++ in the same "
        "rounds | load (1 min) | met |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        if row.unit == "x":
            measured = f"{spread(row.values)} x C++"
            cpp = f"{spread([c * 1e3 for c in row.cpp])} ms"
        else:
            measured = f"{spread(row.values)} s"
            cpp = f"one run {spread([c * 1e3 for c in row.cpp])} ms"
        cpu = spread(row.cpu) if row.cpu else "—"
        lines.append(
            f"| {row.what} | {row.target} | {measured} | {cpu} | {cpp} | "
            f"{spread(row.loads, '.2f')} | {'yes' if row.met() else 'no'} |"
        )
    if stages:
        names = list(stages)
        keys = list(dict.fromkeys(key for per in stages.values() for key in per))
        lines += [
            "",
            "Lesson report, wall seconds per stage inside the process (median, min–max over "
            "the rounds; `pdf` is drawing and writing the twelve pages, `write` the CSV/JSON "
            "files and the switch):",
            "",
            "| stage | " + " | ".join(names) + " |",
            "|---|" + "---|" * len(names),
        ]
        for key in keys:
            cells = [spread(stages[n][key]) if key in stages[n] else "—" for n in names]
            lines.append(f"| {key} | " + " | ".join(cells) + " |")
    lines += ["", END]
    return "\n".join(lines)


def keep_section(path: Path, text: str) -> str:
    """``text`` with the issue-16 section of ``path`` (if it has one) after its first paragraph:
    what ``bench_simulation.py --write`` writes without erasing this script's section."""
    old = path.read_text(encoding="utf-8") if path.exists() else ""
    if BEGIN not in old or END not in old:
        return text
    section = BEGIN + old.partition(BEGIN)[2].partition(END)[0] + END
    first, sep, rest = text.partition("\n## ")
    return first.rstrip("\n") + "\n\n" + section + "\n\n" + (sep.lstrip("\n") + rest if sep else "")


def write_section(path: Path, section: str) -> None:
    """Replace the marked section of ``path`` (or insert it after the first paragraph)."""
    text = path.read_text(encoding="utf-8") if path.exists() else "# Performance\n"
    if BEGIN in text and END in text:
        head, _, rest = text.partition(BEGIN)
        _, _, tail = rest.partition(END)
        text = head + section + tail
    else:
        first, sep, rest = text.partition("\n## ")
        text = (
            first.rstrip("\n")
            + "\n\n"
            + section
            + "\n\n"
            + (sep.lstrip("\n") + rest if sep else "")
        )
    path.write_text(text, encoding="utf-8")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", type=Path, default=None, help="Markdown file to update")
    parser.add_argument("--rounds", type=int, default=7, help="rounds of the in-process rows")
    parser.add_argument(
        "--process-rounds", type=int, default=3, help="rounds of the fresh-process rows"
    )
    parser.add_argument(
        "--only",
        nargs="+",
        default=None,
        choices=["one", "mc", "first_report", "warm_report", "certify", "first_simulate"],
    )
    args = parser.parse_args(argv)
    only = set(
        args.only or ["one", "mc", "first_report", "warm_report", "certify", "first_simulate"]
    )
    python = sys.executable
    env_base = {"PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    rows: list[Row] = []
    stages: dict[str, dict[str, list[float]]] = {}
    start_load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    with tempfile.TemporaryDirectory(prefix="bench-issue16-") as tmp:
        work = Path(tmp)
        timed, batch = build_baselines(work)
        # The warm rows use $MRAC_ANALYSIS_CACHE when set (kernels already there), else a new
        # cache that the filling report below compiles into.
        warm_cache = Path(os.environ.get("MRAC_ANALYSIS_CACHE") or work / "cache-warm")
        say(f"warm cache {warm_cache}; filling it with one report")
        warm_env = {**env_base, "MRAC_ANALYSIS_CACHE": str(warm_cache)}
        # One report fills the warm cache (every kernel the lesson report and certify use).
        child(
            [python, "-m", "mrac_analysis", "report", "--out", str(work / "fill"), "--quiet"],
            warm_env,
        )

        if only & {"one", "mc"}:
            worker = subprocess.Popen(
                [python, "-c", WORKER],
                env={**os.environ, **warm_env},
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                text=True,
            )
            assert worker.stdin is not None and worker.stdout is not None
            if worker.stdout.readline().strip() != "ready":
                raise RuntimeError("the benchmark worker did not start")

            def ask(name: str, a: int, b: int = 0) -> float:
                assert worker.stdin is not None and worker.stdout is not None
                worker.stdin.write(f"{name} {a} {b}\n")
                worker.stdin.flush()
                return float(json.loads(worker.stdout.readline()))

            if "one" in only:
                row = Row(
                    "one warm lesson run (`ma.simulate`) vs C++ -O2 compute + log",
                    "<= 0.5x",
                    0.5,
                    "x",
                )
                ratio_row(row, args.rounds, lambda: cpp_one_run(timed), lambda: ask("one", 30), 0.2)
                rows.append(row)
            if "mc" in only:
                t1000 = theta_file(work / "theta1000.txt", 1000)
                t10 = theta_file(work / "theta10.txt", 10)
                row = Row(
                    "marginal cost of 990 more sweep runs (`sweep`, `jobs=2`, 1000 minus "
                    "10 runs) vs C++ OpenMP 2 threads",
                    "<= 0.3x",
                    0.3,
                    "x",
                )
                ratio_row(
                    row,
                    args.rounds,
                    lambda: cpp_batch(batch, t1000) - cpp_batch(batch, t10),
                    lambda: ask("mc", 1000, 3) - ask("mc", 10, 3),
                    0.5,
                )
                rows.append(row)
            worker.stdin.close()
            worker.wait(timeout=60)

        if "first_report" in only:
            row = Row(
                "first-ever lesson report (the same process, empty kernel cache, default "
                "`MRAC_ANALYSIS_COMPILE_JOBS`)",
                "<= 8 s",
                8.0,
                "s",
            )
            outputs = process_row(
                row,
                args.process_rounds,
                timed,
                lambda k: (
                    [python, "-c", REPORT_PROBE, str(work / f"first{k}")],
                    {**env_base, "MRAC_ANALYSIS_CACHE": str(work / f"cache-first{k}")},
                ),
            )
            rows.append(row)
            kernels = [
                len(list((work / f"cache-first{k}" / "kernels").glob("kernel_*.py")))
                for k in range(args.process_rounds)
            ]
            row.what += f"; {max(kernels)} kernels compiled"
            stages["first-ever report"] = add_stages({}, outputs, row.values)
        if "warm_report" in only:
            row = Row(
                "warm lesson report (a fresh process calling `build_report`, as "
                "`mrac-analysis report` does; kernels cached)",
                "<= 3 s",
                3.0,
                "s",
            )
            outputs = process_row(
                row,
                args.process_rounds,
                timed,
                lambda k: ([python, "-c", REPORT_PROBE, str(work / "warm")], warm_env),
            )
            rows.append(row)
            stages["warm report"] = add_stages({}, outputs, row.values)
        if "certify" in only:
            row = Row("warm `mrac-analysis certify` (lesson)", "<= 1.5 s", 1.5, "s")
            process_row(
                row,
                args.process_rounds,
                timed,
                lambda k: ([python, "-m", "mrac_analysis", "certify"], warm_env),
            )
            rows.append(row)
        if "first_simulate" in only:
            row = Row(
                "first `mrac-analysis simulate` of a new scenario (empty kernel cache: "
                "compile + run)",
                "<= 1 s",
                1.0,
                "s",
            )
            process_row(
                row,
                args.process_rounds,
                timed,
                lambda k: (
                    [python, "-m", "mrac_analysis", "simulate", "--out", str(work / f"sim{k}.csv")],
                    {**env_base, "MRAC_ANALYSIS_CACHE": str(work / f"cache-sim{k}")},
                ),
            )
            rows.append(row)
    end_load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    from bench_simulation import machine  # type: ignore[import-not-found]

    header = "\n".join(
        [
            f"Output of `benchmarks/bench_issue16.py`, run on {datetime.date.today()} "
            f"(`--rounds {args.rounds} --process-rounds {args.process_rounds}`).",
            "",
            f"- Machine: {machine()}; load average at the start "
            f"{' / '.join(f'{v:.2f}' for v in start_load)}, at the end "
            f"{' / '.join(f'{v:.2f}' for v in end_load)} (1 / 5 / 15 min). Other processes "
            "share the 2 cores: wall times of fresh processes move by 2x with the load, ratios "
            "measured in the same round much less.",
            "- Ratios: median of the per-round ratios (ours / C++), min–max over the rounds. "
            "Seconds: wall time of a fresh process, with its CPU time (process and children) "
            "and the C++ one-run time of the same round as the machine's speed at that moment.",
            "- The sections after this one are `bench_simulation.py`'s (issue 6), with their own "
            "date and load; where they time the same thing, this section is the newer.",
        ]
    )
    text = markdown(rows, stages, header)
    print(text)
    if args.write is not None:
        write_section(args.write, text)
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    sys.exit(main())
