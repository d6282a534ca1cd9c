#!/usr/bin/env bash
# The stability study of docs/stability.md: runs configs/stability/{alpha,size,shortcuts,sampling}.toml
# into results/stability/ (about 45 min on 2 cores), then draws its figures and tables.
# With --figures, only the figures and tables are redrawn from the committed results.
#
#   scripts/stability.sh [--figures] [--usf PATH]
set -euo pipefail
cd "$(dirname "$0")/.."
usf=${USF:-target/release/usf}
figures_only=false
while [ $# -gt 0 ]; do
    case "$1" in
        --figures) figures_only=true ;;
        --usf) usf=$2; shift ;;
        *) echo "usage: scripts/stability.sh [--figures] [--usf PATH]" >&2; exit 2 ;;
    esac
    shift
done
out=results/stability
if ! $figures_only; then
    for c in alpha size shortcuts sampling; do
        "$usf" run "configs/stability/$c.toml" --out "$out" --workers 2 --quiet || true
    done
fi
# Study 1 and 4: α in the paper's box (MD with and without the TC guard, d = 2 and 3).
"$usf" plot "$out/alpha" --out "$out/alpha/figures" > /dev/null
"$usf" compare "$out/alpha" > "$out/alpha/theory.txt"
"$usf" compare "$out/alpha" --tsv > "$out/alpha/theory.tsv"
# Study 2: the box size.
"$usf" plot "$out/size" --out "$out/size/figures" > /dev/null
# Study 3: DSMC and Langevin beside MD, and the fit window and sampling interval.
"$usf" plot "$out/alpha" "$out/shortcuts" --out "$out/shortcuts/figures" > /dev/null
"$usf" refit "$out/alpha" "$out/shortcuts" "$out/sampling" > "$out/shortcuts/refit.tsv"
echo "figures and tables in $out"
