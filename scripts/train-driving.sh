#!/usr/bin/env bash
# Trains the two shipped driving policies and writes what they are judged by into the
# repository: fixtures/policies/<name>.rpol and results/driving/<name>/ (train.csv,
# reward.png, ae.json, recon.png, eval.md/json and trajectories per map, time.txt).
#   bash scripts/train-driving.sh town07       # paper mode: Rel-0.5 on Town07's B1..B4
#   bash scripts/train-driving.sh generalist   # random routes over default + Town07
#   STEPS=... overrides the step budget (2 M and 3 M). Runs resume when restarted.
set -euo pipefail
cd "$(dirname "$0")/.."
WHICH="${1:?usage: train-driving.sh town07|generalist}"
cargo build --release -p trainer --bin reins
REINS=target/release/reins
case "$WHICH" in
  town07)
    NAME=town07-rel-0.5; STEPS="${STEPS:-2000000}"
    SRC=(--map town07); EVAL_MAPS=(town07) ;;
  generalist)
    NAME=generalist-rel-0.5; STEPS="${STEPS:-3000000}"
    SRC=(--routes random --map default,town07); EVAL_MAPS=(town07 town01 town02) ;;
  *) echo "unknown policy $WHICH: expected town07 or generalist" >&2; exit 2 ;;
esac
RUN="runs/driving/$NAME"
RES="results/driving/$NAME"
mkdir -p "$RUN" "$RES" fixtures/policies
t0=$(date +%s)
PRETRAIN_NOTE="reused $RUN/ae (its ae.json has the time it took)"
if [ ! -f "$RUN/ae/encoder.bpk" ]; then
  "$REINS" pretrain --preset small "${SRC[@]}" --out "$RUN/ae"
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
