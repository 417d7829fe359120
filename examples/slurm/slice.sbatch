#!/bin/bash
# A Trabecula print sharded over a Slurm job array: each array task slices its share of the
# layers (`--shard K/N`, K = the task's index), then one dependent job merges the shards.
#
#   sbatch --array=0-15 examples/slurm/slice.sbatch part.obj --foam-modulus 0.02
#   sbatch --dependency=afterok:<array job id> --wrap \
#       "slicer merge $SHARDS/shard-* -o part-slices --sl1 part.sl1"
#
# Every task must see the same model file and options (the shards carry a hash of both, and
# merge refuses shards of different runs). SHARDS is a directory all nodes share.
#SBATCH --job-name=trabecula-slice
#SBATCH --cpus-per-task=16
#SBATCH --mem=8G
#SBATCH --output=trabecula-%A_%a.log
set -euo pipefail
: "${SLURM_ARRAY_TASK_ID:?run as an array job (sbatch --array=0-N)}"
# Slurm sets SLURM_ARRAY_TASK_COUNT for arrays; fall back on MAX - MIN + 1.
COUNT="${SLURM_ARRAY_TASK_COUNT:-$(( ${SLURM_ARRAY_TASK_MAX:?} - ${SLURM_ARRAY_TASK_MIN:-0} + 1 ))}"
INDEX=$(( SLURM_ARRAY_TASK_ID - ${SLURM_ARRAY_TASK_MIN:-0} ))
SLICER="${SLICER:-slicer}"
SHARDS="${SHARDS:-shards}"
MODEL="$1"; shift
mkdir -p "$SHARDS"
exec "$SLICER" "$MODEL" "$@" --shard "$INDEX/$COUNT" -q -o "$SHARDS/shard-$INDEX"
