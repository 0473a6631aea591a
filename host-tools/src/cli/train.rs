//! `tfstl train`: Algorithm 1 from a training config.

use crate::Outcome;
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
    /// Stop once this many epochs are done, keeping the checkpoint (for testing --resume).
    #[arg(long, value_name = "EPOCHS", hide = true)]
    stop_after: Option<usize>,
}

/// Runs `tfstl train`.
pub fn run(a: TrainArgs, out: &mut dyn Write) -> Result<Outcome, TrainError> {
    let opts = TrainOptions {
        config: a.config,
        out_dir: a.out,
        threads: a.threads.map(usize::from),
        resume: a.resume,
        stop_after: a.stop_after,
        progress: !a.quiet,
        eval_only: a.eval_only,
    };
    train(&opts, out)
}
