#!/usr/bin/env bash
# Run the command lines that `pmsim sweep --emit-jobs FILE` wrote as a Slurm
# job array: task N runs line N of FILE.
#
#   pmsim sweep --grid memory.photon_cache_kib=64,128,256 --out /shared/sweep --emit-jobs /shared/sweep/jobs.txt
#   sbatch --array=1-$(wc -l < /shared/sweep/jobs.txt) docs/slurm-sweep.sh /shared/sweep/jobs.txt
#   pmsim sweep --collect /shared/sweep          # once the array has finished
#
# The lines name the pmsim binary, the scene and the point folders by absolute
# path, so they must be on a filesystem every node sees. A run that fails
# writes nothing into its folder: `--collect` lists it as missing, and its
# error is in that task's slurm-*.out.
#SBATCH --job-name=pmsim-sweep
#SBATCH --cpus-per-task=1
#SBATCH --output=slurm-%A_%a.out
set -euo pipefail
jobs_file=${1:?usage: sbatch --array=1-N docs/slurm-sweep.sh JOBS_FILE}
task=${SLURM_ARRAY_TASK_ID:?not running as a Slurm array task (sbatch --array=1-N)}
line=$(sed -n "${task}p" "$jobs_file")
if [ -z "$line" ]; then
    echo "$jobs_file has no line $task" >&2
    exit 1
fi
exec bash -c "$line"
