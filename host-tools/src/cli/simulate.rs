//! `tfstl simulate`: closed-loop evaluation of every strategy.

use super::{parse_finite, parse_positive};
use crate::Outcome;
use crate::closed_loop::StrategyKind;
use crate::shard::ShardId;
use crate::simulate::{self, DEFAULT_TRIALS, DEFAULT_WEIGHTS, SimOptions};
use crate::task::Task;
use anyhow::Result;
use clap::Args;
use std::io::Write;
use std::path::PathBuf;

/// A parsed `--strategies` list.
#[derive(Clone)]
pub struct Strategies(Vec<StrategyKind>);

fn parse_strategies(s: &str) -> Result<Strategies, String> {
    StrategyKind::parse_list(s).map(Strategies)
}

/// `tfstl simulate`.
#[derive(Args)]
pub struct SimulateArgs {
    /// Controller blob (default: the shipped paper-size model, LSTM 128 + CNN encoder).
    #[arg(long, value_name = "W.tfw", default_value = DEFAULT_WEIGHTS)]
    weights: PathBuf,
    /// Task: environment and initial-state sampling, rendering (built-in name or TOML file).
    #[arg(long, value_name = "NAME|FILE", default_value = "coverage")]
    task: String,
    /// Comma-separated: open-loop, tf, tfstarN (up to N adaptation steps per step), baseline.
    #[arg(long, value_name = "LIST", value_parser = parse_strategies,
          default_value = "open-loop,tf,tfstar1,tfstar3,baseline")]
    strategies: Strategies,
    /// Number of trials (environment, initial state, disturbance sequence).
    #[arg(long, value_name = "N", value_parser = parse_positive, default_value_t = DEFAULT_TRIALS)]
    trials: usize,
    /// Seed of the trials (same seed: same trajectories and table, timings aside).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Fix the environment: coverage disc at X (e.g. 11, out of distribution).
    #[arg(long, value_name = "X", value_parser = parse_finite, allow_negative_numbers = true)]
    x_cov: Option<f32>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    json: bool,
    /// Write trajectories.png, robustness.png and step_times.png into DIR.
    #[arg(long, value_name = "DIR")]
    plots: Option<PathBuf>,
    /// Worker threads (1 keeps step timings on one otherwise idle core).
    #[arg(long, value_name = "N", value_parser = parse_positive, default_value_t = 1)]
    threads: usize,
    /// Confidence level of the violation bound (one-sided Clopper–Pearson), in (0, 1).
    #[arg(long, value_name = "C", value_parser = parse_confidence, default_value_t = simulate::DEFAULT_CONFIDENCE)]
    confidence: f64,
    /// Worst trials (lowest ρ) listed per strategy, each with the `tfstl rollout` command
    /// that replays it.
    #[arg(long, value_name = "K", value_parser = parse_worst, default_value_t = simulate::DEFAULT_WORST)]
    worst: usize,
    /// Run shard I of N (trials I, I + N, I + 2N, … of the same run) and stream its records
    /// to DIR/shard-I-of-N.jsonl (`--out`); `tfstl merge DIR` gives the whole run. `auto` takes
    /// I from SLURM_ARRAY_TASK_ID or JOB_COMPLETION_INDEX (`auto/N`), and N from
    /// SLURM_ARRAY_TASK_COUNT when not given.
    #[arg(long, value_name = "I/N", requires = "out", conflicts_with = "plots")]
    shard: Option<String>,
    /// Folder of the shard files (with --shard).
    #[arg(long, value_name = "DIR", requires = "shard")]
    out: Option<PathBuf>,
}

fn parse_confidence(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(c) if c > 0.0 && c < 1.0 => Ok(c),
        _ => Err(format!(
            "expected a level strictly between 0 and 1 (e.g. 0.95), found `{s}`"
        )),
    }
}

fn parse_worst(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(k) if k <= simulate::MAX_WORST => Ok(k),
        _ => Err(format!(
            "expected a whole number from 0 to {}, found `{s}`",
            simulate::MAX_WORST
        )),
    }
}

/// Runs `tfstl simulate`.
pub fn run(a: SimulateArgs, out: &mut dyn Write) -> Result<Outcome> {
    let opts = SimOptions {
        weights: a.weights,
        task: a.task,
        strategies: a.strategies.0,
        trials: a.trials,
        seed: a.seed,
        x_cov: a.x_cov,
        threads: a.threads,
        progress: true,
        confidence: a.confidence,
        worst: a.worst,
        shard: match (&a.shard, a.out) {
            (Some(s), Some(dir)) => Some((
                ShardId::parse(s, |k| std::env::var(k).ok()).map_err(anyhow::Error::msg)?,
                dir,
            )),
            _ => None,
        },
    };
    let sim = simulate::simulate(&opts)?;
    let plots = match &a.plots {
        Some(dir) => {
            let task = Task::load(&opts.task)?;
            simulate::plot::write_plots(&sim, &task, dir)?
        }
        None => Vec::new(),
    };
    if a.json {
        let mut v = sim.to_json();
        v["plots"] = serde_json::json!(plots);
        writeln!(out, "{}", serde_json::to_string_pretty(&v)?)?;
    } else {
        write!(out, "{}", sim.text())?;
        for p in &plots {
            writeln!(out, "wrote {}", p.display())?;
        }
    }
    Ok(Outcome::Pass)
}
