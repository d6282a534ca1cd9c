#!/usr/bin/env bash
# Runs a usf configuration on a Slurm cluster: a job array of K shards (one coordinator per
# task, its workers on the task's CPUs), then a merge job that starts only if every shard
# succeeded (afterok; a failed shard cancels it). The merged results are byte-identical to a
# single-machine run of the same configuration.
#
#   scripts/slurm/submit.sh CONFIG --shards K [options]
#
# Options (site-specific knobs; the defaults suit a small cluster):
#   --out DIR         results go to DIR/NAME/ (shards: DIR/NAME/shard-I-of-K.postcard)  [results]
#   --cpus C          CPUs (usf workers) per shard                                       [4]
#   --partition P     --account A     --time T (per shard, e.g. 04:00:00)                [site's]
#   --throttle N      at most N shards running at once (the array's %N)                  [none]
#   --only LIST       resubmit only these shards (e.g. 2,5-7), then the merge: how failed
#                     shards are rerun (the others' partials are kept)
#   --usf PATH        the usf binary the jobs run                          [usf on the PATH]
# Prints the array's and the merge's job ids. Shard logs: DIR/NAME/slurm-ARRAY_TASK.out.
set -euo pipefail
usage() { sed -n '2,20p' "$0" | sed 's/^# \{0,1\}//'; exit 2; }
[ $# -ge 1 ] || usage
config=$1; shift
shards= out=results cpus=4 partition= account= time= throttle= only= usf=${USF:-usf}
while [ $# -gt 0 ]; do
  case $1 in
    --shards) shards=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --cpus) cpus=$2; shift 2 ;;
    --partition) partition=$2; shift 2 ;;
    --account) account=$2; shift 2 ;;
    --time) time=$2; shift 2 ;;
    --throttle) throttle=$2; shift 2 ;;
    --only) only=$2; shift 2 ;;
    --usf) usf=$2; shift 2 ;;
    -h|--help) usage ;;
    *) echo "submit.sh: unknown option $1" >&2; usage ;;
  esac
done
[ -f "$config" ] || { echo "submit.sh: no config file $config" >&2; exit 2; }
[[ "$shards" =~ ^[1-9][0-9]*$ ]] || { echo "submit.sh: --shards K (a whole number ≥ 1) is required" >&2; exit 2; }
name=$(sed -n 's/^name *= *"\([^"]*\)".*/\1/p' "$config" | head -1)
[ -n "$name" ] || { echo "submit.sh: $config has no name = \"...\"" >&2; exit 2; }
# Refuse a bad config here, not in K jobs.
"$usf" run "$config" --out "$out" --dry-run > /dev/null
dir=$out/$name
mkdir -p "$dir"
common=(--parsable --job-name "usf-$name")
[ -n "$partition" ] && common+=(--partition "$partition")
[ -n "$account" ] && common+=(--account "$account")
array=${only:-1-$shards}
[ -n "$throttle" ] && array="$array%$throttle"
shard_opts=(--array "$array" --cpus-per-task "$cpus" --output "$dir/slurm-%A_%a.out")
[ -n "$time" ] && shard_opts+=(--time "$time")
a=$(sbatch "${common[@]}" "${shard_opts[@]}" --wrap \
  "exec '$usf' run '$config' --out '$out' --shard \$SLURM_ARRAY_TASK_ID/$shards --workers \$SLURM_CPUS_PER_TASK --quiet")
parts=$(for i in $(seq 1 "$shards"); do printf "'%s' " "$dir/shard-$i-of-$shards.postcard"; done)
m=$(sbatch "${common[@]}" --job-name "usf-$name-merge" --output "$dir/slurm-%j-merge.out" \
  --dependency "afterok:$a" --kill-on-invalid-dep=yes --wrap "exec '$usf' merge $parts -o '$dir'")
echo "array $a ($array of $shards shards), merge $m (runs when every shard succeeded)"
