#!/usr/bin/env bash
# The cluster path under Slurm itself: brings up the single-node Slurm of local-cluster.sh,
# submits scale/slurm/verify.sbatch (a SHARDS-task array of `tfstl simulate --shard` plus the
# merge that depends on it), waits for both, and checks the merged JSON against one unsharded
# `tfstl simulate --json` with the same arguments. The cluster comes down on every exit.
#
#   scale/slurm/ci-check.sh [--tfstl PATH] [--trials N] [--shards N]
#   scale/slurm/ci-check.sh --stand-in
#
# It also checks recovery: the first attempt at one shard fails on purpose (a wrapper around
# the command, in the work folder), so Slurm must cancel the dependent merge; `verify.sbatch
# resume` must then rerun only that shard and a new merge, whose result must still equal the
# unsharded run. The comparison ignores what depends on the clock or the machine (every
# "timing", "seconds", "threads", "plots" and "shards" key, wherever it is); and it must tell
# a different seed apart, so it can fail.
#
# --stand-in runs the same Slurm path with a small stand-in for `tfstl simulate --shard` and
# `tfstl merge` (written to the work folder: seeded per-trial records, shard files, a merge
# that checks completeness, consistency and overlap) for a tfstl without those commands.
#
# Environment: TFSTL_SLURM_DIR (default /tmp/tfstl-slurm-ci) and TFSTL_SLURM_PORT (default
# 16827) for the cluster, so a local cluster of one's own is left alone; CI_WAIT: seconds to
# wait for each job (default 600). Needs root (local-cluster.sh) and jq (installed when
# missing).
set -euo pipefail
cd "$(dirname "$0")/../.."
repo=$PWD

stand_in=0
tfstl=${TFSTL:-}
trials=10
shards=4
while [ $# -gt 0 ]; do
  case "$1" in
    --stand-in) stand_in=1 ;;
    --tfstl)
      tfstl=${2:?--tfstl PATH}
      shift
      ;;
    --trials)
      trials=${2:?--trials N}
      shift
      ;;
    --shards)
      shards=${2:?--shards N}
      shift
      ;;
    *)
      echo "usage: $0 [--stand-in] [--tfstl PATH] [--trials N] [--shards N]" >&2
      exit 2
      ;;
  esac
  shift
done
[[ $trials =~ ^[1-9][0-9]*$ && $shards =~ ^[1-9][0-9]*$ ]] || {
  echo "ci-check: --trials and --shards take whole numbers >= 1" >&2
  exit 2
}
((shards >= 2)) || {
  echo "ci-check: --shards must be >= 2 (one shard fails on purpose)" >&2
  exit 2
}

export TFSTL_SLURM_DIR=${TFSTL_SLURM_DIR:-/tmp/tfstl-slurm-ci}
export TFSTL_SLURM_PORT=${TFSTL_SLURM_PORT:-16827}
wait_s=${CI_WAIT:-600}
cluster=$repo/scale/slurm/local-cluster.sh
verify=$repo/scale/slurm/verify.sbatch
t_start=$SECONDS

say() { printf 'ci-check: %s\n' "$*" >&2; }
fail() {
  say "FAILED: $*"
  exit 1
}

work=$(mktemp -d "${TMPDIR:-/tmp}/tfstl-ci-check.XXXXXX")
cleanup() {
  local rc=$?
  set +e
  if [ "$rc" != 0 ]; then
    local f
    for f in "$work"/verify/logs/* "$TFSTL_SLURM_DIR"/log/slurmctld.log; do
      [ -s "$f" ] || continue
      say "--- last lines of $f"
      tail -n 20 "$f" >&2
    done
  fi
  "$cluster" down
  rm -rf "$work"
  say "$([ "$rc" = 0 ] && echo passed || echo failed) in $((SECONDS - t_start))s"
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

if ! command -v jq >/dev/null 2>&1; then
  say "installing jq"
  export DEBIAN_FRONTEND=noninteractive
  apt_jq() { timeout 600 apt-get install -y -qq --no-install-recommends jq >/dev/null; }
  apt_jq || { timeout 600 apt-get update -qq && apt_jq; } || fail "apt-get install jq failed"
fi

mkdir -p "$work/bin"
if [ "$stand_in" = 1 ]; then
  real=$work/bin/tfstl-stand-in
  # The stand-in: the interface of `simulate --shard I/N --out DIR` and `merge DIR [--json]`
  # on made-up but seeded trials (ρ of trial t and strategy k is a fixed function of the
  # seed, t and k), with a clock-dependent "seconds" and "timing" that the check must ignore.
  cat >"$real" <<'STANDIN'
#!/usr/bin/env bash
set -euo pipefail
die() { echo "tfstl-stand-in: $*" >&2; exit 2; }
# ρ per trial: a fixed function of (seed, trial, strategy number).
records='[range($i; $n; $k) as $t | {index: $t,
  runs: [$strategies | split(",") | to_entries[] | {strategy: .value,
    rho: ((((($seed * 7919 + $t * 104729 + .key * 1299709) % 1000) - 80) / 1000)),
    timing: {wall: {median_ms: $clock}}}]}]'
summary='{blob: $blob, task: $task, seed: $seed, trials: $n, strategies: $strategies,
  summary: [$strategies | split(",")[] as $s | [$results[] | .runs[] | select(.strategy == $s) | .rho]
    | {strategy: $s, trials: length, successes: map(select(. > 0)) | length, min_rho: min,
       timing: {wall: {median_ms: $clock}}}],
  results: $results, seconds: $clock, threads: 1}'
clock=$(date +%N)
cmd=${1:-}; shift || true
case "$cmd" in
  simulate)
    weights= task=coverage trials= seed=0 strategies= shard= out= json=0
    while [ $# -gt 0 ]; do
      case "$1" in
        --weights) weights=$2; shift ;;
        --task) task=$2; shift ;;
        --trials) trials=$2; shift ;;
        --seed) seed=$2; shift ;;
        --strategies) strategies=$2; shift ;;
        --threads) shift ;;
        --shard) shard=$2; shift ;;
        --out) out=$2; shift ;;
        --json) json=1 ;;
        *) die "unexpected argument '$1'" ;;
      esac
      shift
    done
    [ -f "$weights" ] || die "--weights: $weights not found"
    [[ $trials =~ ^[1-9][0-9]*$ ]] || die "--trials: '$trials'"
    blob=$(sha256sum "$weights" | cut -c1-16)
    args=(--arg blob "$blob" --arg task "$task" --argjson seed "$seed" --argjson n "$trials"
      --arg strategies "$strategies" --argjson clock "$clock")
    if [ -n "$shard" ]; then
      [[ $shard =~ ^([0-9]+)/([1-9][0-9]*)$ ]] || die "--shard I/N: '$shard'"
      i=${BASH_REMATCH[1]} k=${BASH_REMATCH[2]}
      ((i < k)) || die "--shard: index $i >= $k"
      [ -n "$out" ] || die "--shard needs --out DIR"
      mkdir -p "$out"
      f="$out/shard-$i-of-$k.jsonl"
      {
        jq -cn "${args[@]}" --argjson i "$i" --argjson k "$k" \
          '{blob: $blob, task: $task, seed: $seed, trials: $n, strategies: $strategies, shard: $i, of: $k}'
        jq -cn "${args[@]}" --argjson i "$i" --argjson k "$k" "$records | .[]"
      } >"$f.tmp"
      mv "$f.tmp" "$f"
    else
      [ "$json" = 1 ] || die "the stand-in prints JSON only (--json)"
      results=$(jq -cn "${args[@]}" --argjson i 0 --argjson k 1 "$records")
      jq -n "${args[@]}" --argjson results "$results" "$summary"
    fi
    ;;
  merge)
    dir=${1:?merge DIR}; shift
    json=0
    for a in "$@"; do [ "$a" = --json ] && json=1 || die "unexpected argument '$a'"; done
    shopt -s nullglob
    files=("$dir"/shard-*-of-*.jsonl)
    [ ${#files[@]} -gt 0 ] || die "$dir: no shard files"
    headers=$(for f in "${files[@]}"; do head -n 1 "$f"; done | jq -cs .)
    jq -e 'map(del(.shard)) | unique | length == 1' <<<"$headers" >/dev/null \
      || die "$dir: shards of different runs (blob, seed, trials, strategies or N differ)"
    jq -e '(map(.shard) | sort) == [range(.[0].of)]' <<<"$headers" >/dev/null \
      || die "$dir: shards missing or repeated: have $(jq -c 'map(.shard) | sort' <<<"$headers")"
    results=$(for f in "${files[@]}"; do tail -n +2 "$f"; done | jq -cs 'sort_by(.index)')
    h=$(jq -c '.[0]' <<<"$headers")
    jq -e --argjson h "$h" 'map(.index) == [range($h.trials)]' <<<"$results" >/dev/null \
      || die "$dir: trials missing or repeated"
    v=$(jq -n --arg blob "$(jq -r .blob <<<"$h")" --arg task "$(jq -r .task <<<"$h")" \
      --argjson seed "$(jq .seed <<<"$h")" --argjson n "$(jq .trials <<<"$h")" \
      --arg strategies "$(jq -r .strategies <<<"$h")" --argjson clock "$clock" \
      --argjson results "$results" "$summary")
    if [ "$json" = 1 ]; then echo "$v"; else jq -r '.summary[] | "\(.strategy) \(.successes)/\(.trials) min rho \(.min_rho)"' <<<"$v"; fi
    ;;
  *) die "unknown command '$cmd'" ;;
esac
STANDIN
  chmod +x "$real"
  say "stand-in for tfstl simulate --shard / merge: $real"
else
  real=${tfstl:-${CARGO_TARGET_DIR:-target}/release/tfstl}
  case "$real" in /*) ;; *) real=$repo/$real ;; esac
  [ -x "$real" ] || fail "no tfstl at $real (cargo build --release -p tfstl-tools, or --tfstl PATH)"
  "$real" merge --help >/dev/null 2>&1 || fail "$real has no merge command (run with --stand-in)"
fi

# The first attempt at shard 1 fails; every other call runs the real command.
fail_shard=1
cat >"$work/bin/tfstl" <<EOF
#!/usr/bin/env bash
if [ "\${1:-}" = simulate ] && [[ " \$* " == *" --shard $fail_shard/"* ]] && mkdir "$work/failed-once" 2>/dev/null; then
  echo "ci-check: shard $fail_shard fails on purpose (first attempt)" >&2
  exit 1
fi
exec "$real" "\$@"
EOF
chmod +x "$work/bin/tfstl"

"$cluster" up
eval "$("$cluster" env)"

# Waits until no task of job ID is pending or running; prints each task's final state.
wait_job() {
  local id=$1 end=$((SECONDS + wait_s))
  while [ -n "$(squeue -h -j "$id" -t PD,CF,R,CG,S -o %i 2>/dev/null)" ]; do
    ((SECONDS < end)) || fail "job $id still queued or running after ${wait_s}s"
    sleep 0.5
  done
  scontrol -o show job "$id" | sed -n 's/.*JobState=\([A-Z_]*\).*/\1/p' | sort | uniq -c | tr -s ' ' \
    | sed 's/^ //' | paste -sd, -
}

# State of array task I of job ID.
task_state() {
  scontrol -o show job "$1" | grep -E "ArrayTaskId=$2( |$)" | sed -n 's/.*JobState=\([A-Z_]*\).*/\1/p'
}

export OUT=$work/verify TFSTL=$work/bin/tfstl WEIGHTS=weights/coverage-h32.tfw TRIALS=$trials \
  SHARDS=$shards STRATEGIES=tf,tfstar3 SEED=7 TASK=coverage
say "submitting $shards shards of $trials trials (shard $fail_shard fails once)"
ids=$("$verify") || fail "verify.sbatch did not submit"
read -r array merge <<<"$(tail -n 1 <<<"$ids")"
[[ $array =~ ^[0-9]+$ && $merge =~ ^[0-9]+$ ]] || fail "verify.sbatch printed no job ids"
say "array $array: $(wait_job "$array")"
[ "$(task_state "$array" "$fail_shard")" = FAILED ] || fail "shard $fail_shard should have failed"
for ((i = 0; i < shards; i++)); do
  [ "$i" = "$fail_shard" ] || [ "$(task_state "$array" "$i")" = COMPLETED ] \
    || fail "shard $i: $(task_state "$array" "$i"), expected COMPLETED"
done
say "merge $merge: $(wait_job "$merge")"
scontrol -o show job "$merge" | grep -q 'JobState=CANCELLED' \
  || fail "the merge should have been cancelled (its dependency failed)"
[ ! -e "$OUT/merged.json" ] || fail "merged.json written although a shard failed"

say "resume"
ids=$("$verify" resume) || fail "verify.sbatch resume did not submit"
read -r array merge <<<"$(tail -n 1 <<<"$ids")"
scontrol -o show job "$array" | grep -q "ArrayTaskId=$fail_shard " \
  || fail "resume should resubmit shard $fail_shard only"
[ "$(scontrol -o show job "$array" | wc -l)" = 1 ] || fail "resume resubmitted more than one shard"
say "array $array: $(wait_job "$array")"
say "merge $merge: $(wait_job "$merge")"
scontrol -o show job "$merge" | grep -q 'JobState=COMPLETED' || fail "merge did not complete"
for ((i = 0; i < shards; i++)); do
  [ -s "$OUT/done/$i" ] || fail "no done marker for shard $i"
done
[ "$(cut -d' ' -f2 "$OUT"/done/* | sort -u | wc -l)" = "$shards" ] \
  || fail "the shards did not run as $shards separate jobs"
[ -s "$OUT/merged.txt" ] || fail "merged.txt is empty"
st=$("$verify" status 2>&1)
grep -q "$shards of $shards shards done" <<<"$st" || fail "status disagrees: $st"

# What is compared: everything but what depends on the clock or the machine.
strip='walk(if type == "object" then del(.timing, .seconds, .threads, .plots, .shards) else . end)'
unsharded() {
  (cd "$work" && "$real" simulate --weights "$repo/$WEIGHTS" --task "$TASK" --trials "$TRIALS" \
    --seed "$1" --strategies "$STRATEGIES" --threads 1 --json) >"$2.raw"
  jq -S "$strip" "$2.raw" >"$2"
}
jq -S "$strip" "$OUT/merged.json" >"$work/merged.json"
unsharded "$SEED" "$work/unsharded.json"
unsharded $((SEED + 1)) "$work/other-seed.json"
# jq reads numbers as doubles, and the per-trial disturbance seeds are 64-bit: compare their
# digits as written, in order, too.
seeds() { grep -oE '"seed": *[0-9]+' "$1" | tr -d ' '; }
cmp -s <(seeds "$OUT/merged.json") <(seeds "$work/unsharded.json.raw") \
  || fail "the seeds in the merged JSON differ from the unsharded run's (digit for digit)"
if ! diff -q "$work/merged.json" "$work/unsharded.json" >/dev/null; then
  diff "$work/merged.json" "$work/unsharded.json" | head -n 40 >&2
  fail "merged result differs from the unsharded run"
fi
! diff -q "$work/merged.json" "$work/other-seed.json" >/dev/null \
  || fail "the comparison cannot tell seed $SEED from seed $((SEED + 1))"
n=$(jq '[.. | objects | select(has("rho"))] | length' "$work/merged.json")
((n > 0)) || fail "merged JSON holds no per-trial rho"
say "merged = unsharded ($trials trials, $shards shards, $n per-strategy records; seed $((SEED + 1)) differs)"
