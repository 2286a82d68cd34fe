"""The cluster recipe of docs/distributed.md (issue 16), tested with what is installed.

Proves: ``docs/cluster/jobqueue.yaml`` is valid YAML that Dask's configuration merges, uses only
the option names of dask-jobqueue >= 0.8 (listed here from its documented ``jobqueue.yaml``; the
package is not installed) and a real ``distributed`` option, gives each worker one thread and
exports the kernel cache; ``sweep_on_cluster.py`` runs end to end with a stand-in
``dask_jobqueue`` whose cluster reads that configuration and starts local workers; the sweep
command of ``sweep.sbatch`` runs as written against a scheduler file. Does not prove: that
SLURM or PBS accept the job scripts, that a given dask-jobqueue version accepts every value,
nor anything about the network or shared filesystem of a real cluster.
"""

from __future__ import annotations

import importlib.util
import shlex
import shutil
import subprocess
import sys
import types
from pathlib import Path

import pytest

from mrac_analysis.cli import main
from mrac_analysis.scenario import load_scenario
from mrac_analysis.sweep import sweep
from tests.guards import hang_guard

CLUSTER = Path(__file__).resolve().parents[1] / "docs" / "cluster"

# The per-cluster options of dask-jobqueue >= 0.8 (its jobqueue.yaml, SLURM and PBS sections).
COMMON = {
    "name", "cores", "memory", "processes", "python", "interface", "death-timeout",
    "local-directory", "shared-temp-directory", "worker-command", "worker-extra-args",
    "shebang", "queue", "account", "walltime", "env-extra", "job-script-prologue",
    "job-extra", "job-extra-directives", "job-directives-skip", "log-directory",
    "scheduler-options", "submit-command-extra", "cancel-command-extra",
}  # fmt: skip
KNOWN = {"slurm": COMMON | {"job-cpu", "job-mem"}, "pbs": COMMON | {"resource-spec"}}
DEPRECATED = {"env-extra", "job-extra", "extra"}  # renamed in dask-jobqueue 0.8


def _dotted(tree: dict, prefix: str = "") -> dict:
    """A configuration file's leaves as the dotted keys ``dask.config.set`` merges one by one
    (setting a whole top-level mapping would replace Dask's defaults under it)."""
    leaves: dict = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            leaves.update(_dotted(value, f"{prefix}{key}."))
        else:
            leaves[f"{prefix}{key}"] = value
    return leaves


@pytest.fixture(scope="module")
def dask_config():
    dask = pytest.importorskip("dask")
    yaml = pytest.importorskip("yaml")
    loaded = yaml.safe_load((CLUSTER / "jobqueue.yaml").read_text())
    return dask, _dotted(loaded)


def test_the_jobqueue_config_is_what_dask_jobqueue_reads(dask_config):
    dask, loaded = dask_config
    pytest.importorskip("distributed")
    # A real option of the installed distributed, merged like any Dask configuration file.
    assert "allowed-failures" in dask.config.get("distributed.scheduler")
    with dask.config.set(loaded):
        assert dask.config.get("distributed.scheduler.allowed-failures") == 3
        for system in ("slurm", "pbs"):
            options = dask.config.get(f"jobqueue.{system}")
            assert set(options) <= KNOWN[system], set(options) - KNOWN[system]
            assert not set(options) & DEPRECATED
            assert options["cores"] % options["processes"] == 0
            assert options["cores"] // options["processes"] == 1  # one thread per worker
            prologue = "\n".join(options["job-script-prologue"])
            assert "export MRAC_ANALYSIS_CACHE=" in prologue
            assert "NUMBA_NUM_THREADS=1" in prologue


class _StandInCluster:
    """dask_jobqueue's cluster reduced to what the script uses, on local worker threads."""

    def __init__(self, system: str) -> None:
        import dask.config
        import distributed

        self.options = dask.config.get(f"jobqueue.{system}")  # as dask-jobqueue reads it
        self._cluster = distributed.LocalCluster(
            n_workers=0,
            processes=False,
            threads_per_worker=self.options["cores"] // self.options["processes"],
            host="127.0.0.1",
            protocol="tcp://",
            dashboard_address=None,
        )
        self.scheduler_address = self._cluster.scheduler_address

    def scale(self, jobs: int) -> None:
        self._cluster.scale(jobs)  # one worker per job here, `processes` on a real cluster

    def job_script(self) -> str:
        return "\n".join(["#!/usr/bin/env bash", *self.options["job-script-prologue"]])

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._cluster.close()


def test_the_launch_script_runs_the_sweep(dask_config, tmp_path, monkeypatch, capsys):
    dask, loaded = dask_config
    pytest.importorskip("distributed")
    stand_in = types.ModuleType("dask_jobqueue")
    stand_in.SLURMCluster = lambda: _StandInCluster("slurm")  # type: ignore[attr-defined]
    stand_in.PBSCluster = lambda: _StandInCluster("pbs")  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "dask_jobqueue", stand_in)
    spec = importlib.util.spec_from_file_location(
        "sweep_on_cluster", CLUSTER / "sweep_on_cluster.py"
    )
    assert spec is not None and spec.loader is not None
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    out = tmp_path / "mc.csv"
    with hang_guard(), dask.config.set(loaded):
        assert (
            script.main(["pbs", "--jobs", "2", "--runs", "6", "--seed", "3", "--out", str(out)])
            == 0
        )
    assert "export MRAC_ANALYSIS_CACHE=" in capsys.readouterr().out
    expected = sweep(
        load_scenario("lesson-18-2"),
        vary={"plant.parameters.theta1": "normal(1.2, 0.2)", "adaptation.gamma": "uniform(2, 20)"},
        runs=6,
        seed=3,
        jobs=1,
    )
    assert out.read_text() == expected.to_csv()


def _sweep_command(script: str) -> list[str]:
    text = script.replace("\\\n", " ")
    line = next(line for line in text.splitlines() if line.lstrip().startswith("mrac-analysis"))
    return shlex.split(line)[1:]


def test_the_batch_script_sweep_command_runs_as_written(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    script = (CLUSTER / "sweep.sbatch").read_text()
    if shutil.which("bash"):
        subprocess.run(["bash", "-n", str(CLUSTER / "sweep.sbatch")], check=True)
    argv = _sweep_command(script)
    assert argv[0] == "sweep" and "--resume" in argv
    with (
        hang_guard(),
        distributed.LocalCluster(
            n_workers=1,
            processes=False,
            host="127.0.0.1",
            protocol="tcp://",
            dashboard_address=None,
        ) as cluster,
    ):
        scheduler_file = tmp_path / "scheduler-1.json"
        with distributed.Client(cluster, set_as_default=False) as client:
            client.write_scheduler_file(str(scheduler_file))
        small = [
            {
                "$SCHEDULER_FILE": str(scheduler_file),
                "1000000": "4",
                "mc.csv": str(tmp_path / "mc.csv"),
            }.get(a, a)
            for a in argv
        ]
        assert main([*small, "--quiet"]) == 0
    assert "4 runs, 4 ok, 0 non-finite" in capsys.readouterr().out
