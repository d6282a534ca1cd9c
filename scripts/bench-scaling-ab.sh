#!/usr/bin/env bash
# Two builds of usf against each other on MD's cost per collision against N: for each scene
# and particle number, ROUNDS rounds of `usf bench md --particles N --seconds SECONDS`, the
# two binaries interleaved within each round so that both see the machine's same hour. One
# JSON line per run, with "binary": A or B; the figures to compare are the ratios of the
# medians within one output. Each line names its host (`host`: CPU model, family, caches, the
# date and the commit).
#
#   scripts/bench-scaling-ab.sh OLD_USF NEW_USF [ROUNDS] [SECONDS] > ab.jsonl
set -euo pipefail
a=$1
b=$2
rounds=${3:-3}
seconds=${4:-3}
grep -m1 "model name" /proc/cpuinfo >&2 || true
run() {
  local label=$1 bin=$2 scene=$3 n=$4
  "$bin" bench md --scene "$scene" --particles "$n" --seconds "$seconds" |
    sed "s/^{/{\"binary\":\"$label\",/"
}
for pair in paper-2d:2000 paper-2d:20000 paper-2d:200000 hcs-2d:2000 hcs-2d:20000 \
  hcs-2d:200000 sheared-3d:4000 sheared-3d:40000 sheared-3d:400000 dilute-3d:4000 \
  dilute-3d:40000 dilute-3d:400000; do
  scene=${pair%%:*}
  n=${pair##*:}
  for _ in $(seq "$rounds"); do
    run A "$a" "$scene" "$n"
    run B "$b" "$scene" "$n"
  done
done
