#!/usr/bin/env bash
# The Slurm workflow end to end on a one-node cluster of this machine (root; .ci/run runs it):
# a 4-shard job array plus its merge must give the results of a single-machine run, byte for
# byte; then a shard that fails must keep the merge from running, and rerunning that shard
# (submit.sh --only) with a new merge must complete the results; then shards that run out of
# time (--max-hours) stop with checkpoints and exit 75, and their resubmission resumes them
# to the same results. Prints its timings.
#
#   scripts/slurm/test.sh            (USF=path/to/usf; default target/release/usf)
set -euo pipefail
cd "$(dirname "$0")/../.."
usf=$(realpath "${USF:-target/release/usf}")
[ -x "$usf" ] || { echo "slurm test: no usf binary at $usf (cargo build --release)" >&2; exit 1; }
if [ "$(id -u)" != 0 ]; then
  echo "slurm test: skipped (standing up Slurm needs root)"; exit 0
fi
now() { date +%s.%N; }
since() { awk -v a="$1" -v b="$(now)" 'BEGIN { printf "%.1f s", b - a }'; }
work=$(mktemp -d)
export USF_SLURM_DIR=$work/slurm
trap 'scripts/slurm/single-node.sh stop > /dev/null 2>&1 || true; rm -rf "$work"' EXIT

t=$(now)
scripts/slurm/single-node.sh start
echo "slurm test: install and start: $(since "$t") in all"

cat > "$work/c.toml" << 'CONF'
name = "slurmed"
seed = 11
[defaults]
model = "langevin"
measure = 20000
[[scene]]
alpha = [0.8, 0.9]
trajectories = 10
[[scene]]
model = "dsmc"
particles = 200
alpha = 0.9
trajectories = 6
measure = 500
CONF
"$usf" run "$work/c.toml" --out "$work/single" --quiet > /dev/null
sed -e 's/^name = "slurmed"/name = "timed"/' -e 's/measure = 500/measure = 30000/' \
  "$work/c.toml" > "$work/t.toml"
"$usf" run "$work/t.toml" --out "$work/single" --quiet > /dev/null
# The time limit's conversion: 4 h less a minute, a tenth off a 5-minute limit.
[ "$(scripts/slurm/submit.sh --hours-of 04:00:00)" = 3.98333 ] &&
  [ "$(scripts/slurm/submit.sh --hours-of 1-00:00)" = 23.9833 ] &&
  [ "$(scripts/slurm/submit.sh --hours-of 5)" = 0.075 ] ||
  { echo "slurm test: --time is not turned into --max-hours as documented"; exit 1; }

# Waits for a job to leave the queue (every 0.2 s: `sbatch --wait` polls in growing sleeps),
# then prints its final state.
finish() {
  for _ in $(seq 1500); do
    [ -z "$(squeue -h -j "$1" 2> /dev/null)" ] && break
    sleep 0.2
  done
  scontrol -o show job "$1" 2> /dev/null | grep -o 'JobState=[A-Z_]*' | head -1 | cut -d= -f2
}
same() {
  local name=${2:-slurmed}
  for f in "$work/single/$name/"*.csv "$work/single/$name/summary.json"; do
    cmp -s "$f" "$1/$(basename "$f")" || { echo "slurm test: $(basename "$f") differs from the single run"; return 1; }
  done
}
ids() { sed -n 's/^array \([0-9]*\) .*merge \([0-9]*\) .*/\1 \2/p'; }
# Submits, shows what submit.sh said, and leaves "ARRAY MERGE" in $jobs.
submit() {
  local said
  said=$(scripts/slurm/submit.sh "${config:-$work/c.toml}" --shards 4 --cpus 1 "$@")
  echo "$said"
  jobs=$(echo "$said" | ids)
}

t=$(now)
submit --out "$work/ok" --usf "$usf"
read -r a m <<< "$jobs"
echo "slurm test: 4-shard array $a: $(finish "$a") in $(since "$t")"
t=$(now)
state=$(finish "$m")
echo "slurm test: merge $m: $state $(since "$t") after the array"
[ "$state" = COMPLETED ] || { cat "$work/ok/slurmed/"slurm-*.out; exit 1; }
same "$work/ok/slurmed"
echo "slurm test: merged results byte-identical to the single run"

# Two shards writing into one folder at once (a checkpoint every 0.12 s each), with another
# node's half-written checkpoint and shard file planted there under pids that mean nothing
# here (1, a live process of this node; 999999, none), and a torn temporary of this node's
# own under a pid that is gone: each shard, as it finishes, sweeps this node's torn
# temporary and keeps the other node's files, whatever their pids.
sed -e 's/^name = "slurmed"/name = "pair"/' -e 's/measure = 500/measure = 30000/' \
  -e '2a checkpoint_every = 0.002' "$work/c.toml" > "$work/p.toml"
"$usf" run "$work/p.toml" --out "$work/single" --quiet > /dev/null
host=$(tr -c 'A-Za-z0-9_\n-' '-' < /proc/sys/kernel/hostname)
pair=$work/pair/pair
mkdir -p "$pair"
theirs=("$pair/.checkpoint-shard-2-of-2.postcard.node-b.1.tmp" "$pair/.shard-1-of-2.postcard.node-b.999999.tmp")
mine=$pair/.checkpoint-shard-1-of-2.postcard.$host.999999.tmp
for f in "${theirs[@]}" "$mine"; do echo "half a file" > "$f"; done
t=$(now)
config=$work/p.toml submit --out "$work/pair" --usf "$usf" --shards 2
read -r a m <<< "$jobs"
together=0
for _ in $(seq 1500); do
  running=$(squeue -h -j "$a" -t RUNNING 2> /dev/null | wc -l)
  [ "$running" -ge 2 ] && together=1
  [ -z "$(squeue -h -j "$a" 2> /dev/null)" ] && break
  sleep 0.1
done
state=$(finish "$m")
echo "slurm test: 2 shards into one folder: merge $state in $(since "$t"); both running at once: $([ $together = 1 ] && echo yes || echo no)"
[ "$state" = COMPLETED ] || { cat "$pair/"slurm-*.out; exit 1; }
[ $together = 1 ] || { echo "slurm test: the two shards never ran at once"; exit 1; }
for f in "${theirs[@]}"; do
  [ -e "$f" ] || { echo "slurm test: a shard removed another node's $(basename "$f")"; exit 1; }
done
[ ! -e "$mine" ] || { echo "slurm test: this node's torn temporary was left"; exit 1; }
same "$pair" pair
echo "slurm test: both shards' results merged byte-identical to the single run; the other node's 2 files kept, this node's torn one removed"

# A usf that fails as shard 2 of 4.
cat > "$work/flaky" << FLAKY
#!/bin/sh
[ "\${SLURM_ARRAY_TASK_ID:-}" = 2 ] && [ "\$1" = run ] && { echo "shard 2 fails on purpose" >&2; exit 3; }
exec "$usf" "\$@"
FLAKY
chmod +x "$work/flaky"
t=$(now)
submit --out "$work/re" --usf "$work/flaky"
read -r a m <<< "$jobs"
finish "$a" > /dev/null
state=$(finish "$m")
echo "slurm test: with shard 2 failing, the merge job ends $state in $(since "$t")"
[ "$state" != COMPLETED ] || { echo "slurm test: the merge ran although a shard failed"; exit 1; }
[ ! -e "$work/re/slurmed/summary.json" ] || { echo "slurm test: results written from 3 of 4 shards"; exit 1; }
t=$(now)
submit --out "$work/re" --usf "$usf" --only 2
read -r a m <<< "$jobs"
state=$(finish "$m")
echo "slurm test: shard 2 rerun and merged: $state in $(since "$t")"
[ "$state" = COMPLETED ] || { cat "$work/re/slurmed/"slurm-*.out; exit 1; }
same "$work/re/slurmed"
echo "slurm test: the rerun's results are byte-identical to the single run"

# Shards that run out of time: each stops itself before --max-hours with a checkpoint and
# exits 75 (the array fails, the merge is cancelled); resubmitted, they resume.
config=$work/t.toml
t=$(now)
submit --out "$work/time" --usf "$usf" --max-hours 0.0001
read -r a m <<< "$jobs"
state=$(finish "$a")
mstate=$(finish "$m")
echo "slurm test: shards with --max-hours 0.0001: $state, merge $mstate, in $(since "$t")"
grep -l "stopped before --max-hours" "$work/time/timed/"slurm-*.out > /dev/null ||
  { echo "slurm test: no shard says it stopped for time"; cat "$work/time/timed/"slurm-*.out; exit 1; }
ls "$work/time/timed/"checkpoint-shard-*-of-4.postcard > /dev/null ||
  { echo "slurm test: no checkpoint left by the shards that ran out of time"; exit 1; }
[ ! -e "$work/time/timed/summary.json" ] || { echo "slurm test: merged shards that ran out of time"; exit 1; }
t=$(now)
submit --out "$work/time" --usf "$usf" --only 1-4
read -r a m <<< "$jobs"
state=$(finish "$m")
echo "slurm test: resubmitted, resumed and merged: $state in $(since "$t")"
[ "$state" = COMPLETED ] || { cat "$work/time/timed/"slurm-*.out; exit 1; }
grep -l "resuming timed" "$work/time/timed/"slurm-*.out > /dev/null ||
  { echo "slurm test: the resubmitted shards did not resume"; exit 1; }
same "$work/time/timed" timed
echo "slurm test: passed (resumed shards byte-identical to the single run too)"
