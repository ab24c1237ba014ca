#!/usr/bin/env bash
# Trains the two shipped driving policies and writes what they are judged by into the
# repository: fixtures/policies/<name>.rpol and results/driving/<name>/ (train.csv,
# reward.png, ae.json, recon.png, eval.md/json and trajectories per map, time.txt).
#   bash scripts/train-driving.sh town07       # paper mode: Rel-0.5 on Town07's B1..B4
#   bash scripts/train-driving.sh generalist   # random routes (and B1..B4) on Town07
#   STEPS=... overrides the step budget (2 M each). ENCODER=FILE trains on that encoder
#   instead of pretraining one (the shipped generalist used the study's,
#   results/study-town07/encoder/encoder.bpk). Runs resume when restarted.
set -euo pipefail
cd "$(dirname "$0")/.."
WHICH="${1:?usage: train-driving.sh town07|generalist}"
cargo build --release -p trainer --bin reins
REINS=target/release/reins
# PRE: where the pretraining frames come from; SRC: the training routes and rules.
case "$WHICH" in
  town07)
    NAME=town07-rel-0.5; STEPS="${STEPS:-2000000}"
    PRE=(--map town07); SRC=(--map town07); EVAL_MAPS=(town07) ;;
  generalist)
    # Random routes on Town07, one episode in four one of its B1..B4, and the standstill rule
    # (a deterministic policy that coasts at rest never starts). Town01 and Town02 are never
    # seen in training.
    NAME=generalist-rel-0.5; STEPS="${STEPS:-2000000}"
    PRE=(--map town07); SRC=(--routes mixed --map town07 --standstill-throttle)
    EVAL_MAPS=(town07 town01 town02) ;;
  *) echo "unknown policy $WHICH: expected town07 or generalist" >&2; exit 2 ;;
esac
RUN="runs/driving/$NAME"
RES="results/driving/$NAME"
mkdir -p "$RUN" "$RES" fixtures/policies
t0=$(date +%s)
PRETRAIN_NOTE="reused $RUN/ae (its ae.json has the time it took)"
if [ -n "${ENCODER:-}" ]; then
  mkdir -p "$RUN/ae"
  cp "$ENCODER" "$RUN/ae/encoder.bpk"
  cp "$(dirname "$ENCODER")/ae.json" "$(dirname "$ENCODER")/recon.png" "$RUN/ae/"
  PRETRAIN_NOTE="none: ENCODER=$ENCODER"
elif [ ! -f "$RUN/ae/encoder.bpk" ]; then
  "$REINS" pretrain --preset small "${PRE[@]}" --out "$RUN/ae"
  PRETRAIN_NOTE="$(( $(date +%s) - t0 )) s"
fi
t1=$(date +%s)
if [ ! -f "$RUN/train.done" ]; then
  if [ -f "$RUN/train/ckpt/LATEST" ]; then
    "$REINS" train --resume "$RUN/train" --quiet
  else
    "$REINS" train --config rel-0.5 --preset small "${SRC[@]}" --steps "$STEPS" \
      --encoder "$RUN/ae/encoder.bpk" --out "$RUN/train" --quiet
  fi
  touch "$RUN/train.done"
fi
t2=$(date +%s)
rc=0
"$REINS" export "$RUN/train" --out "fixtures/policies/$NAME.rpol" || rc=$?
if [ "$rc" = 3 ]; then
  echo "!! export: agreement below the 99 % target (printed above); continuing with the file"
elif [ "$rc" != 0 ]; then
  exit "$rc"
fi
for m in "${EVAL_MAPS[@]}"; do
  "$REINS" eval "fixtures/policies/$NAME.rpol" --map "$m" --out "$RES/eval-$m"
done
cp "$RUN/train/train.csv" "$RUN/train/reward.png" "$RUN/ae/ae.json" "$RUN/ae/recon.png" "$RES/"
printf 'pretrain %s\ntrain %s s (%s steps)\n' "$PRETRAIN_NOTE" "$((t2 - t1))" "$STEPS" > "$RES/time.txt"
echo "done: fixtures/policies/$NAME.rpol, results in $RES"
