"""Sweeps on Dask (issue 16): a worker killed mid-sweep loses and repeats nothing, a sweep
streamed from the cluster is the local file, and a scheduler file is an address."""

from __future__ import annotations

import json
import os
import signal
import time

import pytest

from mrac_analysis.cli import main
from mrac_analysis.scenario import design_with
from mrac_analysis.sweep import sweep
from tests.guards import hang_guard

SWEEP = {
    "vary": {"plant.parameters.theta1": "normal(1.2, 0.3)", "adaptation.gamma": "uniform(1, 50)"},
    "runs": 40,
    "seed": 9,
}


@pytest.fixture(scope="module")
def distributed():
    return pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def short(lesson):
    return design_with(lesson, {"simulation.t_final": 5.0})


@pytest.fixture(scope="module")
def local_csv(short):
    return sweep(short, **SWEEP, jobs=1).to_csv()


def _cluster(distributed, processes):
    return distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=processes,
        host="127.0.0.1",
        protocol="tcp://",
        dashboard_address=None,
    )


@pytest.mark.slow
def test_a_worker_killed_mid_sweep_loses_and_repeats_nothing(
    short, local_csv, tmp_path, distributed
):
    """SIGKILL to a worker process holding tasks, from the first progress report: Dask runs
    its tasks again elsewhere (its nanny restarts it), and every chunk is written once."""
    out = tmp_path / "dask.csv"
    reports: list[int] = []
    killed: list[int] = []
    with hang_guard(), _cluster(distributed, processes=True) as cluster:
        watcher = distributed.Client(cluster, set_as_default=False)
        try:

            def progress(done: int, total: int) -> None:
                reports.append(done)
                if done == 0 or killed:
                    return
                # A worker running tasks, else one holding results not yet gathered; at a
                # moment with neither (between two submissions), try at the next report.
                busy = [w for w, keys in watcher.processing().items() if keys]
                if not busy:
                    busy = [w for w, keys in watcher.has_what().items() if keys]
                if not busy:
                    return
                pid = watcher.run(os.getpid, workers=busy[:1])[busy[0]]
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)

            table = sweep(
                short,
                **SWEEP,
                scheduler=cluster.scheduler_address,
                chunk_size=2,
                progress=progress,
                out=out,
                keep_rows=False,
            )
        finally:
            watcher.close()
    assert killed, "no worker was killed"
    assert out.read_text() == local_csv  # nothing lost, nothing written twice
    assert table.meta["runs"] == 40 and table.meta["ok"] == 40
    # Progress counts each chunk once: it rises by 2 runs a report up to the total.
    assert reports == list(range(0, 41, 2))


def test_a_dask_sweep_streams_the_local_file(short, local_csv, tmp_path, distributed):
    with hang_guard(), _cluster(distributed, processes=False) as cluster:
        scheduler_file = tmp_path / "scheduler.json"
        # What `dask scheduler --scheduler-file` writes, reduced to the field clients read.
        scheduler_file.write_text(json.dumps({"address": cluster.scheduler_address}))
        out = tmp_path / "runs.csv"
        argv = ["sweep", "--grid", "simulation.t_final=5.0", "--quiet"]
        argv += ["--vary", "plant.parameters.theta1=normal(1.2,0.3)"]
        argv += ["--vary", "adaptation.gamma=uniform(1,50)", "--runs", "40", "--seed", "9"]
        assert main([*argv, "--scheduler", str(scheduler_file), "--out", str(out)]) == 0
    expected = local_csv.splitlines()
    lines = out.read_text().splitlines()
    # The CLI's grid adds the t_final column first; the rest of every row is the API's.
    assert [line.split(",", 1)[1] for line in lines] == expected
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs.csv", "scheduler.json"]


def test_a_missing_scheduler_file_is_not_an_address(capsys, tmp_path):
    missing = tmp_path / "scheduler.json"
    assert main(["sweep", "--grid", "adaptation.gamma=1", "--scheduler", str(missing)]) == 2
    assert "is not a scheduler address such as tcp://host:8786" in capsys.readouterr().err


# --- moved from test_sweep.py: results and connection errors ----------------------------------

DASK_SWEEP = {
    "grid": {"plant.initial_state[1]": [-0.3, 0.5]},
    "vary": {"plant.parameters.theta1": "normal(1.2, 0.3)", "adaptation.gamma": "uniform(1, 50)"},
    "runs": 5,
    "seed": 3,
}


@pytest.fixture(scope="module")
def short_2s(lesson):
    return design_with(lesson, {"simulation.t_final": 2.0})


@pytest.fixture(scope="module")
def local_table(short_2s):
    return sweep(short_2s, **DASK_SWEEP, jobs=2)


@pytest.mark.parametrize("processes", [False, True], ids=["threads", "processes"])
def test_dask_results_equal_local_whatever_the_chunks(
    short_2s, local_table, processes, distributed
):
    with _cluster(distributed, processes) as cluster:
        for chunk_size in (1, 3, None):
            table = sweep(
                short_2s, **DASK_SWEEP, scheduler=cluster.scheduler_address, chunk_size=chunk_size
            )
            assert table.to_csv() == local_table.to_csv()


def test_unreachable_scheduler_fails_fast_naming_it(short_2s, distributed):
    start = time.monotonic()
    with pytest.raises(ConnectionError, match=r"tcp://127\.0\.0\.1:9 within 1 s"):
        sweep(short_2s, grid={"adaptation.gamma": [1.0]}, scheduler="tcp://127.0.0.1:9", timeout=1)
    # A hang guard, not a speed claim: the 1 s connect timeout must not turn into minutes.
    assert time.monotonic() - start < 60
