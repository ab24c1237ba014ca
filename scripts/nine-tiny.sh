#!/usr/bin/env bash
# Every action space trains: `reins train --config <label> --preset tiny --steps 4096` for each of
# the nine action spaces on the simulator (default map). Prints one summary line per label
# and fails if any run fails. Runs land in runs/nine-tiny/<label>/ (removed first).
#   REINS=path/to/reins   the binary (default: build the dev profile)
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "${REINS:-}" ]; then
  cargo build -p trainer --bin reins
  REINS=target/debug/reins
fi
OUT=runs/nine-tiny
rm -rf "$OUT"
mkdir -p "$OUT"
for label in f-0.5 f-1.0 fix-101 fix-202 fix-21012 dyn-0.5 dyn-1.0 rel-0.5 rel-1.0; do
  start=$(date +%s)
  "$REINS" train --config "$label" --preset tiny --steps 4096 --out "$OUT/$label" --quiet \
    2>"$OUT/$label.log" | tail -1
  echo "  $label: $(( $(date +%s) - start )) s, $(( $(wc -l < "$OUT/$label/train.csv") - 1 )) updates"
done
echo "all nine configurations trained"
