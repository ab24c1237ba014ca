#!/usr/bin/env bash
# Embedded check: the runtime on a Cortex-M4 (QEMU mps2-an386) decides bit for bit as on the
# host. Builds runtime/firmware for thumbv7em-none-eabihf with a policy file and the input
# sequence of fixtures/embedded/ embedded, runs it under QEMU with -icount (deterministic
# instruction counting), runs the same inputs on the host (runtime's `embedded_host`
# example), and fails unless every decision line is identical. Also prints the instructions
# per step and the firmware's flash and RAM sizes.
#
# Policy: fixtures/golden/tiny-rel-0.5.rpol (int16 activations) once it exists, else the
# test-graph policy fixtures/embedded/testgraph-rel-0.5.rpol (REINS_POLICY_FILE overrides
# both), then the int8-activation golden tiny-rel-0.5-int8.rpol. It then also runs the
# paper preset as the exporter writes it (fixtures/embedded/paper-rel-0.5.rpol, int16
# activations, and paper-rel-0.5-int8.rpol; random weights, 3.58 M MACs a step, regenerated
# with the golden files) to measure what a user deploys; EMBEDDED_PAPER=0 skips those (saves
# two firmware links, ~30 s each). For every policy it prints the instructions of the first
# step and of the second (every later step's cost: the head's Conv1d rows carry over) per op
# kind (stem, pointwise, depthwise, FC, Conv1D, tables, ...) with their MACs per
# instruction; the rest of a step (input quantisation, masks, argmax) is "outside ops".
# The paper policies run over 100 seeded random inputs and the adversarial ones (all-0 and
# all-255 frames, NaN/inf scalars, both steering extremes), and the check fails unless every
# step after the first costs the same (see same_cost below); the first is reported apart; and
# each paper policy's worst step is reported against its instruction budget (see target).
#
# Where the target or QEMU cannot be installed it says so LOUDLY and exits 0.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
export CARGO_TERM_COLOR=never

skip() {
  echo "!!!!! LOUD: EMBEDDED CHECK SKIPPED: $* !!!!!"
  exit 0
}

echo "== embedded: tools"
if ! rustup target list --installed 2>/dev/null | grep -qx thumbv7em-none-eabihf; then
  rustup target add thumbv7em-none-eabihf || skip "cannot install the thumbv7em-none-eabihf target"
fi
if ! command -v qemu-system-arm >/dev/null 2>&1; then
  echo "installing qemu-system-arm (apt-get)"
  if ! { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq qemu-system-arm; } >/tmp/reins-apt-qemu.log 2>&1; then
    tail -5 /tmp/reins-apt-qemu.log || true
    skip "cannot install qemu-system-arm (apt-get failed, log above)"
  fi
fi
command -v qemu-system-arm >/dev/null 2>&1 || skip "qemu-system-arm is not on PATH after installing"
qemu-system-arm --version | head -1

SIZE_TOOL=""
for t in llvm-size llvm-size-14 llvm-size-15 size; do
  if command -v "$t" >/dev/null 2>&1; then SIZE_TOOL=$t; break; fi
done

WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
INPUTS=$ROOT/fixtures/embedded/inputs.bin
ELF=$ROOT/runtime/firmware/target/thumbv7em-none-eabihf/release/reins-firmware

# Host side first (it also writes the paper-sized policy when asked).
echo "== embedded: host build"
# With the workspace's feature resolution, not `-p runtime`'s: every unit of this build is
# then one of `cargo test --workspace`'s, so after the tests it only links (`-p runtime`
# alone resolves the runtime without `std` and rebuilds it at opt-level 3, minutes on CI).
cargo build -q --workspace --example embedded_host
HOST_BIN=$ROOT/target/debug/examples/embedded_host
[ -n "${CARGO_TARGET_DIR:-}" ] && HOST_BIN=$CARGO_TARGET_DIR/debug/examples/embedded_host

# breakdown OPS DEVICE: instructions per op kind of step 0 (which fills the history and
# computes every Conv1d row) and of step 1 (what every later step costs: the head's Conv1d
# rows carry over), from the host's op list (`op INDEX KIND MACS`) and the firmware's `# op
# INDEX instructions N in step S` lines.
breakdown() {
  for s in 0 1; do
    awk -v s="$s" '
      NR == FNR { kind[$2] = $3; macs[$2] = $4; next }
      /^# op [0-9]+ instructions / && $8 == s { k = kind[$3]; if (!(k in ins)) order[++n] = k; ins[k] += $5; m[k] += macs[$3]; tot += $5; mt += macs[$3] }
      /^# step [0-9]+ instructions / && $3 == s { step = $5 }
      END {
        if (tot == 0 || step == 0) exit
        printf "instructions of step %d by op kind%s:\n", s, (s == 0 ? " (the first of an episode)" : " (every later step)")
        printf "  %-16s %12s %7s %10s %9s\n", "kind", "instructions", "share", "MACs", "MAC/instr"
        for (i = 1; i <= n; i++) {
          k = order[i]
          printf "  %-16s %12d %6.1f%% %10d %9.3f\n", k, ins[k], 100 * ins[k] / step, m[k], (ins[k] > 0 ? m[k] / ins[k] : 0)
        }
        printf "  %-16s %12d %6.1f%%\n", "outside ops", step - tot, 100 * (step - tot) / step
        printf "  %-16s %12d %6.1f%% %10d %9.3f\n", "step", step, 100, mt, mt / step
        if (s == 1) printf "  (MACs are each layer'"'"'s; a carried Conv1d computes its last row only)\n"
      }' "$1" "$2"
  done
}

# check NAME POLICY [INPUTS]: build the firmware with POLICY (and INPUTS, default the
# fixture), run it under QEMU and on the host, diff.
check() {
  local name=$1 policy=$2 inputs=${3:-$INPUTS}
  echo "== embedded: $name ($policy)"
  # Its own workspace and target dir (runtime/firmware/target), whatever CARGO_TARGET_DIR says.
  (cd runtime/firmware && env -u CARGO_TARGET_DIR REINS_POLICY_FILE="$policy" REINS_INPUTS_FILE="$inputs" \
    cargo build -q --release --locked)
  local dev=$WORK/$name.device.txt host=$WORK/$name.host.txt rc=0
  # -icount shift=0: one instruction = 1 ns of virtual time (deterministic, host-independent).
  timeout 120 qemu-system-arm -machine mps2-an386 -cpu cortex-m4 -semihosting -nographic \
    -icount shift=0 -kernel "$ELF" >"$dev" 2>&1 || rc=$?
  if [ "$rc" != 0 ]; then
    cat "$dev"
    echo "FAIL: the firmware exited with status $rc under QEMU (124 = timed out)"
    exit 1
  fi
  "$HOST_BIN" "$policy" "$inputs" >"$host"
  local steps
  steps=$(grep -c '^step ' "$host" || true)
  if [ "$steps" = 0 ]; then
    echo "FAIL: the host printed no decisions"
    exit 1
  fi
  if ! diff -u "$host" <(grep -v '^#' "$dev") >"$WORK/$name.diff"; then
    cat "$WORK/$name.diff"
    echo "FAIL: Cortex-M4 and host decisions differ ($name)"
    exit 1
  fi
  echo "OK: $steps decisions identical on the Cortex-M4 (QEMU) and the host"
  grep '^# ' "$dev" | grep -v '^# op \|^# step ' || true
  "$HOST_BIN" --ops "$policy" >"$WORK/$name.ops.txt"
  breakdown "$WORK/$name.ops.txt" "$dev"
  if [ -n "$SIZE_TOOL" ]; then
    # Flash = code + constants (.text, .rodata, .vector_table) + .data's initial values;
    # RAM = .data + .bss + .uninit (the 64 KiB arena buffer is .bss); the stack comes on top
    # (the firmware measures its high-water mark and prints it above).
    "$SIZE_TOOL" -A "$ELF" | awk '
      /^\.(vector_table|text|rodata)/ { flash += $2 }
      /^\.data/ { flash += $2; ram += $2 }
      /^\.(bss|uninit)/ { ram += $2 }
      END { printf "firmware size: flash %d bytes (%.1f KiB), static RAM %d bytes (%.1f KiB)\n", flash, flash/1024, ram, ram/1024 }'
    echo "  (flash holds the policy file, $(stat -c %s "$policy") bytes, and the test inputs, $(stat -c %s "$inputs") bytes)"
  else
    echo "(no size tool found: install llvm or binutils for flash/RAM sizes)"
  fi
  LAST_DEV=$dev
}

# same_cost NAME: the steps after the first (which fills the history) of the last check cost
# the same whatever the input. SysTick counts 40 instructions a tick under QEMU (the
# resolution, from the calibration line) and every reading is off by up to a tick, so: no op
# may vary by more than one tick over the inputs (the firmware names any that does), and a
# whole step, 48 such ops, by no more than four. The first step is reported apart.
same_cost() {
  if grep -q '^# op [0-9]* varies' "$LAST_DEV"; then
    grep '^# op [0-9]* varies' "$LAST_DEV"
    echo "FAIL: the cost of an op depends on its input ($1)"
    return 1
  fi
  awk -v name="$1" '
    /^# calibration:/ { res = int(($3 + $6 - 1) / $6) }
    /^# step [0-9]+ instructions / { if ($3 == 0) first = $5; else { n++; if (n == 1 || $5 < lo) lo = $5; if (n == 1 || $5 > hi) hi = $5 } }
    END {
      printf "cost over inputs (%s): first step %d; the other %d steps %d..%d (spread %d = %.4f %%, resolution %d instructions); every op within one tick\n", name, first, n, lo, hi, hi - lo, 100 * (hi - lo) / hi, res
      if (n < 2 || hi - lo > 4 * res) { print "FAIL: the cost of a step depends on its input (" name ")"; exit 1 }
      print "OK: the same cost for every input (each op within one counter tick, the step within four)"
    }' "$LAST_DEV"
}

# target NAME LIMIT: the last check's worst step against the project's instruction budget
# for the paper file (8 M with int16 activations, 7 M with int8): a report, not a failure.
target() {
  awk -v name="$1" -v lim="$2" '
    /^# step [0-9]+ instructions / { if ($5 > hi) hi = $5; if ($3 > 0 && $5 > later) later = $5 }
    END {
      verdict = hi <= lim ? "met" : sprintf("NOT met, %d over", hi - lim)
      printf "target (%s): at most %d instructions a step: %s (worst step %d; after the first at most %d)\n", name, lim, verdict, hi, later
    }' "$LAST_DEV"
}

POLICY=${REINS_POLICY_FILE:-}
if [ -z "$POLICY" ]; then
  POLICY=$ROOT/fixtures/golden/tiny-rel-0.5.rpol
  [ -f "$POLICY" ] || POLICY=$ROOT/fixtures/embedded/testgraph-rel-0.5.rpol
fi
check tiny "$POLICY"
# The int8-activation export of the same network, unless a policy was named.
if [ -z "${REINS_POLICY_FILE:-}" ] && [ -f "$ROOT/fixtures/golden/tiny-rel-0.5-int8.rpol" ]; then
  check tiny-int8 "$ROOT/fixtures/golden/tiny-rel-0.5-int8.rpol"
fi

if [ "${EMBEDDED_PAPER:-1}" = 1 ]; then
  # 100 seeded random inputs and the adversarial ones (all 0, all 255, NaN/inf scalars).
  "$HOST_BIN" --inputs "$WORK/cost-inputs.bin" 100 7
  check paper-int8 "$ROOT/fixtures/embedded/paper-rel-0.5-int8.rpol" "$WORK/cost-inputs.bin"
  same_cost paper-int8
  target paper-int8 7000000
  check paper-int16 "$ROOT/fixtures/embedded/paper-rel-0.5.rpol" "$WORK/cost-inputs.bin"
  same_cost paper-int16
  target paper-int16 8000000
fi
echo "== embedded check passed"
