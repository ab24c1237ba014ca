#!/usr/bin/env bash
# reins' masked PPO against sb3-contrib's MaskablePPO (what the paper used) on the same
# environment, action space, map, seed and frozen encoder: for each configuration, `reins
# train` and scripts/sb3_crosscheck.py for STEPS steps, then one picture per configuration
# overlaying both learning curves (mean episode reward and training success against steps)
# and a table of env steps per second. Not in CI: it installs PyTorch, stable-baselines3 and
# sb3-contrib into a virtual environment (target/sb3-venv, about 4 minutes the first time)
# and trains for tens of minutes.
#   bash scripts/sb3-crosscheck.sh                          # rel-0.5 and f-0.5, 300k steps
#   CONFIGS="rel-0.5" STEPS=100000 OUT=/tmp/xc bash scripts/sb3-crosscheck.sh
# ENCODER is the pretrained encoder reins trains on; ENCODER_POLICY a policy file exported
# from a run on that encoder, whose integer encoder gives SB3 its latents.
set -euo pipefail
cd "$(dirname "$0")/.."
CONFIGS="${CONFIGS:-rel-0.5 f-0.5}"
STEPS="${STEPS:-300000}"
SEED="${SEED:-0}"
MAP="${MAP:-town07}"
OUT="${OUT:-results/sb3-crosscheck}"
ENCODER="${ENCODER:-results/study-town07/encoder/encoder.bpk}"
ENCODER_POLICY="${ENCODER_POLICY:-results/study-town07/runs/rel-0.5-s0/policy.rpol}"
VENV="${VENV:-target/sb3-venv}"
WORK="${WORK:-runs/sb3-crosscheck}"
for f in "$ENCODER" "$ENCODER_POLICY"; do
  [ -f "$f" ] || { echo "sb3-crosscheck: $f not found (set ENCODER / ENCODER_POLICY)" >&2; exit 2; }
done
if [ ! -x "$VENV/bin/python" ] || ! "$VENV/bin/python" -c 'import torch, sb3_contrib' 2>/dev/null; then
  echo "sb3-crosscheck: installing PyTorch, stable-baselines3 and sb3-contrib into $VENV ..." >&2
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install --quiet --disable-pip-version-check torch numpy gymnasium stable-baselines3 sb3-contrib
fi
"$VENV/bin/pip" install --quiet --disable-pip-version-check ./python
cargo build --release -p trainer --bin reins
REINS=target/release/reins
mkdir -p "$OUT" "$WORK"
for c in $CONFIGS; do
  rm -rf "$WORK/reins-$c"
  t0=$(date +%s)
  "$REINS" train --config "$c" --preset small --map "$MAP" --steps "$STEPS" --seed "$SEED" \
    --encoder "$ENCODER" --quiet --out "$WORK/reins-$c"
  echo "$(( $(date +%s) - t0 ))" > "$WORK/reins-$c/wall_s"
  t0=$(date +%s)
  "$VENV/bin/python" scripts/sb3_crosscheck.py --config "$c" --map "$MAP" --steps "$STEPS" \
    --seed "$SEED" --encoder-policy "$ENCODER_POLICY" --out "$WORK/sb3-$c"
  echo "$(( $(date +%s) - t0 ))" > "$WORK/sb3-$c/wall_s"
  mkdir -p "$OUT/$c"
  cp "$WORK/reins-$c/train.csv" "$OUT/$c/reins-train.csv"
  cp "$WORK/sb3-$c/train.csv" "$OUT/$c/sb3-train.csv"
  cp "$WORK/reins-$c/wall_s" "$OUT/$c/reins-wall_s"
  cp "$WORK/sb3-$c/wall_s" "$OUT/$c/sb3-wall_s"
  for col in mean_reward success_rate; do
    "$REINS" curves "$OUT/$c/reins-train.csv" "$OUT/$c/sb3-train.csv" \
      --label "reins ($c)" --label "sb3-contrib MaskablePPO ($c)" --column "$col" \
      --title "$c on $MAP: $col" --out "$OUT/$c/$col.png"
  done
done
python3 - "$OUT" "$STEPS" $CONFIGS <<'PY'
import csv, pathlib, sys
out, steps, configs = pathlib.Path(sys.argv[1]), int(sys.argv[2]), sys.argv[3:]
def rows(p):
    return list(csv.DictReader(open(p)))
lines = [f"Both for {steps} env steps on the same machine, one after the other (wall time of the whole run).", "",
         "| config | learner | env steps/s | final mean reward | final training success |",
         "|---|---|---:|---:|---:|"]
for c in configs:
    for who in ("reins", "sb3"):
        r = rows(out / c / f"{who}-train.csv")
        wall = float((out / c / f"{who}-wall_s").read_text())
        name = "reins" if who == "reins" else "sb3-contrib MaskablePPO"
        lines.append(f"| {c} | {name} | {int(r[-1]['steps']) / wall:.0f} | {float(r[-1]['mean_reward']):.0f} | "
                     f"{100 * float(r[-1]['success_rate']):.0f} % |")
(out / "throughput.md").write_text("\n".join(lines) + "\n")
print("\n".join(lines))
PY
echo "sb3-crosscheck: wrote $OUT"
