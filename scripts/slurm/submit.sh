#!/usr/bin/env bash
# Submits a drillprobe sweep as a Slurm job array of N shards and a merge job that runs after
# every task has ended (afterany: the merge itself names a shard that failed).
#
#   scripts/slurm/submit.sh STUDY RUN_ROOT N [drillprobe run options]
#
# Prints the array's and the merge's job ids. A failed task K: `sbatch --array=K
# scripts/slurm/sweep.sbatch STUDY RUN_ROOT N`, then `sbatch scripts/slurm/merge.sbatch RUN_ROOT`.
set -euo pipefail
if [ $# -lt 3 ]; then
  echo "usage: $0 STUDY RUN_ROOT N [drillprobe run options]" >&2
  exit 2
fi
here=$(cd "$(dirname "$0")" && pwd)
study=$1 root=$2 n=$3
shift 3
mkdir -p "$root/logs"
array=$(sbatch --parsable --array=1-"$n" --output="$root/logs/sweep-%A_%a.out" \
  "$here/sweep.sbatch" "$study" "$root" "$n" "$@")
merge=$(sbatch --parsable --dependency=afterany:"$array" --output="$root/logs/merge-%j.out" \
  "$here/merge.sbatch" "$root")
echo "array $array merge $merge"
