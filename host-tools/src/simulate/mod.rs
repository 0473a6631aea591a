//! `tfstl simulate`: closed-loop evaluation of a blob's controller on random environments and
//! initial states, under the plant's disturbance, for each strategy of the paper.
//!
//! A *trial* is one environment, one initial state, one plant-disturbance sequence and one
//! seed for the controller's own Monte-Carlo samples, all drawn from the trial's index and the
//! run's seed ([`sample_trials`]); every strategy of a trial sees exactly these. Per strategy
//! the run records the executed trajectory, its exact robustness ρ (success is ρ > 0), how
//! many steps adapted (TF*: took at least one gradient step; baseline: ran the optimiser) and
//! the time of every control step, measured around the strategy's `step` call alone (the plant
//! and the bookkeeping are outside it), as wall-clock time and as the CPU time of the calling
//! thread (which leaves out time spent waiting for a core on a busy machine). The same seed
//! gives the same
//! trajectories and table, whatever `--threads` (timings aside).
//!
//! Default controller: `weights/coverage-h128-cnn.tfw`, the paper-size model (LSTM 128, CNN
//! encoder over the 4 × 480 × 480 environment image), since this command reproduces the
//! paper's evaluation; `--weights weights/coverage-h32.tfw` runs the MCU-size one.

pub mod merged;
pub mod plot;
pub mod stats;
mod trials;

pub use stats::{StrategySummary, Timing, TimingSummary};

pub use crate::closed_loop::{ALL_STRATEGIES, StrategyKind};
use crate::shard::{
    self, Header, RunKey, RunOutcome, ShardId, ShardWriter, StrategyTiming, StrategyTotals,
    Verification,
};
use crate::table::Table;
use crate::task::{Env, Task};
use crate::tfw::{TfwFile, WeightsError};
use std::path::{Path, PathBuf};
use tfstl::dynamics::Dynamics;
use tfstl::model::{NU, NX};
use tfstl::rng::Rng;

/// The default controller blob, relative to the repository root.
pub const DEFAULT_WEIGHTS: &str = "weights/coverage-h128-cnn.tfw";
/// Default number of trials (the paper's 100 random environments).
pub const DEFAULT_TRIALS: usize = 100;
/// Default confidence level of the violation bound.
pub const DEFAULT_CONFIDENCE: f64 = 0.95;
/// Default number of worst trials listed per strategy.
pub const DEFAULT_WORST: usize = 3;
/// Most worst trials listed per strategy.
pub const MAX_WORST: usize = 1000;
/// Trials run between two writes of a shard's records (what a shard holds in memory).
pub const SHARD_CHUNK: usize = 64;

/// Why a simulation could not run: one line.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SimError(pub String);

impl std::fmt::Display for SimError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for SimError {}

impl From<WeightsError> for SimError {
    fn from(e: WeightsError) -> Self {
        SimError(e.0)
    }
}

/// One trial's draws.
#[derive(Clone, Debug, PartialEq)]
pub struct Trial {
    /// Index within the run.
    pub index: usize,
    /// Environment.
    pub env: Env,
    /// Initial state.
    pub x0: [f32; NX],
    /// Plant disturbance of each step (added to the commanded control before clamping).
    pub w: Vec<[f32; NU]>,
    /// Seed of the controller's disturbance samples (TF*).
    pub seed: u64,
}

/// How trials are drawn.
#[derive(Clone, Debug, PartialEq)]
pub struct TrialSpec {
    /// How many.
    pub trials: usize,
    /// Run seed.
    pub seed: u64,
    /// A fixed environment for every trial (e.g. the out-of-distribution `x_cov = 11`).
    pub env: Option<Env>,
    /// Whether the plant is disturbed (the bicycle's σ) or not.
    pub disturbance: bool,
}

/// The random stream of trial `index` of a run with `seed`.
fn trial_rng(seed: u64, index: usize) -> Rng {
    Rng::new(
        seed.wrapping_mul(0x9e37_79b9_7f4a_7c15)
            .wrapping_add(index as u64),
    )
}

/// Draws the trials of `spec` for a horizon of `steps`: per trial, in this order, the
/// environment (drawn even when `spec.env` fixes it, so the initial states do not depend on
/// that), the initial state, the disturbance `σ ⊙ N(0, I)` of each step (`a` then `δ`), and
/// the controller seed.
pub fn sample_trials(task: &Task, spec: &TrialSpec, steps: usize) -> Vec<Trial> {
    (0..spec.trials)
        .map(|index| sample_trial(task, spec, steps, index))
        .collect()
}

/// Trial `index` of [`sample_trials`] (each trial has its own random stream).
pub fn sample_trial(task: &Task, spec: &TrialSpec, steps: usize, index: usize) -> Trial {
    let std = Dynamics::<NX, NU>::disturbance_std(&task.dynamics());
    let mut rng = trial_rng(spec.seed, index);
    let drawn = task.sample_env(&mut rng);
    let env = spec.env.clone().unwrap_or(drawn);
    let x0 = task.sample_x0(&mut rng);
    let w = (0..steps)
        .map(|_| {
            let a = std[0] * rng.gaussian();
            let d = std[1] * rng.gaussian();
            if spec.disturbance { [a, d] } else { [0.0; NU] }
        })
        .collect();
    let seed = (u64::from(rng.next_u32()) << 32) | u64::from(rng.next_u32());
    Trial {
        index,
        env,
        x0,
        w,
        seed,
    }
}

/// One strategy's episode of one trial.
#[derive(Clone, Debug, PartialEq)]
pub struct Run {
    /// The strategy.
    pub strategy: StrategyKind,
    /// Exact robustness ρ(0) of the executed trajectory.
    pub rho: f32,
    /// Executed states `x_0 ..= x_T`.
    pub states: Vec<[f32; NX]>,
    /// Commanded controls `u_0 .. u_{T−1}` (before the disturbance).
    pub controls: Vec<[f32; NU]>,
    /// Wall-clock nanoseconds of each step call.
    pub step_ns: Vec<u64>,
    /// CPU time of the calling thread during each step call, in nanoseconds (what the step
    /// computed, without the time the thread waited for a core).
    pub step_cpu_ns: Vec<u64>,
    /// Steps that adapted (TF*: ≥ 1 gradient step; baseline: the optimiser ran).
    pub adapted_steps: usize,
    /// FNV-1a of the bits of `x_0, u_0, x_1, …, x_T`.
    pub hash: u64,
}

/// A trial and its runs, in strategy order.
#[derive(Clone, Debug, PartialEq)]
pub struct TrialResult {
    /// The draws.
    pub trial: Trial,
    /// One run per strategy.
    pub runs: Vec<Run>,
}

/// How to run trials.
#[derive(Clone, Debug, PartialEq)]
pub struct RunOptions {
    /// Strategies, in order.
    pub strategies: Vec<StrategyKind>,
    /// Worker threads (1: every step timed on one otherwise idle core).
    pub threads: usize,
    /// Show a progress bar on stderr (when it is a terminal).
    pub progress: bool,
}

/// Runs every strategy on every trial with the blob's controller.
pub fn run_trials(
    file: &TfwFile,
    task: &Task,
    trials: &[Trial],
    opts: &RunOptions,
) -> Result<Vec<TrialResult>, SimError> {
    trials::run(file, task, trials, opts)
}

/// Everything `tfstl simulate` reads.
#[derive(Clone, Debug, PartialEq)]
pub struct SimOptions {
    /// The blob.
    pub weights: PathBuf,
    /// Task name or file (sampling ranges, rendering).
    pub task: String,
    /// Strategies.
    pub strategies: Vec<StrategyKind>,
    /// Trials.
    pub trials: usize,
    /// Seed.
    pub seed: u64,
    /// Fixed `x_cov` (the coverage task's environment parameter).
    pub x_cov: Option<f32>,
    /// Worker threads.
    pub threads: usize,
    /// Progress bar.
    pub progress: bool,
    /// Confidence level of the violation bound, in (0, 1).
    pub confidence: f64,
    /// Worst trials listed per strategy.
    pub worst: usize,
    /// Run one shard and stream its records into a folder instead of keeping them.
    pub shard: Option<(ShardId, PathBuf)>,
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            weights: PathBuf::from(DEFAULT_WEIGHTS),
            task: "coverage".into(),
            strategies: ALL_STRATEGIES.to_vec(),
            trials: DEFAULT_TRIALS,
            seed: 0,
            x_cov: None,
            threads: 1,
            progress: true,
            confidence: DEFAULT_CONFIDENCE,
            worst: DEFAULT_WORST,
            shard: None,
        }
    }
}

/// A shard's place in its run.
#[derive(Clone, Debug, PartialEq)]
pub struct ShardRun {
    /// The shard.
    pub id: ShardId,
    /// The file its records went to.
    pub path: PathBuf,
    /// Trials in the whole run.
    pub run_trials: usize,
}

/// A finished simulation.
#[derive(Clone, Debug)]
pub struct Simulation {
    /// The blob's path as given.
    pub weights: String,
    /// The model in words (hidden size, encoder).
    pub model: String,
    /// The blob's provenance source and seed.
    pub provenance: String,
    /// The task's name.
    pub task: String,
    /// Run seed.
    pub seed: u64,
    /// Fixed environment, if any.
    pub env: Option<Vec<f32>>,
    /// Worker threads.
    pub threads: usize,
    /// Strategies, in order.
    pub strategies: Vec<StrategyKind>,
    /// Trials and runs (empty for a shard: its records went to its file).
    pub results: Vec<TrialResult>,
    /// Trials run (those of the shard, for a shard).
    pub trials: usize,
    /// Per-strategy statistics.
    pub summary: Vec<StrategySummary>,
    /// Per-strategy violation bound and worst trials.
    pub verification: Vec<Verification>,
    /// The shard run, if any.
    pub shard: Option<ShardRun>,
    /// Wall-clock seconds of the whole run.
    pub seconds: f64,
}

/// Resolves the default blob path: as given when it exists, else relative to this crate's
/// repository (so `cargo run -- simulate` works from any directory of the checkout).
pub fn resolve_weights(p: &Path) -> PathBuf {
    if p.exists() || p.is_absolute() {
        return p.to_path_buf();
    }
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let alt = repo.join(p);
    if alt.exists() { alt } else { p.to_path_buf() }
}

/// The environment of `task` with `x_cov` fixed.
pub fn x_cov_env(task: &Task, x_cov: f32) -> Result<Env, SimError> {
    let names = task.env_names();
    if names.len() != 1 || names[0] != "x_cov" {
        return Err(SimError(format!(
            "--x-cov needs a task whose only environment parameter is x_cov (task `{}` has: {})",
            task.name(),
            names.join(", ")
        )));
    }
    task.env(&[x_cov]).map_err(|e| SimError(e.to_string()))
}

/// Checks that the blob's task and `task` agree on what the environment is.
pub fn check_task(file: &TfwFile, task: &Task) -> Result<(), SimError> {
    let n = file.config.env_dim as usize;
    if n != task.env_names().len() {
        return Err(SimError(format!(
            "the blob's spec reads {n} environment parameter(s), task `{}` has {}",
            task.name(),
            task.env_names().len()
        )));
    }
    if file.config.horizon as usize != task.horizon() {
        return Err(SimError(format!(
            "the blob's horizon is {}, task `{}` has {}",
            file.config.horizon,
            task.name(),
            task.horizon()
        )));
    }
    Ok(())
}

/// Runs `tfstl simulate`.
pub fn simulate(o: &SimOptions) -> Result<Simulation, SimError> {
    if o.trials == 0 {
        return Err(SimError("--trials must be at least 1".into()));
    }
    if o.threads == 0 {
        return Err(SimError("--threads must be at least 1".into()));
    }
    let task = Task::load(&o.task).map_err(|e| SimError(e.to_string()))?;
    let path = resolve_weights(&o.weights);
    if !path.exists() && o.weights == Path::new(DEFAULT_WEIGHTS) {
        return Err(SimError(format!(
            "{DEFAULT_WEIGHTS} not found: run from the repository root, or pass --weights W.tfw (e.g. a blob from `tfstl train` or `tfstl init`)"
        )));
    }
    let file = TfwFile::read(&path)?;
    check_task(&file, &task)?;
    if !(o.confidence > 0.0 && o.confidence < 1.0) {
        return Err(SimError(format!(
            "--confidence must lie strictly between 0 and 1, not {}",
            o.confidence
        )));
    }
    if o.worst > MAX_WORST {
        return Err(SimError(format!(
            "--worst lists at most {MAX_WORST} trials per strategy, not {}",
            o.worst
        )));
    }
    let env = o.x_cov.map(|x| x_cov_env(&task, x)).transpose()?;
    let spec = TrialSpec {
        trials: o.trials,
        seed: o.seed,
        env,
        disturbance: true,
    };
    let key = RunKey {
        format: shard::FORMAT.into(),
        weights: o.weights.display().to_string(),
        blob_crc: format!("{:08x}", crate::tfw::crc32(&file.bytes)),
        model: format!(
            "NH {}, encoder {}",
            file.shape.nh,
            file.shape.encoder.describe()
        ),
        provenance: format!("{} (seed {})", file.provenance.source, file.provenance.seed),
        task: task.name().to_owned(),
        seed: o.seed,
        env: spec.env.as_ref().map(|e| e.params().to_vec()),
        trials: o.trials as u64,
        strategies: o.strategies.iter().map(StrategyKind::name).collect(),
        confidence: o.confidence,
        worst: o.worst,
        replay: replay_prefix(
            &o.weights.display().to_string(),
            &o.task,
            o.seed,
            &task,
            spec.env.as_ref(),
        ),
    };
    let started = std::time::Instant::now();
    let run_opts = RunOptions {
        strategies: o.strategies.clone(),
        threads: o.threads,
        progress: o.progress,
    };
    let horizon = file.config.horizon as usize;
    let (results, trials_run, summary, verification, shard_out) = match &o.shard {
        None => {
            let trials = sample_trials(&task, &spec, horizon);
            let results = run_trials(&file, &task, &trials, &run_opts)?;
            let summary = stats::summarise(&o.strategies, &results);
            let mut totals = vec![StrategyTotals::default(); o.strategies.len()];
            for r in &results {
                add_outcomes(&mut totals, r, o.worst);
            }
            let verification = verify(&key, &totals);
            let n = results.len();
            (results, n, summary, verification, None)
        }
        Some((id, dir)) => {
            let header = Header {
                run: key.clone(),
                shard: *id,
            };
            let mut writer = ShardWriter::create(dir, &header).map_err(SimError)?;
            let mut totals = vec![StrategyTotals::default(); o.strategies.len()];
            let indices: Vec<u64> = id.indices(o.trials as u64).collect();
            let bar = trials::progress_bar(o.progress, (indices.len() * o.strategies.len()) as u64);
            for chunk in indices.chunks(SHARD_CHUNK * o.threads.max(1)) {
                let trials: Vec<Trial> = chunk
                    .iter()
                    .map(|&i| sample_trial(&task, &spec, horizon, i as usize))
                    .collect();
                let results = trials::run_with_bar(&file, &task, &trials, &run_opts, &bar)?;
                for r in &results {
                    add_outcomes(&mut totals, r, o.worst);
                    for (t, run) in totals.iter_mut().zip(&r.runs) {
                        t.timing.wall.add(&run.step_ns);
                        t.timing.cpu.add(&run.step_cpu_ns);
                    }
                    writer.trial(trial_json(r)).map_err(SimError)?;
                }
            }
            bar.finish_and_clear();
            let seconds = started.elapsed().as_secs_f64();
            let timing: Vec<StrategyTiming> = totals.iter().map(|t| t.timing.clone()).collect();
            let path = writer.finish(seconds, timing).map_err(SimError)?;
            let summary = summaries(&key, &totals);
            let verification = verify(&key, &totals);
            (
                Vec::new(),
                indices.len(),
                summary,
                verification,
                Some(ShardRun {
                    id: *id,
                    path,
                    run_trials: o.trials,
                }),
            )
        }
    };
    Ok(Simulation {
        weights: key.weights,
        model: key.model,
        provenance: key.provenance,
        task: key.task,
        seed: o.seed,
        env: key.env,
        threads: o.threads,
        strategies: o.strategies.clone(),
        results,
        trials: trials_run,
        summary,
        verification,
        shard: shard_out,
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// Counts each strategy's run of `r` into `totals`.
fn add_outcomes(totals: &mut [StrategyTotals], r: &TrialResult, worst: usize) {
    for (t, run) in totals.iter_mut().zip(&r.runs) {
        t.add(
            RunOutcome {
                trial: r.trial.index as u64,
                rho: run.rho,
                adapted_steps: run.adapted_steps as u64,
                steps: run.step_ns.len() as u64,
            },
            worst,
        );
    }
}

/// Each strategy's summary from its totals, step times read from its histograms.
pub fn summaries(key: &RunKey, totals: &[StrategyTotals]) -> Vec<StrategySummary> {
    key.strategies
        .iter()
        .zip(totals)
        .map(|(name, t)| {
            let timing = Timing {
                wall: shard::timing_from_histogram(&t.timing.wall),
                cpu: shard::timing_from_histogram(&t.timing.cpu),
            };
            t.summary(name, timing)
        })
        .collect()
}

/// Each strategy's verification from its totals.
pub fn verify(key: &RunKey, totals: &[StrategyTotals]) -> Vec<Verification> {
    key.strategies
        .iter()
        .zip(totals)
        .map(|(name, t)| {
            t.verification(name, key.confidence, |trial| {
                format!("{} --strategy {name} --trial {trial}", key.replay)
            })
        })
        .collect()
}

/// `s` as one shell word.
fn shell_word(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "_./=,:+-".contains(c))
    {
        s.to_owned()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// The start of the `tfstl rollout` command that replays a trial of this run.
fn replay_prefix(
    weights: &str,
    task_arg: &str,
    seed: u64,
    task: &Task,
    env: Option<&Env>,
) -> String {
    let mut s = format!(
        "tfstl rollout --weights {} --task {} --trial-seed {seed}",
        shell_word(weights),
        shell_word(task_arg)
    );
    if let Some(e) = env {
        for (name, v) in task.env_names().iter().zip(e.params()) {
            s += &format!(" --env {}", shell_word(&format!("{name}={v}")));
        }
    }
    s
}

/// One trial's record, as `simulate --json` lists it under `results` and a shard file holds
/// it.
pub fn trial_json(r: &TrialResult) -> serde_json::Value {
    use serde_json::json;
    json!({
        "index": r.trial.index,
        "env": r.trial.env.params(),
        "x0": r.trial.x0,
        "seed": r.trial.seed,
        "runs": r.runs.iter().map(|run| json!({
            "strategy": run.strategy.name(),
            "rho": run.rho,
            "success": run.rho > 0.0,
            "adapted_steps": run.adapted_steps,
            "hash": format!("{:016x}", run.hash),
            "timing": stats::Timing {
                wall: stats::timing(&run.step_ns),
                cpu: stats::timing(&run.step_cpu_ns),
            },
        })).collect::<Vec<_>>(),
    })
}

/// The header line of `simulate`'s and `merge`'s text.
#[allow(clippy::too_many_arguments)]
pub fn header_text(
    weights: &str,
    task: &str,
    model: &str,
    provenance: &str,
    trials: usize,
    env: Option<&[f32]>,
    seed: u64,
    threads: &str,
) -> String {
    let env = match env {
        Some(e) => format!(
            "fixed environment {}",
            e.iter()
                .map(|v| v.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
        None => "random environments".into(),
    };
    format!(
        "{weights} on task `{task}`: {model} ({provenance})\n{trials} trials, {env}, initial states and plant disturbance from seed {seed}; step times on {threads}\n"
    )
}

/// The verification block of `simulate`'s and `merge`'s text: each strategy's failures and
/// violation bound, then its worst trials with the command that replays each.
pub fn verification_text(v: &[Verification]) -> String {
    let mut t = Table::new(["strategy", "failures", "violation bound", "worst ρ (trial)"]);
    for s in v {
        t.push([
            s.strategy.clone(),
            format!("{}/{}", s.failures, s.trials),
            format!(
                "≤ {:.3} % ({:.0} % confidence)",
                100.0 * s.violation_upper_bound,
                100.0 * s.confidence
            ),
            s.worst
                .iter()
                .map(|w| format!("{:.3} ({})", w.rho, w.trial))
                .collect::<Vec<_>>()
                .join(", "),
        ]);
    }
    let mut out = format!(
        "violation probability, one-sided Clopper–Pearson upper bound:\n{}",
        t.to_text()
    );
    if let Some(w) = v
        .iter()
        .flat_map(|s| s.worst.first())
        .min_by(|a, b| a.rho.total_cmp(&b.rho))
    {
        out += &format!("replay the worst trial: {}\n", w.replay);
    }
    out
}

impl Simulation {
    /// The per-strategy table.
    pub fn table(&self) -> Table {
        stats::table(&self.summary)
    }

    /// The text `tfstl simulate` prints: a header line, the table, the verification, the run
    /// time.
    pub fn text(&self) -> String {
        let mut out = header_text(
            &self.weights,
            &self.task,
            &self.model,
            &self.provenance,
            self.trials,
            self.env.as_deref(),
            self.seed,
            &format!("{} thread(s)", self.threads),
        );
        if let Some(sh) = &self.shard {
            out += &format!(
                "shard {}/{}: trials {}, {}, … of the run's {}; records in {}\n",
                sh.id.index,
                sh.id.count,
                sh.id.index,
                sh.id.index + sh.id.count,
                sh.run_trials,
                sh.path.display()
            );
        }
        format!(
            "{out}\n{}\n{}\n{:.1} s\n",
            self.table().to_text(),
            verification_text(&self.verification),
            self.seconds
        )
    }

    /// The JSON report. Timing lives only under keys named `timing` (and `seconds`), so two
    /// runs with one seed give equal JSON once those are removed.
    pub fn to_json(&self) -> serde_json::Value {
        use serde_json::json;
        let trials: Vec<serde_json::Value> = self.results.iter().map(trial_json).collect();
        json!({
            "weights": self.weights,
            "model": self.model,
            "provenance": self.provenance,
            "task": self.task,
            "seed": self.seed,
            "env": self.env,
            "trials": self.trials,
            "threads": self.threads,
            "summary": self.summary,
            "verification": self.verification,
            "results": trials,
            "seconds": self.seconds,
        })
    }
}
