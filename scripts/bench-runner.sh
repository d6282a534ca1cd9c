#!/usr/bin/env bash
# Runner overhead on the paper's MD scene: collisions per wall second with 1 and with 2
# workers (the ratio is what matters on a noisy machine), the aggregator's share of a core,
# and the transport figures, from each run's timing.json. Median of REPEATS runs each.
#
#   scripts/bench-runner.sh [REPEATS]        (about 75 s with the default 3)
set -euo pipefail
cd "$(dirname "$0")/.."
repeats="${1:-3}"
cargo build --release --quiet
usf=target/release/usf
dir="$(mktemp -d)"
trap 'rm -rf "$dir"' EXIT
cat > "$dir/bench.toml" <<'TOML'
name = "bench-runner"
seed = 11
[defaults]
model = "md"
particles = 2000
density = 0.02
shear_rate = 6.32e-3
trajectories = 32
warmup = 10
measure = 150
[[scene]]
alpha = 0.9
TOML
for w in 1 2; do
  for r in $(seq "$repeats"); do
    "$usf" run "$dir/bench.toml" --workers "$w" --out "$dir/w$w-$r" --quiet > /dev/null
    python3 - "$dir/w$w-$r/bench-runner/timing.json" "$w" <<'PY'
import json, sys
t = json.load(open(sys.argv[1]))
print(json.dumps({"workers": int(sys.argv[2]), "wall_seconds": round(t["wall_seconds"], 3),
      "collisions_per_second": round(t["collisions_per_second"]),
      "collisions_per_cpu_second": round(t["scenes"][0]["collisions_per_cpu_second"]),
      "aggregator_core_fraction": t["aggregator_core_fraction"],
      "samples_per_second": t["transport"]["samples"] / t["wall_seconds"],
      "bytes_per_second": t["transport"]["bytes_per_second"],
      "publish_fraction_of_worker_time": t["transport"]["publish_fraction_of_worker_time"]}))
PY
  done
done | tee "$dir/lines.json"
python3 - "$dir/lines.json" <<'PY'
import json, statistics, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
med = {w: statistics.median(r["collisions_per_second"] for r in rows if r["workers"] == w) for w in (1, 2)}
agg = max(r["aggregator_core_fraction"] for r in rows)
print(json.dumps({"median_collisions_per_second_1": med[1], "median_collisions_per_second_2": med[2],
                  "speedup_2_over_1": round(med[2] / med[1], 3), "max_aggregator_core_fraction": agg}))
PY
