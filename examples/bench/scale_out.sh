#!/bin/bash
# The figures of BENCHMARKS "Sharded runs in four steps", back to back: the slicer before and
# after (before_after.sh: one process, three shards + merge), then the four steps at N = 4
# and 8 on spot, at the default and at 0.025 mm pixels (shards.sh).
#   examples/bench/scale_out.sh OLD_SLICER NEW_SLICER
set -eu
cd "$(dirname "$0")/../.."
OLD="$1"; NEW="$2"
echo "== before_after"; date
examples/bench/before_after.sh "$OLD" "$NEW"
for n in 4 8; do echo "== spot default, N=$n"; date; examples/bench/shards.sh "$NEW" $n assets/spot.obj; done
for n in 4 8; do echo "== spot 0.025 mm pixels, N=$n"; date; examples/bench/shards.sh "$NEW" $n assets/spot.obj --pixel-size 0.025; done
date
