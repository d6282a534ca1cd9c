#!/usr/bin/env bash
# Peak memory, open files and shared-memory segments of a run, sampled every 0.5 s from
# /proc: the coordinator's VmHWM (peak RSS), the largest worker VmHWM, the coordinator's
# open file descriptors, and the run's files in /dev/shm. Prints one line per 10% of the
# run's samples and the maxima at the end.
#
#   scripts/resources.sh CONFIG [--out DIR] [usf run options…]
set -euo pipefail
config="$1"; shift
usf="${USF:-$(dirname "$0")/../target/release/usf}"
out="$(mktemp -d)"
"$usf" run "$config" --out "$out" --quiet "$@" > "$out/stdout.txt" 2> "$out/stderr.txt" &
pid=$!
hwm() { awk '/VmHWM/ {print $2}' "/proc/$1/status" 2>/dev/null || echo 0; }
registry="/tmp/usf-$(id -u)/registry"
run=""
max_c=0; max_w=0; max_fd=0; max_shm=0; samples=0
start=$(date +%s.%N)
while kill -0 "$pid" 2>/dev/null; do
  if [ -z "$run" ]; then
    run=$(grep -l "\"pid\":$pid," "$registry"/*.json 2>/dev/null | head -1 | xargs -r basename -s .json || true)
  fi
  c=$(hwm "$pid"); [ "${c:-0}" -gt "$max_c" ] && max_c=$c
  for w in $(pgrep -P "$pid" || true); do
    v=$(hwm "$w"); [ "${v:-0}" -gt "$max_w" ] && max_w=$v
  done
  fd=$(ls "/proc/$pid/fd" 2>/dev/null | wc -l); [ "$fd" -gt "$max_fd" ] && max_fd=$fd
  if [ -n "$run" ]; then
    shm=$(ls /dev/shm | grep -c "^usf${run}_" || true); [ "$shm" -gt "$max_shm" ] && max_shm=$shm
  fi
  samples=$((samples + 1))
  if [ $((samples % 60)) -eq 0 ]; then
    printf 't=%5.0f s  coordinator peak RSS %6d kB  worker peak RSS %6d kB  coordinator fds %3d  shm files %3d\n' \
      "$(echo "$(date +%s.%N) - $start" | bc)" "$max_c" "$max_w" "$fd" "${shm:-0}"
  fi
  sleep 0.5
done
wait "$pid" || { echo "the run failed:"; cat "$out/stderr.txt"; exit 1; }
wall=$(echo "$(date +%s.%N) - $start" | bc)
left=$(ls /dev/shm | grep -c "^usf${run}_" || true)
printf 'wall %.0f s; peak RSS: coordinator %d kB, largest worker %d kB; coordinator fds at most %d; shm files of the run at most %d, %d left after it\n' \
  "$wall" "$max_c" "$max_w" "$max_fd" "$max_shm" "$left"
rm -rf "$out"
