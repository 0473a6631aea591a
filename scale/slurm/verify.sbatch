#!/usr/bin/env bash
#SBATCH --job-name=tfstl-verify
#SBATCH --cpus-per-task=1
# shellcheck disable=SC2153 # OUT, SHARDS, TFSTL, ... come from OUT/params.env
#
# Statistical verification of a controller blob on a Slurm cluster: TRIALS closed-loop trials
# split over SHARDS array tasks (`tfstl simulate --shard I/SHARDS`), then one merge job that
# runs only when every task succeeded (`--dependency=afterok`) and writes the same table and
# JSON as one unsharded `tfstl simulate` with the same arguments, with the success count and
# the one-sided Clopper–Pearson upper bound on the violation probability per strategy.
#
# Run it from the repository root on a login node (it submits itself; `sbatch verify.sbatch`
# works too and submits from inside a short job):
#
#   OUT=$PWD/verify-h32 scale/slurm/verify.sbatch             # submit the array + the merge
#   OUT=$PWD/verify-h32 scale/slurm/verify.sbatch status      # shards done / missing
#   OUT=$PWD/verify-h32 scale/slurm/verify.sbatch resume      # resubmit what failed + merge
#
# Parameters (environment variables; relative paths are taken from the current folder and
# stored as absolute ones; OUT, TFSTL and WEIGHTS must be on a file system that every compute
# node sees):
#   OUT          result folder (default: ./verify-<blob name>-<TRIALS>); must not exist yet
#                unless resuming
#   TFSTL        the tfstl binary (default: `tfstl` on PATH, else ./target/release/tfstl)
#   WEIGHTS      controller blob (default: weights/coverage-h32.tfw)
#   TRIALS       number of trials (default: 1000000)
#   STRATEGIES   comma-separated strategies (default: tf,tfstar3)
#   SEED         seed of the trial list (default: 0); same seed, same trials, any SHARDS
#   TASK         task name or TOML file (default: coverage)
#   SHARDS       array tasks (default: 64); at most the cluster's MaxArraySize
#   THREADS      CPUs and simulate threads per task (default: 1); more than 1 uses more cores
#                than MaxArraySize tasks could (the results do not depend on it; the step
#                timings then come from cores that run other trials at the same time)
#   MAX_RUNNING  run at most this many tasks at once (default: no limit: --array=0-63%M)
#   TIME         time limit per task, sbatch --time syntax (default: the partition's)
#   SIM_ARGS     more `tfstl simulate` arguments, whitespace-separated (e.g. "--x-cov 11")
#   MERGE_ARGS   more `tfstl merge` arguments (see `tfstl merge --help`)
#   MERGE_JSON   1 (default): also write merged.json (every trial's record: large for 10⁶)
#   SBATCH_ARGS  more sbatch options for both jobs, whitespace-separated
#                (e.g. "--partition=cpu --account=robotics --constraint=avx2")
# Slurm's own input variables (SBATCH_PARTITION, SBATCH_ACCOUNT, SBATCH_QOS, ...) apply too.
#
# Output in OUT:
#   params.env      the parameters above, as submitted (resume and the jobs read them back)
#   jobs            one line per submission: array and merge job ids
#   shards/         `tfstl simulate --out`: one JSON-lines file of per-trial records per shard
#   done/I          written when shard I finished successfully (job id, host, seconds)
#   logs/           shard-I-JOBID.out and merge-JOBID.out (stdout and stderr of each task)
#   merged.txt      `tfstl merge shards`: the table, with the violation bound per strategy
#   merged.json     `tfstl merge shards --json`
#
# Each task runs one simulate on THREADS CPUs (by default one: its step timings then come from
# one core that runs nothing else). The shard count is passed explicitly (`--shard I/SHARDS`),
# not taken from SLURM_ARRAY_TASK_COUNT, because a resubmitted subset of the array (resume)
# has a smaller task count but must run the same slices of the trial list. A shard already
# marked done is never run again in the same OUT. The merge is submitted with
# --kill-on-invalid-dep=yes: when a task fails, Slurm cancels the merge instead of leaving it
# pending forever; `resume` then resubmits the failed shards and a new merge.
set -euo pipefail

say() { printf 'verify.sbatch: %s\n' "$*" >&2; }
die() {
  say "error: $*"
  exit 2
}

# Absolute form of a path (the path need not exist).
absolute() {
  case "$1" in
    /*) printf '%s\n' "$1" ;;
    *) printf '%s/%s\n' "$PWD" "$1" ;;
  esac
}

# "0 1 2 5 7 8" -> "0-2,5,7-8" (an sbatch --array list).
ranges() {
  local out="" start="" prev="" i
  for i in "$@"; do
    if [ -z "$start" ]; then
      start=$i
    elif ((i != prev + 1)); then
      out+="${out:+,}$start$([ "$prev" != "$start" ] && echo "-$prev")"
      start=$i
    fi
    prev=$i
  done
  [ -z "$start" ] || out+="${out:+,}$start$([ "$prev" != "$start" ] && echo "-$prev")"
  printf '%s\n' "$out"
}

load_params() {
  local out=$1
  [ -f "$out/params.env" ] || die "$out/params.env not found: not a folder made by verify.sbatch"
  # shellcheck disable=SC1091
  source "$out/params.env"
}

# Shard indices in 0..SHARDS-1 without a done marker.
missing_shards() {
  local i
  for ((i = 0; i < SHARDS; i++)); do
    [ -e "$OUT/done/$i" ] || echo "$i"
  done
}

# Submits shards "$@" (indices) and a merge that waits for them; appends the ids to OUT/jobs.
submit_jobs() {
  local self=$1
  shift
  local array sbatch_args=() time_args=() array_id merge_id
  array=$(ranges "$@")
  [ -z "${MAX_RUNNING:-}" ] || array+="%$MAX_RUNNING"
  read -ra sbatch_args <<<"${SBATCH_ARGS:-}"
  [ -z "${TIME:-}" ] || time_args=(--time="$TIME")
  array_id=$(sbatch --parsable --job-name=tfstl-verify --array="$array" --cpus-per-task="$THREADS" \
    --output="$OUT/logs/shard-%a-%A.out" "${time_args[@]}" "${sbatch_args[@]}" \
    "$self" shard "$OUT")
  array_id=${array_id%%;*}
  merge_id=$(sbatch --parsable --job-name=tfstl-verify-merge --cpus-per-task=1 \
    --dependency=afterok:"$array_id" --kill-on-invalid-dep=yes \
    --output="$OUT/logs/merge-%j.out" "${time_args[@]}" "${sbatch_args[@]}" \
    "$self" merge "$OUT")
  merge_id=${merge_id%%;*}
  echo "array=$array_id merge=$merge_id shards=$array" >>"$OUT/jobs"
  say "submitted shards $array of $SHARDS as job $array_id, merge as job $merge_id (after all succeed)"
  say "watch: squeue -j $array_id,$merge_id    result: $OUT/merged.txt"
  # The last line, for scripts: the two job ids.
  echo "$array_id $merge_id"
}

submit() {
  local self=$1
  local tfstl=${TFSTL:-}
  if [ -z "$tfstl" ]; then
    tfstl=$(command -v tfstl || echo target/release/tfstl)
  fi
  case "$tfstl" in
    */*) tfstl=$(absolute "$tfstl") ;;
    *) tfstl=$(command -v "$tfstl") || die "TFSTL: no '$tfstl' on PATH" ;;
  esac
  [ -x "$tfstl" ] || die "no tfstl binary at $tfstl (build it: cargo build --release -p tfstl-tools, or set TFSTL)"
  local weights=${WEIGHTS:-weights/coverage-h32.tfw}
  weights=$(absolute "$weights")
  [ -f "$weights" ] || die "WEIGHTS: $weights does not exist"
  local trials=${TRIALS:-1000000} shards=${SHARDS:-64} seed=${SEED:-0} threads=${THREADS:-1}
  [[ $trials =~ ^[1-9][0-9]*$ ]] || die "TRIALS must be a whole number >= 1, not '$trials'"
  [[ $shards =~ ^[1-9][0-9]*$ ]] || die "SHARDS must be a whole number >= 1, not '$shards'"
  [[ $seed =~ ^[0-9]+$ ]] || die "SEED must be a whole number >= 0, not '$seed'"
  [[ $threads =~ ^[1-9][0-9]*$ ]] || die "THREADS must be a whole number >= 1, not '$threads'"
  [ -z "${MAX_RUNNING:-}" ] || [[ $MAX_RUNNING =~ ^[1-9][0-9]*$ ]] \
    || die "MAX_RUNNING must be a whole number >= 1"
  local task=${TASK:-coverage}
  case "$task" in *.toml | */*) task=$(absolute "$task") ;; esac
  local out=${OUT:-verify-$(basename "$weights" .tfw)-$trials}
  out=$(absolute "$out")
  [ ! -e "$out/params.env" ] \
    || die "$out already holds a run (resume it: OUT=$out $self resume; or choose another OUT)"
  mkdir -p "$out"/{shards,done,logs}
  {
    printf '# Written by verify.sbatch on %s; read back by its jobs and by resume.\n' "$(date -u +%FT%TZ)"
    printf '%s=%q\n' OUT "$out" TFSTL "$tfstl" WEIGHTS "$weights" TRIALS "$trials" \
      STRATEGIES "${STRATEGIES:-tf,tfstar3}" SEED "$seed" TASK "$task" SHARDS "$shards" THREADS "$threads" \
      SIM_ARGS "${SIM_ARGS:-}" MERGE_ARGS "${MERGE_ARGS:-}" MERGE_JSON "${MERGE_JSON:-1}"
  } >"$out/params.env"
  load_params "$out"
  # shellcheck disable=SC2046
  submit_jobs "$self" $(seq 0 $((SHARDS - 1)))
}

resume() {
  local self=$1
  [ -n "${OUT:-}" ] || die "set OUT to the folder of the run to resume"
  load_params "$(absolute "$OUT")"
  local missing
  missing=$(missing_shards)
  if [ -z "$missing" ] && [ -s "$OUT/merged.txt" ]; then
    say "nothing to do: all $SHARDS shards done and merged ($OUT/merged.txt)"
    return 0
  fi
  if [ -z "$missing" ]; then
    say "all $SHARDS shards done: submitting the merge only"
    local id sbatch_args=()
    read -ra sbatch_args <<<"${SBATCH_ARGS:-}"
    id=$(sbatch --parsable --job-name=tfstl-verify-merge --cpus-per-task=1 \
      --output="$OUT/logs/merge-%j.out" "${sbatch_args[@]}" "$self" merge "$OUT")
    id=${id%%;*}
    echo "array= merge=$id shards=" >>"$OUT/jobs"
    echo "none $id"
    return 0
  fi
  say "resubmitting $(wc -w <<<"$missing") of $SHARDS shards"
  # shellcheck disable=SC2086
  submit_jobs "$self" $missing
}

status() {
  [ -n "${OUT:-}" ] || die "set OUT to the folder of the run"
  load_params "$(absolute "$OUT")"
  local missing n
  missing=$(missing_shards)
  n=$(wc -w <<<"$missing")
  say "$OUT: $((SHARDS - n)) of $SHARDS shards done"
  # shellcheck disable=SC2086
  [ "$n" = 0 ] || say "missing: $(ranges $missing)"
  if [ -s "$OUT/merged.txt" ]; then say "merged: $OUT/merged.txt"; else say "not merged yet"; fi
  [ ! -s "$OUT/jobs" ] || say "jobs: $(tail -n 1 "$OUT/jobs")"
}

# One array task: the shard SLURM_ARRAY_TASK_ID of SHARDS.
shard() {
  load_params "$1"
  local i=${SLURM_ARRAY_TASK_ID:?shard runs as a Slurm array task}
  ((i >= 0 && i < SHARDS)) || die "array index $i outside 0..$((SHARDS - 1))"
  if [ -e "$OUT/done/$i" ]; then
    say "shard $i/$SHARDS already done ($(cat "$OUT/done/$i")): skipped"
    return 0
  fi
  local extra=()
  read -ra extra <<<"$SIM_ARGS"
  say "shard $i/$SHARDS on $(hostname): $TRIALS trials of $WEIGHTS, seed $SEED, $STRATEGIES"
  local t0=$SECONDS
  "$TFSTL" simulate --weights "$WEIGHTS" --task "$TASK" --trials "$TRIALS" --seed "$SEED" \
    --strategies "$STRATEGIES" --threads "$THREADS" --shard "$i/$SHARDS" --out "$OUT/shards" \
    "${extra[@]}"
  echo "job ${SLURM_JOB_ID:-?} host $(hostname) seconds $((SECONDS - t0))" >"$OUT/done/$i.tmp"
  mv "$OUT/done/$i.tmp" "$OUT/done/$i"
}

# The merge job: every shard must be done; writes merged.txt (and merged.json).
merge() {
  load_params "$1"
  local missing extra=()
  missing=$(missing_shards)
  # shellcheck disable=SC2086
  [ -z "$missing" ] || die "shards not done: $(ranges $missing) (OUT=$OUT $0 resume)"
  read -ra extra <<<"$MERGE_ARGS"
  "$TFSTL" merge "$OUT/shards" "${extra[@]}" >"$OUT/merged.txt.tmp"
  if [ "$MERGE_JSON" = 1 ]; then
    "$TFSTL" merge "$OUT/shards" --json "${extra[@]}" >"$OUT/merged.json.tmp"
    mv "$OUT/merged.json.tmp" "$OUT/merged.json"
  fi
  mv "$OUT/merged.txt.tmp" "$OUT/merged.txt"
  cat "$OUT/merged.txt"
}

# As a batch job the script runs from a copy in Slurm's spool, in the folder sbatch was run
# from; relative paths mean that folder.
[ "${ENVIRONMENT:-}" != BATCH ] || [ -z "${SLURM_SUBMIT_DIR:-}" ] || cd "$SLURM_SUBMIT_DIR"
self=$(absolute "$0")
case "${1:-submit}" in
  submit) submit "$self" ;;
  resume) resume "$self" ;;
  status) status ;;
  shard) shard "${2:?shard OUT}" ;;
  merge) merge "${2:?merge OUT}" ;;
  *) die "unknown mode '$1' (submit, status, resume; shard and merge are run by Slurm)" ;;
esac
