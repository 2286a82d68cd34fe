"""Run a sweep on a SLURM or PBS cluster through dask-jobqueue (see docs/distributed.md).

    python sweep_on_cluster.py slurm --jobs 4 --runs 100000 --out mc.csv

Starts a Dask scheduler here (a login node or a small batch job), asks the batch system for
``--jobs`` jobs of workers as configured in ``jobqueue.yaml`` (``jobqueue.slurm`` or
``jobqueue.pbs``), streams the sweep's rows to ``--out`` and resumes an interrupted sweep of the
same arguments from its partial file.
"""

from __future__ import annotations

import argparse

import dask.config

import mrac_analysis as ma
from mrac_analysis.sweep import sweep

CLUSTERS = {"slurm": "SLURMCluster", "pbs": "PBSCluster"}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("system", choices=sorted(CLUSTERS))
    parser.add_argument("--scenario", default="lesson-18-2")
    parser.add_argument("--jobs", type=int, default=2, help="batch jobs of workers")
    parser.add_argument("--runs", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="mc.csv")
    args = parser.parse_args(argv)

    import dask_jobqueue  # the workers need it too only if they start clusters themselves

    options = dask.config.get(f"jobqueue.{args.system}")  # fails early without the config
    cluster_class = getattr(dask_jobqueue, CLUSTERS[args.system])
    with cluster_class() as cluster:  # reads jobqueue.<system> from the Dask configuration
        cluster.scale(jobs=args.jobs)
        print(
            f"{options['processes'] * args.jobs} workers on {args.jobs} jobs: {cluster.job_script()}"
        )
        table = sweep(
            ma.load_scenario(args.scenario),
            vary={
                "plant.parameters.theta1": "normal(1.2, 0.2)",
                "adaptation.gamma": "uniform(2, 20)",
            },
            runs=args.runs,
            seed=args.seed,
            scheduler=cluster.scheduler_address,
            timeout=600.0,  # the batch system may take minutes to start the first worker
            out=args.out,
            resume=True,
            keep_rows=False,
        )
    print(f"{table.meta['runs']} runs, {table.meta['ok']} ok; saved to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
