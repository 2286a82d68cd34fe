# Dask configuration for `mrac-analysis sweep` on a SLURM or PBS cluster through dask-jobqueue
# (>= 0.8). Put it where Dask reads its configuration (~/.config/dask/jobqueue.yaml, or a
# directory named by $DASK_CONFIG) on the machine that runs sweep_on_cluster.py; each batch job
# then starts `processes` Dask workers of one thread each. See docs/distributed.md.
jobqueue:
  slurm:
    name: mrac-sweep
    cores: 8                # cores per job ...
    processes: 8            # ... one worker process each: a task runs one chunk on one thread
    memory: "16 GiB"        # per job; a worker holds a few chunks (tens of MiB)
    walltime: "02:00:00"
    queue: null             # your partition, e.g. "compute"
    account: null           # your project, if the site needs one
    interface: null         # e.g. "ib0" when the nodes talk over InfiniBand
    death-timeout: 120      # seconds a worker waits for a lost scheduler before it exits
    local-directory: "$TMPDIR"
    log-directory: "dask-logs"
    job-script-prologue:
      - "source $HOME/venvs/mrac/bin/activate"  # the environment the workers import from
      - "export MRAC_ANALYSIS_CACHE=$TMPDIR/mrac_analysis-cache"  # per node: see the docs
      - "export NUMBA_NUM_THREADS=1"
    job-extra-directives: []  # e.g. ["--constraint=skylake"] for same-CPU nodes

  pbs:
    name: mrac-sweep
    cores: 8
    processes: 8
    memory: "16 GiB"
    walltime: "02:00:00"
    queue: null
    account: null
    interface: null
    death-timeout: 120
    local-directory: "$TMPDIR"
    log-directory: "dask-logs"
    resource-spec: "select=1:ncpus=8:mem=16GB"
    job-script-prologue:
      - "source $HOME/venvs/mrac/bin/activate"
      - "export MRAC_ANALYSIS_CACHE=$TMPDIR/mrac_analysis-cache"
      - "export NUMBA_NUM_THREADS=1"
    job-extra-directives: []

distributed:
  scheduler:
    # A task whose worker dies is run again on another worker, up to this many deaths; then
    # the sweep stops with KilledWorker and `--resume` continues it from its partial file.
    allowed-failures: 3
