#!/bin/bash
# Two builds of the slicer side by side: the default spot job in one process, and as three
# shards + `slicer merge`, alternated, twice; checks that the merged stack is the one-process
# stack and that both builds give the same bytes.
# Usage: examples/bench/before_after.sh OLD_SLICER NEW_SLICER
set -u
cd "$(dirname "$0")/../.."
declare -A BIN=([before]=$1 [after]=$2)
t() { local s=$(date +%s.%N); "$@" >/dev/null 2>&1 || echo "FAILED: $*" >&2; echo "$(date +%s.%N) - $s" | bc; }
for r in 1 2; do
    for b in before after; do
        d=/tmp/bm_$b; rm -rf "$d"; mkdir -p "$d"
        one=$(t "${BIN[$b]}" assets/spot.obj -q -o "$d/one")
        shards=""
        for k in 0 1 2; do shards+="$(t "${BIN[$b]}" assets/spot.obj -q --shard $k/3 -o "$d/s$k") "; done
        mg=$(t "${BIN[$b]}" merge "$d/s0" "$d/s1" "$d/s2" -q -o "$d/merged")
        echo "round $r $b: one process $one s; shards ${shards}s; merge $mg s (load $(cut -d' ' -f1 /proc/loadavg))"
        diff -r -x run.json "$d/one" "$d/merged" >/dev/null && echo "  merged = one process"
    done
done
diff -r -x run.json /tmp/bm_before/one /tmp/bm_after/one >/dev/null && echo "before = after"
