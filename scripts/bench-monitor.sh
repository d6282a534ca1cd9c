#!/usr/bin/env bash
# What watching costs: the paper's 9-α quick study (configs/quick.toml, 2 workers) run alone
# and with three monitors attached — two `usf monitor --json` into pipes and one full-screen
# view in a pseudo-terminal (util-linux `script`) — alternately, REPEATS times each. Prints
# each run's wall seconds and aggregator share, each monitor's CPU seconds per second of
# watching (from /proc), and the board's size.
#
#   scripts/bench-monitor.sh [REPEATS]       (about 8 min with the default 3)
set -euo pipefail
cd "$(dirname "$0")/.."
repeats="${1:-3}"
cargo build --release --quiet
dir="$(mktemp -d)"
trap 'rm -rf "$dir"' EXIT
# Workers re-exec the binary: a copy that a rebuild cannot replace mid-run.
usf="$dir/usf"
cp target/release/usf "$usf"
cpu() { # utime + stime of PID in seconds
  awk -v hz="$(getconf CLK_TCK)" '{ sub(/.*\) /, ""); print ($12 + $13) / hz }' "/proc/$1/stat"
}
for r in $(seq "$repeats"); do
  for watched in 0 3; do
    out="$dir/r$r-w$watched"
    "$usf" run configs/quick.toml --workers 2 --out "$out" --quiet > /dev/null &
    run=$!
    pids=()
    if [ "$watched" = 3 ]; then
      until "$usf" monitor quick --once > /dev/null 2>&1; do sleep 0.1; done
      start=$(date +%s.%N)
      "$usf" monitor quick --json > "$dir/board-$r.jsonl" & pids+=($!)
      "$usf" monitor quick --json > /dev/null & pids+=($!)
      # stdin held open and silent: the view reads no keys.
      sleep 100000 | script -q -c "stty rows 34 cols 100; exec $usf monitor quick" /dev/null > /dev/null 2>&1 &
      pids+=($!)
    fi
    samples=()
    if [ "$watched" = 3 ]; then
      # The view's own process: the child of `script` that runs usf.
      sleep 3
      view=$(pgrep -f "^$usf monitor quick$" | head -1)
      while kill -0 "$run" 2> /dev/null; do
        for p in "${pids[@]:0:2}" "$view"; do samples+=("$p:$(cpu "$p" 2> /dev/null || echo x)"); done
        sleep 1
      done
      stop=$(date +%s.%N)
      last=("${samples[@]: -3}")
    fi
    wait "$run"
    python3 - "$out/quick/timing.json" "$watched" "${last[@]:-}" "${start:-0}" "${stop:-0}" <<'PY'
import json, sys
t = json.load(open(sys.argv[1]))
row = {"monitors": int(sys.argv[2]), "wall_seconds": round(t["wall_seconds"], 2),
       "aggregator_core_fraction": round(t["aggregator_core_fraction"], 5)}
if row["monitors"]:
    start, stop = float(sys.argv[-2]), float(sys.argv[-1])
    cpu = [float(s.split(":")[1]) for s in sys.argv[3:-2] if s and not s.endswith("x")]
    row["monitor_cpu_per_second"] = [round(c / (stop - start), 5) for c in cpu]
print(json.dumps(row))
PY
    if [ "$watched" = 3 ]; then
      kill "${pids[@]}" 2> /dev/null || true
      pkill -f "^$usf monitor quick$" 2> /dev/null || true
      pkill -f "^sleep 100000$" 2> /dev/null || true
      wait 2> /dev/null || true
      unset last start stop
    fi
  done
done
python3 - "$dir"/board-1.jsonl <<'PY'
import sys
lines = open(sys.argv[1]).read().splitlines()
print({"board_bytes_largest": max(len(l) for l in lines), "boards_read": len(lines)})
PY
