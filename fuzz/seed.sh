#!/usr/bin/env bash
# Seed corpus of the `decode` target: the golden MLP blob (tests/golden/tiny.tfw) and the
# paper-size CNN blob converted from the PyTorch fixture, each as given (first byte 0) and in
# CRC-repair mode (first byte 1). Writes fuzz/corpus/decode/ (not committed).
set -euo pipefail
cd "$(dirname "$0")"
mkdir -p corpus/decode
cargo run -q --release --manifest-path ../Cargo.toml -p tfstl-tools --bin tfstl -- \
  convert --from pytorch ../tests/fixtures/pytorch/policy.safetensors --task coverage \
  -o corpus/paper.tfw
for f in ../tests/golden/tiny.tfw corpus/paper.tfw; do
  n=$(basename "$f" .tfw)
  { printf '\x00'; cat "$f"; } > "corpus/decode/$n-raw"
  { printf '\x01'; cat "$f"; } > "corpus/decode/$n-repair"
done
ls -l corpus/decode
