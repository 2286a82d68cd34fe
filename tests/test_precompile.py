"""Background compiles (``simulation.precompile``): kernels built by worker processes land in
the on-disk cache, and this process then loads them instead of compiling.

Each test uses its own empty cache directory and a command no other test uses, so that its
kernels are really cold. Whether a later load was a cache hit is read in a fresh process from
numba's own counters (this process may hold the module already).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import mrac_analysis as ma
from mrac_analysis.scenario import design_with
from mrac_analysis.simulation import precompile as pc
from mrac_analysis.simulation.run import kernel_for, kernel_source_for, run_raw

SUBPROCESS_SECONDS = 300


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    directory = tmp_path / "cache"
    monkeypatch.setenv("MRAC_ANALYSIS_CACHE", str(directory))
    return directory


def _designs(lesson: ma.Design, tag: float) -> list[ma.Design]:
    """Two designs with kernels of their own (a command no other test compiles)."""
    short = {"simulation.t_final": 1.0, "command.r": f"{tag}*sin(t)"}
    return [
        design_with(lesson, short),
        design_with(lesson, {**short, "adaptation.law": "sigma", "adaptation.sigma": 0.1}),
    ]


PROBE = textwrap.dedent(
    """
    import json, sys
    import mrac_analysis as ma
    from mrac_analysis.scenario import design_with
    from mrac_analysis.simulation.run import kernel_for, run_raw
    lesson = ma.load_scenario()
    out = []
    for changes in json.loads(sys.argv[1]):
        design = design_with(lesson, changes)
        raw = run_raw(design)
        stats = kernel_for(design).run.stats
        out.append([sum(stats.cache_hits.values()), sum(stats.cache_misses.values()),
                    raw.z[-1].tolist()])
    print(json.dumps(out))
    """
)


def _probe(changes: list[dict[str, object]], cache: Path | None = None) -> list[list[object]]:
    env = dict(os.environ) if cache is None else {**os.environ, "MRAC_ANALYSIS_CACHE": str(cache)}
    done = subprocess.run(
        [sys.executable, "-c", PROBE, json.dumps(changes)],
        capture_output=True,
        text=True,
        timeout=SUBPROCESS_SECONDS,
        check=True,
        env=env,
    )
    return json.loads(done.stdout)


def test_workers_fill_the_cache_and_a_later_process_loads_it(lesson, cache, tmp_path):
    designs = _designs(lesson, 0.731)
    sources = [kernel_source_for(d) for d in designs]
    assert not any(pc.is_cached(s) for s in sources)
    handle = pc.precompile(designs, jobs=2)
    assert sorted(handle.digests) == sorted(s.digest for s in sources)
    assert handle.wait() is True
    assert all(pc.is_cached(s) for s in sources)
    short = {"simulation.t_final": 1.0, "command.r": "0.731*sin(t)"}
    changes = [short, {**short, "adaptation.law": "sigma", "adaptation.sigma": 0.1}]
    loaded = _probe(changes)
    for hits, misses, final in loaded:
        assert (hits, misses) == (1, 0)  # loaded, not compiled
        assert np.all(np.isfinite(final))
    # A process that compiles the kernels itself computes the same numbers, bit for bit.
    compiled = _probe(changes, tmp_path / "other-cache")
    for (_, _, mine), (hits, misses, theirs) in zip(loaded, compiled, strict=True):
        assert (hits, misses) == (0, 1)
        assert mine == theirs


SIMULATE_PROBE = textwrap.dedent(
    """
    import json, sys
    import mrac_analysis as ma
    from mrac_analysis.scenario import design_with
    from mrac_analysis.simulation.run import kernel_for
    design = design_with(ma.load_scenario(), json.loads(sys.argv[1]))
    final = ma.simulate(design).x[-1].tolist()
    kernel = kernel_for(design)
    counts = {name: [sum(getattr(kernel, name).stats.cache_hits.values()),
                     sum(getattr(kernel, name).stats.cache_misses.values())]
              for name in ("run", "regressor_samples")}
    print(json.dumps([counts, final]))
    """
)


def _fresh_simulate(edits: dict) -> tuple[dict, list]:
    """numba's cache counters of ``run`` and ``regressor_samples`` after a ``simulate`` of the
    edited lesson in a fresh process, and its final state."""
    done = subprocess.run(
        [sys.executable, "-c", SIMULATE_PROBE, json.dumps(edits)],
        capture_output=True,
        text=True,
        timeout=SUBPROCESS_SECONDS,
        check=True,
    )
    return tuple(json.loads(done.stdout))


def test_wait_for_returns_once_the_kernels_asked_for_are_cached(lesson, cache):
    """The workers report each kernel they finish: a study waits for its own kernels only, and
    a later ``simulate`` loads ``run`` from the cache, compiling nothing (numba's counters in a
    fresh process: one hit, no miss); the kernel records ``phi`` itself, so nothing calls
    ``regressor_samples`` and the worker did not compile it (no hit, no miss)."""
    designs = _designs(lesson, 0.738)
    sources = [kernel_source_for(d) for d in designs]
    handle = pc.precompile(designs, jobs=1)  # one worker, in this order
    handle.wait_for(designs[:1])
    assert pc.is_cached(sources[0])
    assert sources[0].digest in handle._done
    handle.wait_for(designs[:1])  # already reported: returns at once
    assert handle.wait() is True
    handle.wait_for(designs)  # after wait(): nothing left to read
    short = {"simulation.t_final": 1.0, "command.r": "0.738*sin(t)"}
    counts, final = _fresh_simulate(short)
    assert counts == {"run": [1, 0], "regressor_samples": [0, 0]}
    assert np.all(np.isfinite(final))


def test_nothing_starts_when_everything_is_cached_or_jobs_is_zero(lesson, cache):
    designs = _designs(lesson, 0.732)
    assert pc.precompile(designs, jobs=0).digests == ()
    assert pc.precompile(designs[:1], jobs=1).wait()
    again = pc.precompile(designs[:1] * 3, jobs=4)
    assert again.digests == () and again.wait() is True


def test_kernels_compiled_here_are_not_handed_to_workers(lesson, cache):
    designs = _designs(lesson, 0.734)
    sources = [kernel_source_for(d) for d in designs]
    handle = pc.precompile(designs * 2, jobs=1, compiled_here=designs[:1])
    assert handle.digests == (sources[1].digest,)
    assert handle.wait() is True
    assert pc.is_cached(sources[1]) and not pc.is_cached(sources[0])


def test_a_failed_worker_only_means_compiling_here(lesson, cache, monkeypatch):
    design = _designs(lesson, 0.733)[0]
    python = sys.executable
    monkeypatch.setattr(pc.sys, "executable", "/bin/false")
    handle = pc.precompile([design], jobs=1)
    assert handle.digests and handle.wait() is False
    source = kernel_source_for(design)
    assert not pc.is_cached(source)
    final_here = run_raw(design).z[-1].tolist()
    # Compiled in this process (numba's counters: one miss, no hit) and saved to the cache ...
    stats = kernel_for(design).run.stats
    assert (sum(stats.cache_hits.values()), sum(stats.cache_misses.values())) == (0, 1)
    assert pc.is_cached(source)
    # ... where a fresh process loads it and computes the same numbers, bit for bit.
    monkeypatch.setattr(pc.sys, "executable", python)
    short = {"simulation.t_final": 1.0, "command.r": "0.733*sin(t)"}
    ((hits, misses, final),) = _probe([short])
    assert (hits, misses) == (1, 0)
    assert final == final_here
    assert np.all(np.isfinite(final))


NUMBA_CACHE_PROBE = textwrap.dedent(
    """
    import json, os
    from pathlib import Path
    import mrac_analysis as ma
    from mrac_analysis.scenario import design_with
    from mrac_analysis.simulation import precompile as pc
    from mrac_analysis.simulation.codegen import kernel_path
    from mrac_analysis.simulation.run import kernel_source_for
    changes = {"simulation.t_final": 0.1, "command.r": "0.737*sin(t)"}
    design = design_with(ma.load_scenario(), changes)
    source = kernel_source_for(design)
    before = pc.is_cached(source)
    ma.simulate(design)
    stem = kernel_path(source).stem
    print(json.dumps({
        "before": before,
        "after": pc.is_cached(source),
        "started": list(pc.precompile([design], jobs=1).digests),
        "in_numba_dir": len(list(Path(os.environ["NUMBA_CACHE_DIR"]).rglob(stem + ".run-*.nbi"))),
        "beside": len(list(kernel_path(source).parent.rglob(stem + ".run-*.nbi"))),
    }))
    """
)


def test_a_kernel_cached_under_numba_cache_dir_is_seen_as_cached(cache, tmp_path):
    """With ``NUMBA_CACHE_DIR`` numba keeps the index there, not in ``__pycache__`` beside the
    kernel: a compiled kernel must count as cached there, so no worker is started for it."""
    numba_dir = tmp_path / "numba-cache"
    done = subprocess.run(
        [sys.executable, "-c", NUMBA_CACHE_PROBE],
        capture_output=True,
        text=True,
        timeout=SUBPROCESS_SECONDS,
        check=True,
        env={**os.environ, "MRAC_ANALYSIS_CACHE": str(cache), "NUMBA_CACHE_DIR": str(numba_dir)},
    )
    seen = json.loads(done.stdout)
    assert seen == {
        "before": False,
        "after": True,
        "started": [],
        "in_numba_dir": 1,
        "beside": 0,
    }


def test_no_interpreter_to_start_means_compiling_here(lesson, cache, monkeypatch):
    design = _designs(lesson, 0.736)[0]
    monkeypatch.setattr(pc.sys, "executable", str(cache / "no-such-python"))
    handle = pc.precompile([design], jobs=1)
    assert handle.wait() is True  # nothing was started, so nothing failed
    assert not pc.is_cached(kernel_source_for(design))


def test_leaving_with_an_error_stops_the_workers(lesson, cache):
    designs = _designs(lesson, 0.734)
    start = time.monotonic()
    with pytest.raises(KeyboardInterrupt), pc.precompile(designs, jobs=2) as handle:
        workers = list(handle._workers)
        raise KeyboardInterrupt
    assert all(w.poll() is not None for w in workers)
    assert time.monotonic() - start < 30  # a guard against waiting for the compiles


def test_the_jobs_variable_is_read_and_checked(monkeypatch):
    monkeypatch.setenv("MRAC_ANALYSIS_COMPILE_JOBS", "3")
    assert pc._default_jobs() == 3
    monkeypatch.setenv("MRAC_ANALYSIS_COMPILE_JOBS", "0")
    assert pc._default_jobs() == 0
    monkeypatch.setenv("MRAC_ANALYSIS_COMPILE_JOBS", "many")
    with pytest.raises(ValueError, match="MRAC_ANALYSIS_COMPILE_JOBS: expected a whole number"):
        pc._default_jobs()
    monkeypatch.delenv("MRAC_ANALYSIS_COMPILE_JOBS")
    assert pc._default_jobs() == (os.cpu_count() or 1)


def test_a_script_without_a_main_guard_runs_once(tmp_path, cache):
    """multiprocessing's spawn would re-run this script in every worker; plain subprocesses
    do not."""
    script = tmp_path / "study.py"
    script.write_text(
        textwrap.dedent(
            """
            import mrac_analysis as ma
            from mrac_analysis.scenario import design_with
            from mrac_analysis.simulation.precompile import precompile
            lesson = ma.load_scenario()
            design = design_with(lesson, {"simulation.t_final": 1.0, "command.r": "0.735*sin(t)"})
            print("ran", precompile([design], jobs=1).wait())
            """
        )
    )
    done = subprocess.run(
        [sys.executable, str(script)],
        capture_output=True,
        text=True,
        timeout=SUBPROCESS_SECONDS,
        env={**os.environ, "MRAC_ANALYSIS_CACHE": str(cache)},
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.splitlines() == ["ran True"]
    assert "Traceback" not in done.stderr


def test_a_kernel_that_does_not_record_phi_gets_regressor_samples_compiled(lesson, cache):
    """The sampled estimator does not record ``phi`` (``K_RECORD_PHI`` is off), so its
    trajectory replays it through ``regressor_samples``: the worker compiles that entry too, and
    a fresh process's ``simulate`` loads both from the cache (one hit, no miss each)."""
    edits = {
        "simulation.t_final": 1.0,
        "command.r": "0.741*sin(t)",
        "simulation.method": "sampled",
        "simulation.sample_period": 0.002,
    }
    handle = pc.precompile([design_with(lesson, edits)], jobs=1)
    assert handle.wait() is True
    counts, final = _fresh_simulate(edits)
    assert counts == {"run": [1, 0], "regressor_samples": [1, 0]}
    assert np.all(np.isfinite(final))
