#!/usr/bin/env bash
# MD's cost per collision and memory per particle against the particle number, at the
# scenes' own densities (the box grows with N): `usf bench md --particles N` for the
# paper's sheared disks and their cooling state (2000 to 2 × 10⁶) and for spheres, sheared
# and elastic (4000 to 2 × 10⁶). One JSON line per (scene, N), the median of RUNS runs of
# SECONDS each (set-up and the first two collisions per particle are outside the timing;
# `setup_seconds` and `model_bytes_per_particle` report them; at 2 × 10⁶, one run). Run it
# on a quiet machine: the figures are ratios within one run. Each line names its host
# (`host`: CPU model, family, caches, the date and the commit).
#
#   scripts/bench-scaling.sh [RUNS] [SECONDS] > scaling.jsonl   (USF=path/to/usf)
set -euo pipefail
cd "$(dirname "$0")/.."
usf=${USF:-target/release/usf}
runs=${1:-3}
seconds=${2:-5}
grep -m1 "model name" /proc/cpuinfo >&2 || true
for scene in paper-2d hcs-2d; do
  for n in 2000 20000 200000 2000000; do
    r=$runs; [ "$n" -ge 2000000 ] && r=1
    "$usf" bench md --scene "$scene" --particles "$n" --runs "$r" --seconds "$seconds"
  done
done
for scene in sheared-3d dilute-3d; do
  for n in 4000 40000 400000 2000000; do
    r=$runs; [ "$n" -ge 2000000 ] && r=1
    "$usf" bench md --scene "$scene" --particles "$n" --runs "$r" --seconds "$seconds"
  done
done
