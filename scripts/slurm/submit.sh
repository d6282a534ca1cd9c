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
#                     shards, or shards that ran out of time, go on (the others' partials
#                     are kept; a shard with a checkpoint resumes from it)
#   --max-hours H     each shard stops itself before H hours with a checkpoint (exit 75)
#                                              [from --time: its limit less a minute]
#   --usf PATH        the usf binary the jobs run                          [usf on the PATH]
# Prints the array's and the merge's job ids. Shard logs: DIR/NAME/slurm-ARRAY_TASK.out.
set -euo pipefail
usage() { sed -n '2,20p' "$0" | sed 's/^# \{0,1\}//'; exit 2; }
# Slurm's time formats (M, M:S, H:M:S, D-H, D-H:M, D-H:M:S) in hours, less a minute for the
# checkpoint and the exit (a tenth of the limit when it is under ten minutes).
hours_of() {
  awk -v t="$1" 'BEGIN {
    d = 0; if (index(t, "-")) { split(t, a, "-"); d = a[1]; t = a[2]; dash = 1 }
    n = split(t, f, ":")
    if (dash) { h = f[1]; m = (n > 1) ? f[2] : 0; s = (n > 2) ? f[3] : 0 }
    else if (n == 1) { h = 0; m = f[1]; s = 0 }
    else if (n == 2) { h = 0; m = f[1]; s = f[2] }
    else { h = f[1]; m = f[2]; s = f[3] }
    sec = ((d * 24 + h) * 60 + m) * 60 + s
    left = (sec > 600) ? sec - 60 : 0.9 * sec
    printf "%.6g\n", left / 3600 }'
}
[ "${1:-}" = --hours-of ] && { hours_of "$2"; exit 0; }
[ $# -ge 1 ] || usage
config=$1; shift
shards= out=results cpus=4 partition= account= time= throttle= only= maxh= usf=${USF:-usf}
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
    --max-hours) maxh=$2; shift 2 ;;
    --usf) usf=$2; shift 2 ;;
    -h|--help) usage ;;
    *) echo "submit.sh: unknown option $1" >&2; usage ;;
  esac
done
[ -f "$config" ] || { echo "submit.sh: no config file $config" >&2; exit 2; }
[[ "$shards" =~ ^[1-9][0-9]*$ ]] || { echo "submit.sh: --shards K (a whole number ≥ 1) is required" >&2; exit 2; }
name=$(sed -n 's/^name *= *"\([^"]*\)".*/\1/p' "$config" | head -1)
[ -n "$name" ] || { echo "submit.sh: $config has no name = \"...\"" >&2; exit 2; }
[ -z "$maxh" ] && [ -n "$time" ] && maxh=$(hours_of "$time")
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
# A shard that left a checkpoint (it ran out of time, or was killed) resumes from it.
stop=${maxh:+--max-hours $maxh}
ck="$dir/checkpoint-shard-\$SLURM_ARRAY_TASK_ID-of-$shards"
a=$(sbatch "${common[@]}" "${shard_opts[@]}" --wrap \
  "if [ -e $ck.postcard ] || [ -e $ck.prev.postcard ]; then resume=--resume; else resume=; fi; \
   exec '$usf' run '$config' --out '$out' --shard \$SLURM_ARRAY_TASK_ID/$shards --workers \$SLURM_CPUS_PER_TASK --quiet $stop \$resume")
parts=$(for i in $(seq 1 "$shards"); do printf "'%s' " "$dir/shard-$i-of-$shards.postcard"; done)
m=$(sbatch "${common[@]}" --job-name "usf-$name-merge" --output "$dir/slurm-%j-merge.out" \
  --dependency "afterok:$a" --kill-on-invalid-dep=yes --wrap "exec '$usf' merge $parts -o '$dir'")
echo "array $a ($array of $shards shards), merge $m (runs when every shard succeeded)"
