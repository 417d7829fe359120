#!/bin/bash
# One step of a Trabecula print sharded over Slurm (docs/sharding.md). `submit.sh` submits
# all four with their dependencies; by hand:
#
#   A=$(sbatch --parsable --array=0-15 slice.sbatch shard part.obj --foam-modulus 0.02)
#   B=$(sbatch --parsable --dependency=afterok:$A slice.sbatch decide 16)
#   C=$(sbatch --parsable --dependency=afterok:$B --array=0-15 slice.sbatch finish)
#   sbatch --dependency=afterok:$C slice.sbatch merge 16 part-slices --sl1 part.sl1
#
# 1. shard (array): each task evaluates its share of the layers (`--shard K/N`, K the task's
#    index) and writes them raw with their summaries to $SHARDS/raw-K.
# 2. decide (one task, serial, seconds): what holds every layer, from the summaries only.
# 3. finish (array, the same N): each task renders its final slices to $SHARDS/finished-K.
# 4. merge (one task): checks every file's hash and collects the stack and the archive.
#
# Every task must see the same model file and options (the shards carry a hash of both, and
# the later steps refuse shards of different runs). SHARDS is a directory all nodes share.
#SBATCH --job-name=trabecula
#SBATCH --cpus-per-task=16
#SBATCH --mem=8G
#SBATCH --output=trabecula-%A_%a.log
set -euo pipefail
SLICER="${SLICER:-slicer}"
SHARDS="${SHARDS:-shards}"
STEP="${1:?give the step: shard MODEL [options] | decide N | finish [options] | merge N OUT [options]}"
shift
index() {
    : "${SLURM_ARRAY_TASK_ID:?the $STEP step runs as an array job (sbatch --array=0-N)}"
    echo $(( SLURM_ARRAY_TASK_ID - ${SLURM_ARRAY_TASK_MIN:-0} ))
}
count() {
    # Slurm sets SLURM_ARRAY_TASK_COUNT for arrays; fall back on MAX - MIN + 1.
    echo "${SLURM_ARRAY_TASK_COUNT:-$(( ${SLURM_ARRAY_TASK_MAX:?} - ${SLURM_ARRAY_TASK_MIN:-0} + 1 ))}"
}
# The N shards' directories of a step, by name (not a glob: an earlier run's may be there).
shards() {
    for k in $(seq 0 $(( $2 - 1 ))); do printf '%s\n' "$SHARDS/$1-$k"; done
}
case "$STEP" in
    shard)
        MODEL="${1:?give the model}"; shift
        mkdir -p "$SHARDS"
        K=$(index); N=$(count)
        exec "$SLICER" "$MODEL" "$@" --shard "$K/$N" -q -o "$SHARDS/raw-$K" ;;
    decide)
        N="${1:?give the shard count}"
        exec "$SLICER" decide $(shards raw "$N") -q -o "$SHARDS/decisions.json" ;;
    finish)
        K=$(index)
        exec "$SLICER" finish "$SHARDS/raw-$K" -d "$SHARDS/decisions.json" -q "$@" \
            -o "$SHARDS/finished-$K" ;;
    merge)
        N="${1:?give the shard count}"; OUT="${2:?give the output directory}"; shift 2
        exec "$SLICER" merge $(shards finished "$N") -q -o "$OUT" "$@" ;;
    *)
        echo "unknown step $STEP: shard, decide, finish or merge" >&2; exit 2 ;;
esac
