#!/bin/bash
# The grid refitted to clusters against the homogeneous design grid, on saved states of a
# run (copies of its DIR/checkpoint.inflight.postcard taken as it goes): for each state and
# each of its two trajectories, `usf bench md --state` with and without --fixed-grid, 5 s
# each, ROUNDS times; one JSON line per run, with its round.
#
#   scripts/bench-refit.sh ROUNDS STATE...      (usf from the PATH, or USF=path/to/usf)
set -euo pipefail
usf=${USF:-usf}
rounds=${1:?usage: bench-refit.sh ROUNDS STATE...}
shift
for r in $(seq 1 "$rounds"); do
  for f in "$@"; do
    for t in 0:0 0:1; do
      for g in "" "--fixed-grid"; do
        # A trajectory the state does not hold (one finished, or one of a 1-trajectory
        # file) is skipped, with usf's line on stderr.
        # shellcheck disable=SC2086 # $g is one flag or none
        line=$("$usf" bench md --state "$f" --trajectory "$t" --seconds 5 $g) || continue
        echo "${line/#\{/\{\"round\":$r,}"
      done
    done
  done
done
