#!/usr/bin/env bash
# Runs every command of the README's tour as printed — except `usf monitor` of a live run,
# which needs one — with `usf` on the PATH the way the README says (`cargo install --path .`, here
# into a temporary root, reusing the release build). CI runs it. About 4 minutes on 2 cores.
#
#   scripts/tour.sh
set -euo pipefail
cd "$(dirname "$0")/.."
root="$(mktemp -d)"
trap 'rm -rf "$root" man; rm -f theory.tsv usf.bash' EXIT
CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}" \
  cargo install --path . --root "$root" --locked --quiet --force
export PATH="$root/bin:$PATH"
# The tour: the first code block after "## Tour"; a command's comment starts after 2 spaces.
awk '/^## Tour/ {t = 1; next} t && /^```/ {n++; if (n == 2) exit; next} t && n == 1' README.md |
  sed -e 's/[[:space:]][[:space:]]*#.*$//' -e '/^[[:space:]]*$/d' > "$root/tour.txt"
passed=0
failed=0
while IFS= read -r cmd; do
  case "$cmd" in
    "usf monitor --shards"*) ;; # reads files: it runs
    "usf monitor"*) echo "skip: $cmd (needs a live run)"; continue ;;
  esac
  start=$(date +%s)
  if bash -c "$cmd" > "$root/out.txt" 2>&1 < /dev/null; then
    echo "ok ($(( $(date +%s) - start )) s): $cmd"
    passed=$((passed + 1))
  else
    echo "FAILED: $cmd"
    tail -5 "$root/out.txt"
    failed=$((failed + 1))
  fi
done < "$root/tour.txt"
[ "$passed" -gt 0 ] || { echo "no tour command found in README.md"; exit 1; }
echo "tour: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
