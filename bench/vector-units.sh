#!/usr/bin/env bash
# The controller benches (runtime/benches/controller.rs) built once for every x86-64 vector unit
# this CPU can run — SSE2 (`-C target-cpu=x86-64`), AVX2 (`x86-64-v3`), AVX-512 (`x86-64-v4`)
# and the default build (`native`, .cargo/config.toml) — and run side by side: the lock-step
# path (M = 4) against one sample at a time (M = 1) on every row, per build. Prints a Markdown
# table with each build's M = 4 / M = 1 ratio and checks that every build computes the same
# bits (the benches' `tfstl-check` lines). With `--check` it exits 1 when the bits differ or a
# ratio exceeds RATIO_MAX (a code-generation cliff: a lock-step kernel that fell out of
# registers shows 10–40×); a wider vector unit slower than a narrower one by more than
# SLOWER_MAX on some row is reported, and fails the check too with `--strict`. Timings are the
# fastest of ROUNDS rounds, the builds taking turns, so that a slow spell of the machine does
# not land on one build alone.
#
# Environment: WARM_UP, MEASUREMENT (criterion seconds per bench; default 1 and 2), ROUNDS
# (default 1), RATIO_MAX (default 8), SLOWER_MAX (default 1.25), UNITS (default: every one of
# sse2 avx2 avx512 native this CPU runs), NHS (default "32 128"), ROWS (default every row),
# OUT_DIR (default target/vector-units).
set -euo pipefail
cd "$(dirname "$0")/.."

check=0
strict=0
for a in "$@"; do
  case $a in
    --check) check=1 ;;
    --strict) check=1; strict=1 ;;
    *) echo "usage: vector-units.sh [--check | --strict]" >&2; exit 2 ;;
  esac
done
ROUNDS=${ROUNDS:-1}
NHS=${NHS:-32 128}
ROWS=${ROWS:-rollout_rho rollout_grad_recompute rollout_grad_full rollout_grad_tapes tfstar3_step tfstar3_step_tapes}
WARM_UP=${WARM_UP:-1}
MEASUREMENT=${MEASUREMENT:-2}
RATIO_MAX=${RATIO_MAX:-8}
SLOWER_MAX=${SLOWER_MAX:-1.25}
OUT_DIR=${OUT_DIR:-target/vector-units}
mkdir -p "$OUT_DIR"

if [ "$(uname -m)" != x86_64 ]; then
  echo "vector-units.sh: x86-64 only (this is $(uname -m))" >&2
  exit 2
fi
flags=$(grep -m1 '^flags' /proc/cpuinfo)
has() { for f in "$@"; do [[ " $flags " == *" $f "* ]] || return 1; done; }
units=()
for u in ${UNITS:-sse2 avx2 avx512 native}; do
  case $u in
    sse2) units+=(sse2) ;;
    avx2) has avx2 fma bmi2 movbe f16c abm && units+=(avx2) ;;
    avx512) has avx512f avx512bw avx512cd avx512dq avx512vl && units+=(avx512) ;;
    native) units+=(native) ;;
    *) echo "vector-units.sh: unknown unit $u" >&2; exit 2 ;;
  esac
done
cpu_flag() {
  case $1 in
    sse2) echo x86-64 ;; avx2) echo x86-64-v3 ;; avx512) echo x86-64-v4 ;; native) echo native ;;
  esac
}

# The rows at each NH, M = 1 and 4.
filter="^($(echo $ROWS | tr ' ' '|'))/nh($(echo $NHS | tr ' ' '|'))_m[14]\$"
{
  echo "host: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), family $(grep -m1 'cpu family' /proc/cpuinfo | cut -d: -f2 | xargs) model $(grep -m1 '^model' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) cores"
  echo "builds: ${units[*]}"
} | tee "$OUT_DIR/machine.txt"
for u in "${units[@]}"; do
  dir=$PWD/target/vu-$u
  RUSTFLAGS="-C target-cpu=$(cpu_flag "$u")" CARGO_TARGET_DIR=$dir \
    cargo bench -q -p tfstl --bench controller --locked --no-run 2>"$OUT_DIR/build-$u.log" \
    || { cat "$OUT_DIR/build-$u.log" >&2; exit 1; }
done
for r in $(seq "$ROUNDS"); do
  for u in "${units[@]}"; do
    dir=$PWD/target/vu-$u
    RUSTFLAGS="-C target-cpu=$(cpu_flag "$u")" CARGO_TARGET_DIR=$dir \
      cargo bench -q -p tfstl --bench controller --locked -- "$filter" \
      --warm-up-time "$WARM_UP" --measurement-time "$MEASUREMENT" 2>&1 \
      | sed -E 'N;s/^([a-z_0-9]+\/[a-z_0-9]+)\n +time:/\1  time:/;P;D' >"$OUT_DIR/$u.$r.log" \
      || { cat "$OUT_DIR/$u.$r.log" >&2; exit 1; }
  done
done

python3 - "$OUT_DIR" "$check" "$strict" "$RATIO_MAX" "$SLOWER_MAX" "$ROUNDS" "$ROWS" "$NHS" "${units[@]}" <<'EOF'
import os, re, sys
out, check, strict = sys.argv[1], sys.argv[2] == "1", sys.argv[3] == "1"
ratio_max, slower_max, rounds = float(sys.argv[4]), float(sys.argv[5]), int(sys.argv[6])
groups, nhs, units = sys.argv[7].split(), [int(n) for n in sys.argv[8].split()], sys.argv[9:]
width = {"sse2": 0, "avx2": 1, "avx512": 2}
med, unit_of, bits = {}, {}, {}
for u, r in ((u, r) for u in units for r in range(1, rounds + 1)):
    log = open(os.path.join(out, f"{u}.{r}.log")).read()
    m = re.search(r"tfstl-build vector_unit=(\S+) lock_step=(\d+)", log)
    unit_of[u] = f"{m.group(1)}, lock step {m.group(2)}" if m else "?"
    bits[u] = sorted(re.findall(r"tfstl-check (nh=\d+ m=\d+) .*?(rho_bits=\S+ grad_norm_bits=\S+)", log))
    # Criterion prints "<id>  time: [low median high]", the id on a line of its own when long.
    scale = {"ns": 1e-3, "µs": 1.0, "us": 1.0, "ms": 1e3, "s": 1e6}
    for m in re.finditer(r"^(\S+)\s+time:\s+\[\S+ \S+ (\S+) (\S+)", log, re.M):
        g, bid = m.group(1).split("/")
        nh, mm = re.match(r"nh(\d+)_m(\d+)", bid).groups()
        t = float(m.group(2)) * scale[m.group(3)]
        k = (u, g, int(nh), int(mm))
        med[k] = min(med.get(k, t), t)
fails, slower = [], []
ref = units[0]
for u in units[1:]:
    if bits[u] != bits[ref]:
        fails.append(f"{u} computes other bits than {ref}")
print("| row | NH | " + " | ".join(f"{u} M=1 µs | M=4 µs | ×" for u in units) + " |")
print("|---|---:|" + "---:|---:|---:|" * len(units))
for g in groups:
    for nh in nhs:
        cells = []
        for u in units:
            a, b = med[(u, g, nh, 1)], med[(u, g, nh, 4)]
            r = b / a
            cells.append(f"{a:.1f} | {b:.1f} | {r:.2f}")
            if r > ratio_max:
                fails.append(f"{u} {g}/nh{nh}: M=4 is {r:.1f}x M=1 (limit {ratio_max})")
        for m in (1, 4):
            for wide in units:
                for narrow in units:
                    if width.get(wide, -1) > width.get(narrow, 9):
                        s = med[(wide, g, nh, m)] / med[(narrow, g, nh, m)]
                        if s > slower_max:
                            slower.append(f"{wide} {g}/nh{nh}_m{m} is {s:.2f}x {narrow}'s time (limit {slower_max})")
        print(f"| {g} | {nh} | " + " | ".join(cells) + " |")
print()
print("builds: " + "; ".join(f"{u} = {unit_of[u]}" for u in units)
      + f"; criterion medians (the fastest of {rounds} round(s)), one core.")
print("bits: " + ("the same in every build" if not any("bits" in f for f in fails) else "DIFFER"))
for f in fails + slower:
    print(f"vector-units.sh: {f}", file=sys.stderr)
if strict:
    fails += slower
sys.exit(1 if check and fails else 0)
EOF
