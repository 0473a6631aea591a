#!/usr/bin/env bash
# The one test command: installs what it needs on a fresh machine, builds everything, runs every
# test. Non-zero exit on the first failure.
set -euo pipefail
cd "$(dirname "$0")"

step() { printf '\n==> %s\n' "$*"; }
start=$(date +%s)

# Disk: a CI machine can be short of space (a full run with debug info took 8.6 GB). The tests do
# not need debug info and a one-off build does not need incremental caches; with them off a run
# peaked at 1.2 GB (2026-12-13). Where the checkout's disk still has less than that free, the build goes
# to memory (tmpfs) when it has room; CARGO_TARGET_DIR set by the caller wins.
export CARGO_INCREMENTAL=0
for p in DEV TEST RELEASE BENCH; do export "CARGO_PROFILE_${p}_DEBUG=0"; done
need_mib=${TFSTL_CI_NEED_MIB:-3072}
free_mib() { df -Pm "$1" 2>/dev/null | awk 'NR == 2 { print $4 }'; }
step "disk: $(free_mib .) MiB free here, $(free_mib /dev/shm || echo 0) MiB in /dev/shm"
if [ -z "${CARGO_TARGET_DIR:-}" ] && [ "$(free_mib .)" -lt "$need_mib" ] \
  && [ "$(free_mib /dev/shm || echo 0)" -ge "$need_mib" ]; then
  export CARGO_TARGET_DIR=/dev/shm/tfstl-ci-target
  echo "under $need_mib MiB free: building in $CARGO_TARGET_DIR"
fi

step "toolchain"
if ! rustup target list --installed | grep -qx thumbv7em-none-eabihf; then
  rustup target add thumbv7em-none-eabihf
fi
for c in rustfmt clippy; do
  rustup component list --installed | grep -q "^$c" || rustup component add "$c"
done

step "cargo fmt --check"
cargo fmt --all --check

step "cargo clippy (all targets, warnings denied)"
cargo clippy --workspace --all-targets --locked -- -D warnings

step "cargo test"
cargo test --workspace --locked

step "no_std build for thumbv7em-none-eabihf (no std, no alloc)"
cargo build -p tfstl --target thumbv7em-none-eabihf --release --locked

step "cargo doc (warnings denied)"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --locked

# The remaining steps build release only; where space is short, give the debug build back.
if [ "$(free_mib "${CARGO_TARGET_DIR:-target}")" -lt 2048 ]; then
  step "disk: $(free_mib "${CARGO_TARGET_DIR:-target}") MiB free, removing the debug build"
  rm -rf "${CARGO_TARGET_DIR:-target}/debug"
fi

step "firmware: QEMU (qemu-system-arm) for the emulated Cortex-M4F"
if ! command -v qemu-system-arm >/dev/null 2>&1; then
  export DEBIAN_FRONTEND=noninteractive
  timeout 600 apt-get update -qq
  timeout 900 apt-get install -y -qq --no-install-recommends qemu-system-arm
fi
qemu-system-arm --version | head -n 1

step "firmware: cargo fmt --check, clippy (thumbv7em-none-eabihf)"
(cd firmware && cargo fmt --all --check)
(cd firmware && timeout 1800 cargo clippy --workspace --all-targets --release --locked -- -D warnings)

step "firmware: on-target tests under QEMU (cargo test)"
(cd firmware && timeout 1800 cargo test --locked)

# Each run builds the firmware with the blob, runs its fixed episodes under QEMU (the firmware
# checks its trajectory hashes against the host's, computed by its build script), compares them
# again with tfstl-tools' host simulation, reads flash/RAM from the ELF and compares the
# footprint with the committed snapshot (fails on growth > 2 %). Deadlines at 168 MHz, CPI 1.
step "firmware h32: closed loop, host = target, latency (M = 1), footprint snapshot, flash <= 128 KiB, RAM <= 32 KiB"
timeout 1800 cargo run --release --locked -q -p tfstl-tools -- verify-latency --qemu \
  --weights weights/coverage-h32.tfw --strategies tf,tfstar1,tfstar3 --samples 1 \
  --flash-kib 128 --ram-kib 32 --snapshot firmware/footprint-h32.txt

step "firmware h128: closed loop, host = target, TF*-3 at M = 1 within 500 ms, footprint snapshot, flash <= 1 MiB, RAM <= 128 KiB"
timeout 1800 cargo run --release --locked -q -p tfstl-tools -- verify-latency --qemu \
  --weights weights/dev/coverage-h128-init.tfw --strategies tf,tfstar1,tfstar3 --samples 1 \
  --flash-kib 1024 --ram-kib 128 --snapshot firmware/footprint-h128.txt

step "firmware h128 with every step's gates (h128-full-gates): host = target, TF*-3 at M = 1 within 500 ms, RAM <= 192 KiB"
timeout 1800 cargo run --release --locked -q -p tfstl-tools -- verify-latency --qemu \
  --weights weights/dev/coverage-h128-init.tfw --firmware-features h128-full-gates \
  --strategies tf,tfstar1,tfstar3 --samples 1 \
  --flash-kib 1024 --ram-kib 192 --snapshot firmware/footprint-h128-full-gates.txt

# ---- firmware on a real part's build: STM32F405/407 under QEMU netduinoplus2 ----
# The stm32f4 board layer (PLL clock-up, USART2 console, DWT cycle counter with its SysTick
# fallback) linked for QEMU's netduinoplus2: the same episodes, host = target bit for bit, its
# own footprint snapshots, the part's budgets (128 KiB SRAM for the statics, the stack in its
# own 64 KiB region). QEMU does not model the RCC or the DWT: the part stays on its 16 MHz HSI
# and the counts are instructions.
step "firmware stm32f4 (the part's own memory map, stack in the CCM): clippy, every binary links"
(cd firmware && timeout 900 cargo clippy --workspace --bins --release --locked \
  --features tfstl-firmware/stm32f4 -- -D warnings)
(cd firmware && timeout 900 cargo build --workspace --bins --release --locked \
  --features tfstl-firmware/stm32f4)

step "firmware stm32f4 h32 under QEMU netduinoplus2: host = target, footprint snapshot, flash <= 128 KiB, RAM <= 32 KiB"
timeout 900 cargo run --release --locked -q -p tfstl-tools -- verify-latency --qemu --board stm32f4 \
  --weights weights/coverage-h32.tfw --strategies tf,tfstar1,tfstar3 --samples 1 \
  --flash-kib 128 --ram-kib 32 --snapshot firmware/footprint-stm32f4-h32.txt

step "firmware stm32f4 h128 under QEMU netduinoplus2: host = target, TF*-3 at M = 1 within 500 ms, footprint snapshot"
timeout 900 cargo run --release --locked -q -p tfstl-tools -- verify-latency --qemu --board stm32f4 \
  --weights weights/dev/coverage-h128-init.tfw --strategies tf,tfstar1,tfstar3 --samples 1 \
  --flash-kib 1024 --ram-kib 192 --snapshot firmware/footprint-stm32f4-h128.txt

# ---- firmware on a Cortex-M7: QEMU mps2-an500 ----
# An M7 build of the NH = 128 closed loop: host = target bit for bit, instruction counts on
# the M7 (times at 480 MHz, CPI 1: the dual-issue M7 can run faster than that).
step "firmware mps2-an500 (Cortex-M7) h128: host = target, instruction counts"
timeout 900 cargo run --release --locked -q -p tfstl-tools -- verify-latency --qemu --board mps2-an500 \
  --weights weights/dev/coverage-h128-init.tfw --strategies tf,tfstar1,tfstar3 --samples 1 \
  --mhz 480 --flash-kib 1024 --ram-kib 192

# ---- host speed: no vector unit falls off a cliff ----
# The controller bench built for SSE2, AVX2 and AVX-512 (those this CPU runs), lock-step
# (M = 4) against one sample at a time (M = 1): every build must compute the same bits and no
# M = 4 row may cost more than 8x its M = 1 (4x the work; a lock-step kernel whose accumulators
# left the registers showed 20-38x). Short criterion runs: a check for cliffs, not a measurement.
step "host speed: controller bench per vector unit, same bits, M = 4 / M = 1 <= 8"
UNITS="sse2 avx2 avx512" NHS=128 ROWS="rollout_rho rollout_grad_tapes tfstar3_step_tapes" \
  WARM_UP=0.3 MEASUREMENT=0.6 timeout 1500 bench/vector-units.sh --check

# ---- scale: the cluster path under Slurm itself ----
# A single-node Slurm (Debian's slurm-wlm and munge, installed when missing) runs
# scale/slurm/verify.sbatch: a 4-task array of `tfstl simulate --shard` and the dependent merge,
# one shard failing once on purpose so the merge must be cancelled and `verify.sbatch resume`
# must finish the run; the merged JSON must equal one unsharded `tfstl simulate`, timings aside.
# Until tfstl has `merge`, the same Slurm path runs with the check's stand-in for the sharded
# commands.
step "scale: Slurm job array of simulate --shard + dependent merge on a local single-node Slurm"
cargo build --release --locked -q -p tfstl-tools
tfstl_bin="$(pwd)/${CARGO_TARGET_DIR:-target}/release/tfstl"
case "${CARGO_TARGET_DIR:-}" in /*) tfstl_bin="$CARGO_TARGET_DIR/release/tfstl" ;; esac
if "$tfstl_bin" merge --help >/dev/null 2>&1; then
  timeout 1200 scale/slurm/ci-check.sh --tfstl "$tfstl_bin"
else
  echo "tfstl has no merge command yet: the Slurm path runs with the stand-in"
  timeout 1200 scale/slurm/ci-check.sh --stand-in
fi

# ---- Python package (python/) ------------------------------------------------------------
# A fresh venv; `pip install ./python` builds the abi3 wheel through maturin (PyPI) from this
# checkout; the tests compare the package with the release CLI (built above, or here).
step "python: venv, pip install torch (CPU) ./python numpy pytest, pytest python/tests"
cargo build --release --locked -q -p tfstl-tools
target_dir=$(cargo metadata --format-version 1 --no-deps --locked \
  | python3 -c 'import json, sys; print(json.load(sys.stdin)["target_directory"])')
py_venv="${TFSTL_CI_VENV:-${TMPDIR:-/tmp}/tfstl-python-ci-venv}"
rm -rf "$py_venv"
if ! python3 -m venv "$py_venv" 2>/dev/null; then
  export DEBIAN_FRONTEND=noninteractive
  timeout 600 apt-get update -qq
  timeout 900 apt-get install -y -qq --no-install-recommends python3-venv
  python3 -m venv "$py_venv"
fi
py="$py_venv/bin/python"
timeout 600 "$py" -m pip install -q --upgrade pip
# torch's CPU wheels (about 200 MB) from PyTorch's own index; where that index cannot be
# reached, PyPI's torch (the CUDA build, several GB) does the same job on the CPU.
torch_index="${TFSTL_TORCH_INDEX-https://download.pytorch.org/whl/cpu}"
if [ -z "$torch_index" ] || ! timeout 900 "$py" -m pip install -q --retries 1 --timeout 20 \
  --index-url "$torch_index" torch; then
  timeout 1800 "$py" -m pip install -q torch
fi
timeout 1800 "$py" -m pip install -q ./python numpy pytest
TFSTL_BIN="$target_dir/release/tfstl" timeout 1200 "$py" -m pytest -q python/tests
# ---- end of the Python package's step -----------------------------------------------------

printf '\nci.sh: all green in %ss\n' "$(( $(date +%s) - start ))"
