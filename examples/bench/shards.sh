#!/bin/bash
# Times a sharded run against one process, step by step (BENCHMARKS.md "Sharded runs in four
# steps"): each shard of step 1 one after another (as N machines would run them at once),
# decide, each finish, merge; prints each step's seconds and the critical path (slowest
# shard + decide + slowest finish + merge) beside one process, and checks the bytes.
#
#   examples/bench/shards.sh SLICER N MODEL [options]
set -euo pipefail
S="$(realpath "$1")"; N="$2"; M="$(realpath "$3")"; shift 3
w=$(mktemp -d); cd "$w"
t() { local t0; t0=$(date +%s.%N); "$@" >/dev/null 2>&1; echo "$(date +%s.%N) - $t0" | bc; }
one=$(t "$S" "$M" "$@" -q -o one)
a=(); c=()
for k in $(seq 0 $((N - 1))); do a+=("$(t "$S" "$M" "$@" --shard "$k/$N" -q -o "raw-$k")"); done
b=$(t "$S" decide raw-* -q -o decisions.json)
for k in $(seq 0 $((N - 1))); do c+=("$(t "$S" finish "raw-$k" -d decisions.json -q -o "fin-$k")"); done
m=$(t "$S" merge fin-* -q -o merged)
diff -r --exclude run.json one merged >/dev/null && same=yes || same=NO
max() { printf '%s\n' "$@" | sort -g | tail -1; }
crit=$(echo "$(max "${a[@]}") + $b + $(max "${c[@]}") + $m" | bc)
summ=$(du -cb raw-*/summary.json raw-*/masks.bin 2>/dev/null | tail -1 | cut -f1)
printf 'one process %.2f s | shards %s | decide %.2f s | finish %s | merge %.2f s\n' \
    "$one" "$(printf '%.2f ' "${a[@]}")" "$b" "$(printf '%.2f ' "${c[@]}")" "$m"
printf 'serial (decide + merge) %.1f %% of one process; critical path %.2f s = %.2f x one process / %d; summaries %.1f MB; bytes equal: %s\n' \
    "$(echo "100 * ($b + $m) / $one" | bc -l)" "$crit" "$(echo "$crit * $N / $one" | bc -l)" "$N" \
    "$(echo "$summ / 1000000" | bc -l)" "$same"
rm -rf "$w"
