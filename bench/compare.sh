#!/usr/bin/env bash
# tfstl vs PyTorch eager on this machine, in one go: runs the criterion controller bench
# (runtime/benches/controller.rs), then bench/torch_reference.py, then prints the side-by-side
# table (bench/compare.py). Logs and the table go to $OUT_DIR (default target/bench-compare).
#
# Environment: PYTHON (an interpreter with torch and numpy; default python3), WARM_UP and
# MEASUREMENT (criterion seconds per benchmark; default 2 and 5), TORCH_MIN_TIME (seconds of
# repetitions per torch item; default 3), TARGET_CPU (a `-C target-cpu` for tfstl, e.g.
# x86-64-v3 for an AVX2 build, built in target/vu-<cpu>; default: the workspace's own, the
# building CPU), CARGO_TARGET_DIR.
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3}
WARM_UP=${WARM_UP:-2}
MEASUREMENT=${MEASUREMENT:-5}
TORCH_MIN_TIME=${TORCH_MIN_TIME:-3}
if [ -n "${TARGET_CPU:-}" ]; then
  export RUSTFLAGS="-C target-cpu=$TARGET_CPU"
  export CARGO_TARGET_DIR=$PWD/target/vu-$TARGET_CPU
fi
TARGET=${CARGO_TARGET_DIR:-$PWD/target}
OUT_DIR=${OUT_DIR:-$TARGET/bench-compare}
mkdir -p "$OUT_DIR"

"$PYTHON" -c "import torch, numpy" || { echo "compare.sh: PYTHON=$PYTHON lacks torch/numpy" >&2; exit 2; }
cargo bench -p tfstl --bench controller --no-run

start=$(date +%s)
{
  echo "host: $(uname -srm), $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs) (family $(grep -m1 'cpu family' /proc/cpuinfo | cut -d: -f2 | xargs), model $(grep -m1 '^model' /proc/cpuinfo | cut -d: -f2 | xargs)), $(nproc) cores; build: ${TARGET_CPU:-workspace default}"
  echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
} | tee "$OUT_DIR/machine.txt"
cargo bench -p tfstl --bench controller -- \
  --warm-up-time "$WARM_UP" --measurement-time "$MEASUREMENT" 2>&1 | tee "$OUT_DIR/criterion.log"
echo "load after tfstl: $(cut -d' ' -f1-3 /proc/loadavg)" | tee -a "$OUT_DIR/machine.txt"
grep -m1 'tfstl-build' "$OUT_DIR/criterion.log" | tee -a "$OUT_DIR/machine.txt"
"$PYTHON" bench/torch_reference.py --json "$OUT_DIR/torch.json" --min-time "$TORCH_MIN_TIME" \
  2>&1 | tee "$OUT_DIR/torch.log"
echo "load after torch: $(cut -d' ' -f1-3 /proc/loadavg)" | tee -a "$OUT_DIR/machine.txt"

"$PYTHON" bench/compare.py --criterion "$TARGET/criterion" --torch "$OUT_DIR/torch.json" \
  --log "$OUT_DIR/criterion.log" --since "$start" | tee "$OUT_DIR/table.md"
cat "$OUT_DIR/machine.txt" | tee -a "$OUT_DIR/table.md"
