#!/usr/bin/env bash
# Joins the shards of a drillprobe sweep (scripts/slurm/sweep.sbatch) into one run folder
# under RUN_ROOT, the tables a single-machine run gives. Refuses (exit 1) a set that misses a
# shard or holds an unfinished one without its rerun, naming the shards to rerun.
#
#   sbatch --dependency=afterany:ARRAY_JOB scripts/slurm/merge.sbatch RUN_ROOT
#SBATCH --job-name=drillprobe-merge
#SBATCH --cpus-per-task=1
#SBATCH --output=drillprobe-merge-%j.out
set -euo pipefail
root=${1:?usage: sbatch $0 RUN_ROOT}
shopt -s nullglob
shards=("$root"/shards/*/*/)
if [ ${#shards[@]} -eq 0 ]; then
  echo "merge: no shard folders under $root/shards" >&2
  exit 1
fi
exec "${DRILLPROBE:-drillprobe}" merge "${shards[@]}" --out "$root"
