#!/bin/bash
# Pilot workers inside one Slurm allocation: one `overtop worker` per task, each with the task's
# CPUs as solver threads. They leave when the queue has been empty for 10 minutes, or on SIGTERM
# at the end of the allocation (running jobs are handed back and rerun elsewhere).
#   OVERTOP_SERVER=http://lab-server:8080 OVERTOP_WORKER_TOKEN=… sbatch docker/slurm-workers.sbatch
#SBATCH --job-name=overtop-workers
#SBATCH --ntasks=8
#SBATCH --cpus-per-task=2
#SBATCH --time=04:00:00
#SBATCH --signal=TERM@120
set -euo pipefail
: "${OVERTOP_SERVER:?set OVERTOP_SERVER}"
: "${OVERTOP_WORKER_TOKEN:?set OVERTOP_WORKER_TOKEN}"
srun --kill-on-bad-exit=0 overtop worker --server "$OVERTOP_SERVER" --slots 1 \
    --threads-per-slot "${SLURM_CPUS_PER_TASK:-1}" --max-idle 600
