#!/usr/bin/env bash
#SBATCH --job-name=tfstl-ablation
#SBATCH --cpus-per-task=1
# shellcheck disable=SC2153 # OUT, RUNS, TFSTL, ... come from OUT/params.env
#
# The paper's γ and K ablations at the paper's size on a Slurm cluster: one `tfstl train` per
# array task (task I trains run I of a sweep file, `--set-from-index`), then one report job,
# run only when every training succeeded (`--dependency=afterok`): `tfstl report --models`
# builds the γ/K ablation section (and the paper's other experiments) from those models.
#
# Run it from the repository root on a login node (it submits itself; `sbatch ablation.sbatch`
# works too and submits from inside a short job):
#
#   OUT=$PWD/ablation scale/slurm/ablation.sbatch            # submit the trainings + report
#   OUT=$PWD/ablation scale/slurm/ablation.sbatch status     # runs done / missing
#   OUT=$PWD/ablation scale/slurm/ablation.sbatch resume     # resubmit what failed + report
#
# Parameters (environment variables; relative paths are taken from the current folder and
# stored as absolute ones; OUT, TFSTL, CONFIG and what it refers to must be on a file system
# every compute node sees):
#   OUT          result folder (default: ./ablation); must not exist yet unless resuming
#   TFSTL        the tfstl binary (default: `tfstl` on PATH, else ./target/release/tfstl)
#   CONFIG       base training config (default: weights/coverage-h128-cnn.toml, the paper's
#                architecture); its relative paths (demos) stay relative to its folder
#   SWEEP        sweep file (default: scale/ablation-sweep.toml); copied to OUT/sweep.toml
#                at submission, so array index I always means the same run
#   CPUS         threads per training and for the report (default: 8); the trained blob
#                does not depend on it
#   TIME         time limit per training, sbatch --time syntax (default: the partition's)
#   REPORT_TIME  time limit of the report job (default: TIME)
#   MAX_RUNNING  run at most this many trainings at once (default: no limit)
#   TRAIN_ARGS   more `tfstl train` arguments, whitespace-separated (e.g. "--set seed=2")
#   REPORT_ARGS  more `tfstl report` arguments (e.g. "--weights W.tfw --seed 1")
#   SBATCH_ARGS  more sbatch options for both jobs, whitespace-separated
#                (e.g. "--partition=cpu --account=robotics --mem=8G")
# Slurm's own input variables (SBATCH_PARTITION, SBATCH_ACCOUNT, SBATCH_QOS, ...) apply too.
#
# Output in OUT:
#   params.env, sweep.toml, jobs   the submission (read back by the jobs and by resume)
#   models/      NAME.tfw, NAME.toml, NAME.report.json, NAME.metrics.json, NAME.png per run
#                (NAME.ckpt while one trains)
#   done/NAME    written when run NAME finished training (job id, host, seconds)
#   logs/        train-I-JOBID.out, report-JOBID.out
#   report/      `tfstl report --models models --out report`: report.md and its figures
#
# A training whose checkpoint (models/NAME.ckpt) is there continues from it (`--resume`), so
# a task killed by its time limit or by preemption loses at most the epochs since the last
# checkpoint when it is resubmitted (`resume`, or Slurm's own requeue). A run marked done is
# never trained again in the same OUT. The report job is submitted with
# --kill-on-invalid-dep=yes: when a training fails, Slurm cancels it instead of leaving it
# pending; `resume` resubmits the failed runs and a new report.
set -euo pipefail

say() { printf 'ablation.sbatch: %s\n' "$*" >&2; }
die() {
  say "error: $*"
  exit 2
}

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

# The names of the sweep's runs, in order (the `name` of each `[[run]]`).
run_names() {
  awk '
    /^[[:space:]]*\[\[run\]\][[:space:]]*(#.*)?$/ { n++; want = 1; next }
    /^[[:space:]]*\[/ { want = 0 }
    want && /^[[:space:]]*name[[:space:]]*=/ {
      v = $0
      sub(/^[^=]*=[[:space:]]*"/, "", v)
      sub(/".*$/, "", v)
      names[n] = v
      want = 0
    }
    END { for (i = 1; i <= n; i++) print (i in names) ? names[i] : "" }
  ' "$1"
}

load_params() {
  [ -f "$1/params.env" ] || die "$1/params.env not found: not a folder made by ablation.sbatch"
  # shellcheck disable=SC1091
  source "$1/params.env"
  mapfile -t NAMES < <(run_names "$OUT/sweep.toml")
}

missing_runs() {
  local i
  for ((i = 0; i < ${#NAMES[@]}; i++)); do
    [ -e "$OUT/done/${NAMES[$i]}" ] || echo "$i"
  done
}

submit_report() {
  local self=$1 dep=$2 sbatch_args=() time_args=() id
  read -ra sbatch_args <<<"${SBATCH_ARGS:-}"
  [ -z "${REPORT_TIME:-}" ] || time_args=(--time="$REPORT_TIME")
  local deps=()
  [ -z "$dep" ] || deps=(--dependency=afterok:"$dep" --kill-on-invalid-dep=yes)
  id=$(sbatch --parsable --job-name=tfstl-ablation-report --cpus-per-task="$CPUS" "${deps[@]}" \
    --output="$OUT/logs/report-%j.out" "${time_args[@]}" "${sbatch_args[@]}" \
    "$self" report "$OUT")
  echo "${id%%;*}"
}

# Submits the trainings "$@" (run indices) and a report that waits for them.
submit_jobs() {
  local self=$1
  shift
  local array sbatch_args=() time_args=() array_id report_id
  array=$(ranges "$@")
  [ -z "${MAX_RUNNING:-}" ] || array+="%$MAX_RUNNING"
  read -ra sbatch_args <<<"${SBATCH_ARGS:-}"
  [ -z "${TIME:-}" ] || time_args=(--time="$TIME")
  array_id=$(sbatch --parsable --job-name=tfstl-ablation --array="$array" \
    --cpus-per-task="$CPUS" --output="$OUT/logs/train-%a-%A.out" "${time_args[@]}" \
    "${sbatch_args[@]}" "$self" train "$OUT")
  array_id=${array_id%%;*}
  report_id=$(submit_report "$self" "$array_id")
  echo "array=$array_id report=$report_id runs=$array" >>"$OUT/jobs"
  say "submitted runs $array of ${#NAMES[@]} as job $array_id, report as job $report_id (after all succeed)"
  say "watch: squeue -j $array_id,$report_id    result: $OUT/report/report.md"
  echo "$array_id $report_id"
}

find_tfstl() {
  local t=${TFSTL:-}
  [ -n "$t" ] || t=$(command -v tfstl || echo target/release/tfstl)
  case "$t" in
    */*) t=$(absolute "$t") ;;
    *) t=$(command -v "$t") || die "TFSTL: no '$t' on PATH" ;;
  esac
  [ -x "$t" ] || die "no tfstl binary at $t (build it: cargo build --release -p tfstl-tools, or set TFSTL)"
  echo "$t"
}

submit() {
  local self=$1 tfstl config sweep cpus out
  tfstl=$(find_tfstl)
  config=$(absolute "${CONFIG:-weights/coverage-h128-cnn.toml}")
  [ -f "$config" ] || die "CONFIG: $config does not exist"
  sweep=$(absolute "${SWEEP:-scale/ablation-sweep.toml}")
  [ -f "$sweep" ] || die "SWEEP: $sweep does not exist"
  cpus=${CPUS:-8}
  [[ $cpus =~ ^[1-9][0-9]*$ ]] || die "CPUS must be a whole number >= 1, not '$cpus'"
  [ -z "${MAX_RUNNING:-}" ] || [[ $MAX_RUNNING =~ ^[1-9][0-9]*$ ]] \
    || die "MAX_RUNNING must be a whole number >= 1"
  local names
  mapfile -t names < <(run_names "$sweep")
  ((${#names[@]})) || die "$sweep has no [[run]]"
  local n
  for n in "${names[@]}"; do
    [[ $n =~ ^[A-Za-z0-9._-]+$ ]] || die "$sweep: a run has no valid name ('$n')"
  done
  [ "$(printf '%s\n' "${names[@]}" | sort -u | wc -l)" = "${#names[@]}" ] \
    || die "$sweep: run names repeat"
  out=$(absolute "${OUT:-ablation}")
  [ ! -e "$out/params.env" ] \
    || die "$out already holds a run (resume it: OUT=$out $self resume; or choose another OUT)"
  mkdir -p "$out"/{models,done,logs}
  cp "$sweep" "$out/sweep.toml"
  {
    printf '# Written by ablation.sbatch on %s; read back by its jobs and by resume.\n' "$(date -u +%FT%TZ)"
    printf '%s=%q\n' OUT "$out" TFSTL "$tfstl" CONFIG "$config" CPUS "$cpus" \
      TRAIN_ARGS "${TRAIN_ARGS:-}" REPORT_ARGS "${REPORT_ARGS:-}"
  } >"$out/params.env"
  load_params "$out"
  # shellcheck disable=SC2046
  submit_jobs "$self" $(seq 0 $((${#NAMES[@]} - 1)))
}

resume() {
  local self=$1 missing
  [ -n "${OUT:-}" ] || die "set OUT to the folder of the run to resume"
  load_params "$(absolute "$OUT")"
  missing=$(missing_runs)
  if [ -z "$missing" ] && [ -s "$OUT/report/report.md" ]; then
    say "nothing to do: all ${#NAMES[@]} runs trained and reported ($OUT/report/report.md)"
    return 0
  fi
  if [ -z "$missing" ]; then
    say "all ${#NAMES[@]} runs trained: submitting the report only"
    local id
    id=$(submit_report "$self" "")
    echo "array= report=$id runs=" >>"$OUT/jobs"
    echo "none $id"
    return 0
  fi
  say "resubmitting $(wc -w <<<"$missing") of ${#NAMES[@]} runs"
  # shellcheck disable=SC2086
  submit_jobs "$self" $missing
}

status() {
  [ -n "${OUT:-}" ] || die "set OUT to the folder of the run"
  load_params "$(absolute "$OUT")"
  local missing i
  missing=$(missing_runs)
  say "$OUT: $((${#NAMES[@]} - $(wc -w <<<"$missing"))) of ${#NAMES[@]} runs trained"
  for i in $missing; do
    if [ -e "$OUT/models/${NAMES[$i]}.ckpt" ]; then
      say "  run $i ${NAMES[$i]}: checkpoint (resumes from it)"
    else
      say "  run $i ${NAMES[$i]}: not started or failed before its first checkpoint"
    fi
  done
  if [ -s "$OUT/report/report.md" ]; then say "report: $OUT/report/report.md"; else say "no report yet"; fi
  [ ! -s "$OUT/jobs" ] || say "jobs: $(tail -n 1 "$OUT/jobs")"
}

# One array task: run SLURM_ARRAY_TASK_ID of the sweep.
train() {
  load_params "$1"
  local i=${SLURM_ARRAY_TASK_ID:?train runs as a Slurm array task}
  ((i >= 0 && i < ${#NAMES[@]})) || die "array index $i outside 0..$((${#NAMES[@]} - 1))"
  local name=${NAMES[$i]}
  if [ -e "$OUT/done/$name" ]; then
    say "run $i ($name) already trained ($(cat "$OUT/done/$name")): skipped"
    return 0
  fi
  local extra=() resume=()
  read -ra extra <<<"$TRAIN_ARGS"
  [ ! -e "$OUT/models/$name.ckpt" ] || resume=(--resume)
  say "run $i ($name) on $(hostname), $CPUS threads${resume:+, continuing from its checkpoint}"
  local t0=$SECONDS
  # --set-from-index takes the run from SLURM_ARRAY_TASK_ID.
  "$TFSTL" train --config "$CONFIG" --set-from-index "$OUT/sweep.toml" --threads "$CPUS" \
    --quiet -o "$OUT/models" "${resume[@]}" "${extra[@]}"
  [ -s "$OUT/models/$name.tfw" ] || die "training exited 0 but wrote no $OUT/models/$name.tfw"
  echo "job ${SLURM_JOB_ID:-?} host $(hostname) seconds $((SECONDS - t0))" >"$OUT/done/$name.tmp"
  mv "$OUT/done/$name.tmp" "$OUT/done/$name"
}

# The report job: every run must be trained.
report() {
  load_params "$1"
  local missing extra=()
  missing=$(missing_runs)
  # shellcheck disable=SC2086
  [ -z "$missing" ] || die "runs not trained: $(ranges $missing) (OUT=$OUT $0 resume)"
  read -ra extra <<<"$REPORT_ARGS"
  "$TFSTL" report --models "$OUT/models" --out "$OUT/report" --threads "$CPUS" "${extra[@]}"
}

[ "${ENVIRONMENT:-}" != BATCH ] || [ -z "${SLURM_SUBMIT_DIR:-}" ] || cd "$SLURM_SUBMIT_DIR"
self=$(absolute "$0")
case "${1:-submit}" in
  submit) submit "$self" ;;
  resume) resume "$self" ;;
  status) status ;;
  train) train "${2:?train OUT}" ;;
  report) report "${2:?report OUT}" ;;
  *) die "unknown mode '$1' (submit, status, resume; train and report are run by Slurm)" ;;
esac
