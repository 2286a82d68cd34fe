"""The generated C controller's time per ``<prefix>_step`` call (issue 17).

For a few scenarios it generates the C (``mrac_analysis.ccode.generate_c``, sample period 0.01 s),
compiles it with a small timing harness (``cc -O2``, the strict flags of
``mrac_analysis.ccode.measure.C_FLAGS``), and times ``calls`` steps on a state that moves (a
slow sinusoid, so branches and libm see varying inputs), ``rounds`` times; prints the median and
the range in nanoseconds per call, double and ``--float``, and the 99.99th percentile of single
calls (each call timed on its own in a second pass, clock reads included; not the maximum,
which the machine's interrupts set): a concurrent-learning step that replaces a stack point runs
``stack_size + 1`` Jacobi eigenvalue solves, the slow step a real-time budget must allow for.

    PYTHONPATH=$PWD .venv/bin/python benchmarks/bench_codegen.py [--calls 1000000] [--rounds 5]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import tempfile
from pathlib import Path

import mrac_analysis as ma
from mrac_analysis.ccode import generate_c
from mrac_analysis.ccode.measure import C_FLAGS, c_compiler
from mrac_analysis.scenario import design_with

CASES = {
    "lesson-18-2 (gradient)": ("lesson-18-2", {}),
    "robust-variants (projection ball)": (
        "robust-variants",
        {"adaptation.law": "projection", "adaptation.bound": 2.0},
    ),
    "lesson-18-2 (concurrent learning)": ("lesson-18-2", {"adaptation.law": "concurrent-learning"}),
    "wing-rock-direct (gradient, direct form)": ("wing-rock-direct", {}),
    "wing-rock-direct (concurrent learning, direct form)": (
        "wing-rock-direct",
        {"adaptation.law": "concurrent-learning", "adaptation.gamma_c": 0.3},
    ),
    "aircraft-lateral-direct (two inputs)": ("aircraft-lateral-direct", {}),
}

HARNESS = r"""
#include <stdio.h>
#include <stdlib.h>
#include <math.h>
#include <time.h>
#include "PREFIX.h"

static float per_call[CALLS];

static int by_value(const void *a, const void *b)
{
    float x = *(const float *)a, y = *(const float *)b;
    return (x > y) - (x < y);
}

int main(void)
{
    PREFIX_state s;
    REAL x[PREFIX_UP_N_STATES], r[PREFIX_UP_N_INPUTS], u[PREFIX_UP_N_INPUTS];
    volatile REAL sink = 0;
    struct timespec a, b;
    long k, calls = CALLS;
    int i;
    PREFIX_init(&s);
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (k = 0; k < calls; ++k) {
        for (i = 0; i < PREFIX_UP_N_STATES; ++i) {
            x[i] = (REAL)(0.5 * sin(1e-4 * (double)k + i));
        }
        for (i = 0; i < PREFIX_UP_N_INPUTS; ++i) {
            r[i] = (REAL)(0.3 * cos(1e-4 * (double)k + i));
        }
        PREFIX_step(&s, x, r, 1, u);
        sink += u[0];
    }
    clock_gettime(CLOCK_MONOTONIC, &b);
    printf("%.3f\n", ((b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec)) / (double)calls);
    PREFIX_init(&s);
    for (k = 0; k < calls; ++k) {
        double ns;
        for (i = 0; i < PREFIX_UP_N_STATES; ++i) {
            x[i] = (REAL)(0.5 * sin(1e-4 * (double)k + i));
        }
        for (i = 0; i < PREFIX_UP_N_INPUTS; ++i) {
            r[i] = (REAL)(0.3 * cos(1e-4 * (double)k + i));
        }
        clock_gettime(CLOCK_MONOTONIC, &a);
        PREFIX_step(&s, x, r, 1, u);
        clock_gettime(CLOCK_MONOTONIC, &b);
        sink += u[0];
        ns = (b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec);
        per_call[k] = (float)ns;
    }
    qsort(per_call, (size_t)calls, sizeof(float), by_value);
    printf("%.0f\n", per_call[calls - calls / 10000 - 1]);
    return sink != sink;
}
"""

# The same loop without the step: the harness's own cost (the sinusoids), subtracted.
EMPTY = HARNESS.replace("PREFIX_step(&s, x, r, 1, u);", "u[0] = x[0] + r[0];")


def _build(folder: Path, code, text: str, name: str, calls: int) -> Path:
    real = "float" if code.single else "double"
    source = (
        text.replace("PREFIX_UP", code.prefix.upper())
        .replace("PREFIX", code.prefix)
        .replace("REAL", real)
        .replace("CALLS", str(calls))
    )
    (folder / f"{name}.c").write_text(source)
    binary = folder / name
    command = [c_compiler(), *C_FLAGS, "-D_POSIX_C_SOURCE=199309L", "-I", str(folder)]
    command += ["-o", str(binary), str(folder / f"{name}.c"), str(folder / f"{code.prefix}.c")]
    subprocess.run([*command, "-lm"], check=True)
    return binary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=1_000_000)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    if c_compiler() is None:
        raise SystemExit("no C compiler (cc or $CC)")
    print("| scenario | precision | ns per step (median, min-max) | 99.99 % of calls within (ns) |")
    print("|---|---|---|---|")
    for label, (name, changes) in CASES.items():
        design = design_with(ma.load_scenario(name), changes) if changes else ma.load_scenario(name)
        for single in (False, True):
            code = generate_c(design, sample_period=0.01, single=single)
            with tempfile.TemporaryDirectory() as folder:
                root = Path(folder)
                (root / f"{code.prefix}.h").write_text(code.header)
                (root / f"{code.prefix}.c").write_text(code.source)
                timed = _build(root, code, HARNESS, "timed", args.calls)
                empty = _build(root, code, EMPTY, "empty", args.calls)
                times, worst = [], []
                for _ in range(args.rounds):
                    full = subprocess.run([timed], capture_output=True, text=True).stdout.split()
                    base = subprocess.run([empty], capture_output=True, text=True).stdout.split()
                    times.append(float(full[0]) - float(base[0]))
                    worst.append(float(full[1]))
            print(
                f"| {label} | {'float' if single else 'double'} | "
                f"{statistics.median(times):.0f} ({min(times):.0f}-{max(times):.0f}) | "
                f"{statistics.median(worst):.0f} |"
            )


if __name__ == "__main__":
    main()
