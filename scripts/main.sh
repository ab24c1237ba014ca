#!/usr/bin/env bash
# The main job on the embedded default map: train a small Rel-0.5 policy, export it, run it
# in the fixed-rate loop with an MCAP log, and replay the log through the runtime (fails
# unless every decision matches). Everything lands in runs/main/.
#   STEPS=...  training steps (default 300000, the small preset's; about 30 min on 2 cores)
set -euo pipefail
cd "$(dirname "$0")/.."
STEPS="${STEPS:-300000}"
OUT=runs/main
# The dev profile builds dependencies at opt-level 3 (see Cargo.toml): fast enough, and it
# shares its build with the test command instead of compiling burn a second time.
cargo build -p trainer --bin reins
REINS=target/debug/reins
mkdir -p "$OUT"
if [ ! -f "$OUT/train/train.done" ]; then
  if [ -f "$OUT/train/ckpt/LATEST" ]; then
    "$REINS" train --resume "$OUT/train"
  else
    "$REINS" train --config rel-0.5 --preset small --steps "$STEPS" --out "$OUT/train"
  fi
  touch "$OUT/train/train.done"
fi
# Exit 3: the file is written but float-vs-integer agreement is below 99 %:
# say so and go on; any other failure stops the job.
rc=0
"$REINS" export "$OUT/train" --out "$OUT/rel-0.5.rpol" || rc=$?
if [ "$rc" = 3 ]; then
  echo "!! export: agreement below the 99 % target (printed above); continuing with the file"
elif [ "$rc" != 0 ]; then
  exit "$rc"
fi
"$REINS" inspect "$OUT/rel-0.5.rpol" | head -12
"$REINS" run "$OUT/rel-0.5.rpol" --route D --episodes 2 --log "$OUT/run.mcap"
"$REINS" replay "$OUT/run.mcap"
"$REINS" eval "$OUT/rel-0.5.rpol" --episodes 1 --out "$OUT/eval"
echo "main job done: policy $OUT/rel-0.5.rpol, log $OUT/run.mcap (open in Foxglove), eval $OUT/eval/"
