#!/usr/bin/env bash
# One shard of a drillprobe sweep as one task of a Slurm job array.
#
#   sbatch --array=1-N scripts/slurm/sweep.sbatch STUDY RUN_ROOT N
#
# Task K runs `drillprobe run STUDY --shard K/N --out RUN_ROOT/shards` (cases i with
# i mod N = K - 1); RUN_ROOT is a folder every node sees. A failed or killed task is rerun by
# its index alone (`sbatch --array=K ...`); `merge.sbatch` then joins the shards (it refuses a
# set that misses a shard and names it). DRILLPROBE: the binary (default: `drillprobe` on PATH).
# Extra arguments after N go to `drillprobe run` (e.g. --quick).
#SBATCH --job-name=drillprobe-sweep
#SBATCH --cpus-per-task=2
#SBATCH --output=drillprobe-sweep-%A_%a.out
set -euo pipefail
if [ $# -lt 3 ]; then
  echo "usage: sbatch --array=1-N $0 STUDY RUN_ROOT N [drillprobe run options]" >&2
  exit 2
fi
study=$1 root=$2 n=$3
shift 3
k=${SLURM_ARRAY_TASK_ID:?not a job array task: submit with sbatch --array=1-$n}
mkdir -p "$root/shards"
# exec: Slurm's stop signal (scancel, the time limit) reaches drillprobe, which marks its run
# folder `interrupted` before it exits
exec "${DRILLPROBE:-drillprobe}" run "$study" --shard "$k/$n" --out "$root/shards" "$@"
