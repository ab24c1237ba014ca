#!/usr/bin/env bash
# The PyTorch peer, measured in the same run as reins: the paper preset's PPO minibatch of
# 256 (forward + backward + norm clip + Adam on cached latents) and the frozen encoder's
# forward at batch 1, 8 and 64, each in PyTorch (CPU, ../shared/peers/torch_head.py) and in
# reins (`reins bench --peer`), alternating rounds; prints both and the ratio, and last the
# deployed step (the integer runtime, the kernel path it chose) against PyTorch's float step.
#   bash scripts/peer-torch.sh            # 3 rounds, 2 threads each
#   ROUNDS=5 THREADS=1 bash scripts/peer-torch.sh
# PyTorch goes into a virtual environment (target/peer-torch-venv, about 4 minutes the first
# time); PEER=path names another copy of torch_head.py.
set -euo pipefail
cd "$(dirname "$0")/.."
PEER="${PEER:-../shared/peers/torch_head.py}"
VENV="${VENV:-target/peer-torch-venv}"
THREADS="${THREADS:-2}"
ROUNDS="${ROUNDS:-3}"
if [ ! -f "$PEER" ]; then
  echo "peer-torch: no peer script at $PEER (it ships in ../shared/peers/); set PEER=path" >&2
  exit 2
fi
if [ ! -x "$VENV/bin/python" ] || ! "$VENV/bin/python" -c 'import torch' 2>/dev/null; then
  echo "peer-torch: installing PyTorch into $VENV ..." >&2
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install --quiet --disable-pip-version-check torch numpy
fi
cargo build --release -p trainer --bin reins
REINS=target/release/reins
OUT="$(mktemp -d)"
for r in $(seq 1 "$ROUNDS"); do
  "$VENV/bin/python" "$PEER" "$THREADS" > "$OUT/torch-$r.json"
  "$REINS" bench --peer --threads "$THREADS" --json > "$OUT/reins-$r.json"
done
python3 - "$OUT" "$ROUNDS" <<'PY'
import json, sys, statistics
out, rounds = sys.argv[1], int(sys.argv[2])
t = [json.load(open(f"{out}/torch-{r}.json")) for r in range(1, rounds + 1)]
s = [json.load(open(f"{out}/reins-{r}.json")) for r in range(1, rounds + 1)]
print(f"PyTorch {t[0]['torch']}, {t[0]['threads']} threads; reins {s[0]['build_profile']} build; "
      f"median of {rounds} alternating rounds")
print(f"{'figure (ms)':<26}{'PyTorch':>10}{'reins':>10}{'PyTorch / reins':>18}")
for k in ["head_minibatch256_ms", "encoder_fwd_b1_ms", "encoder_fwd_b8_ms",
          "encoder_fwd_b64_ms", "policy_step_b1_ms"]:
    tv = statistics.median(x[k] for x in t)
    sv = statistics.median(x["peer_" + k] for x in s)
    print(f"{k:<26}{tv:>10.3f}{sv:>10.3f}{tv / sv:>17.2f}x")
# The deployed step: reins' integer runtime on the paper file (int16 activations) against the
# same PyTorch float step (one new frame encoded, four latents stacked, the head).
tv = statistics.median(x["policy_step_b1_ms"] for x in t)
sv = statistics.median(x["runtime_step_us_p50"] for x in s) / 1e3
path = s[0].get("runtime_kernel_path", "?")
print(f"{'runtime_step_b1_ms':<26}{tv:>10.3f}{sv:>10.3f}{tv / sv:>17.2f}x  "
      f"(integer runtime, {path} kernels, p50)")
# How far the step is from the core's multiply-accumulate limit, measured in the same rounds.
if "runtime_mac_limit_us" in s[0]:
    lim = statistics.median(x["runtime_mac_limit_us"] for x in s)
    over = statistics.median(x["runtime_step_over_mac_limit"] for x in s)
    print(f"{'mac_limit_ms':<26}{'':>10}{lim / 1e3:>10.3f}{'':>18}  "
          f"({s[0]['runtime_macs_per_step']} MACs at {s[0]['runtime_mac_instruction']}'s peak; "
          f"the step is {over:.2f}x it)")
PY
rm -rf "$OUT"
