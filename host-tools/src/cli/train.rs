//! `tfstl train`: Algorithm 1 from a training config.

use crate::Outcome;
use crate::train::overrides::{self, Override};
use crate::train::{TrainError, TrainOptions, train};
use clap::Args;
use std::io::Write;
use std::path::PathBuf;

/// `tfstl train`.
#[derive(Args)]
pub struct TrainArgs {
    /// Training config (TOML); NAME is its file stem.
    #[arg(long, value_name = "FILE")]
    config: PathBuf,
    /// Worker threads (default: every core); results do not depend on it.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..))]
    threads: Option<u16>,
    /// Continue from OUT_DIR/NAME.ckpt.
    #[arg(long)]
    resume: bool,
    /// Output folder (default: the config file's folder).
    #[arg(short = 'o', long = "out", value_name = "OUT_DIR")]
    out: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Skip training: evaluate OUT_DIR/NAME.tfw under the config's [adapt] and [eval]
    /// (rewriting the blob's adaptation defaults); write metrics and PNG.
    #[arg(long, conflicts_with = "resume")]
    eval_only: bool,
    /// Override a config field: KEY is its dotted path (loss.gamma.end, schedule.rounds,
    /// seed), VALUE a TOML value of its type. Repeatable; applied after --set-from-index.
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = Override::parse)]
    set: Vec<Override>,
    /// Train run I of a sweep file (its `[[run]]` entries, counted from 0), I from
    /// SLURM_ARRAY_TASK_ID or JOB_COMPLETION_INDEX: the run's name replaces the config's stem
    /// in every output file, and its overrides apply (format: scale/ablation-sweep.toml).
    #[arg(long, value_name = "SWEEP.toml")]
    set_from_index: Option<PathBuf>,
    /// Stop once this many epochs are done, keeping the checkpoint (for testing --resume).
    #[arg(long, value_name = "EPOCHS", hide = true)]
    stop_after: Option<usize>,
}

/// Runs `tfstl train`.
pub fn run(a: TrainArgs, out: &mut dyn Write) -> Result<Outcome, TrainError> {
    let (name, mut overrides) = match &a.set_from_index {
        Some(sweep) => {
            let index = overrides::array_index(|k| std::env::var(k).ok())
                .map_err(|e| TrainError::config(&sweep.display().to_string(), None, e))?;
            let e = overrides::sweep_entry(sweep, index)
                .map_err(|e| TrainError::config(&sweep.display().to_string(), None, e))?;
            (Some(e.name), e.overrides)
        }
        None => (None, Vec::new()),
    };
    overrides.extend(a.set);
    let opts = TrainOptions {
        config: a.config,
        overrides,
        name,
        out_dir: a.out,
        threads: a.threads.map(usize::from),
        resume: a.resume,
        stop_after: a.stop_after,
        progress: !a.quiet,
        eval_only: a.eval_only,
    };
    train(&opts, out)
}
