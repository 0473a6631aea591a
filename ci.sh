#!/usr/bin/env bash
# The one test command: installs what it needs on a fresh machine, builds everything, runs every
# test. Non-zero exit on the first failure.
set -euo pipefail
cd "$(dirname "$0")"

step() { printf '\n==> %s\n' "$*"; }
start=$(date +%s)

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

printf '\nci.sh: all green in %ss\n' "$(( $(date +%s) - start ))"
