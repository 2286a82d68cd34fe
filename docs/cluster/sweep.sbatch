#!/usr/bin/env bash
# The same sweep without dask-jobqueue: one SLURM allocation runs the scheduler, the workers
# and the sweep; they meet through a scheduler file on the shared filesystem.
#   sbatch --nodes=4 --ntasks-per-node=8 docs/cluster/sweep.sbatch
#SBATCH --job-name=mrac-sweep
#SBATCH --time=02:00:00
#SBATCH --cpus-per-task=1
set -euo pipefail
source "$HOME/venvs/mrac/bin/activate"
export NUMBA_NUM_THREADS=1
SCHEDULER_FILE="$PWD/scheduler-$SLURM_JOB_ID.json"

# The scheduler on the first node, then one single-threaded worker per task; each worker's
# kernel cache is on its node's local disk ($TMPDIR), compiled there on first use.
srun --nodes=1 --ntasks=1 --exact dask scheduler --scheduler-file "$SCHEDULER_FILE" &
while [ ! -s "$SCHEDULER_FILE" ]; do sleep 1; done
srun --exact bash -c 'MRAC_ANALYSIS_CACHE="$TMPDIR/mrac_analysis-cache" exec dask worker \
    --scheduler-file "'"$SCHEDULER_FILE"'" --nthreads 1 --local-directory "$TMPDIR"' &

# --resume: a rerun of this script continues an interrupted sweep from mc.csv.partial.
mrac-analysis sweep --vary plant.parameters.theta1='normal(1.2,0.2)' \
    --vary adaptation.gamma='uniform(2,20)' --runs 1000000 --seed 0 \
    --scheduler "$SCHEDULER_FILE" --timeout 600 --out mc.csv --resume
