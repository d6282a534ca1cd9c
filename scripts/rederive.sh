#!/usr/bin/env bash
# Every committed summary.json and CSV re-derived from its partial by `usf merge` (the snapshots
# copied beside, as the summary lists them); tests/reproduce.rs checks the same byte for byte.
set -euo pipefail
cd "${1:-.}"
USF=${USF:-target/release/usf}
for p in $(git ls-files 'results/**/partial.postcard' 'results/*/partial.postcard' | sort -u); do
  d=$(dirname "$p"); t=$(mktemp -d)
  if [ -d "$d/snapshots" ]; then mkdir -p "$t/snapshots"; cp "$d"/snapshots/* "$t/snapshots/"; fi
  "$USF" merge "$p" -o "$t" >/dev/null
  cp "$t/summary.json" "$d/summary.json"
  for c in "$t"/*.csv; do [ -e "$c" ] && cp "$c" "$d/"; done
  rm -rf "$t"
done
