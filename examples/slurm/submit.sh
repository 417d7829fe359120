#!/bin/bash
# Submits a Trabecula print sharded over N Slurm tasks: the four steps of slice.sbatch, each
# depending on the one before (afterok), and prints the merge job's id.
#
#   SHARDS=/shared/part-shards examples/slurm/submit.sh 16 part.obj part-slices \
#       --foam-modulus 0.02 -- --sl1 part.sl1
#
# Options before `--` are the slicer's (every shard gets them); after it, merge's. Set
# SBATCH_ARGS for options every job gets (e.g. "--cpus-per-task=8 --partition=cpu"), and
# WAIT=1 to return only when the merge has ended (its exit status is then this script's).
set -euo pipefail
N="${1:?give the shard count N}"; MODEL="${2:?give the model}"; OUT="${3:?give the output directory}"
shift 3
SLICE=(); MERGE=()
while [ $# -gt 0 ] && [ "$1" != "--" ]; do SLICE+=("$1"); shift; done
[ $# -gt 0 ] && shift
MERGE=("$@")
HERE="$(cd "$(dirname "$0")" && pwd)"
# The finish step renders the SVGs merge is asked to copy.
FINISH=()
for a in "${MERGE[@]}"; do [ "$a" = --svg ] && FINISH+=(--svg); done
read -r -a EXTRA <<< "${SBATCH_ARGS:-}"
# A job whose dependency failed is cancelled, not left pending for ever.
sub() { local id; id=$(sbatch --parsable --kill-on-invalid-dep=yes "${EXTRA[@]}" "$@"); echo "${id%%;*}"; }
A=$(sub --array="0-$((N - 1))" "$HERE/slice.sbatch" shard "$MODEL" "${SLICE[@]}")
B=$(sub --dependency="afterok:$A" "$HERE/slice.sbatch" decide "$N")
C=$(sub --dependency="afterok:$B" --array="0-$((N - 1))" "$HERE/slice.sbatch" finish "${FINISH[@]}")
if [ "${WAIT:-0}" = 1 ]; then
    sub --wait --dependency="afterok:$C" "$HERE/slice.sbatch" merge "$N" "$OUT" "${MERGE[@]}"
else
    sub --dependency="afterok:$C" "$HERE/slice.sbatch" merge "$N" "$OUT" "${MERGE[@]}"
fi
