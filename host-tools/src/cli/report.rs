//! `tfstl report`: the paper's experiments as report.md and figures.

use super::parse_positive;
use crate::Outcome;
use crate::report::{self, ABLATION_DIR, ReportOptions};
use anyhow::Result;
use clap::Args;
use std::io::Write;
use std::path::PathBuf;

/// `tfstl report`.
#[derive(Args)]
pub struct ReportArgs {
    /// Output folder: report.md, the figures, and models/ for models trained by the run.
    #[arg(short, long, value_name = "DIR")]
    out: PathBuf,
    /// Reduced run for CI: tiny ablation models trained in seconds, a few trials each.
    #[arg(long)]
    quick: bool,
    /// Main controller of the x_cov = 11 and 100-trial experiments (default: the shipped
    /// weights/coverage-h128-cnn.tfw; with --quick or without it, the γ = 1.4, K = 5 ablation model).
    #[arg(long, value_name = "W.tfw")]
    weights: Option<PathBuf>,
    /// Folder of trained ablation models (NAME.tfw + NAME.toml, e.g. trained elsewhere from
    /// scale/ablation-sweep.toml), read unless --quick; a missing model is trained here.
    #[arg(long, alias = "ablation-dir", value_name = "DIR", default_value = ABLATION_DIR)]
    models: PathBuf,
    /// Worker threads for training and untimed runs (default: every core).
    #[arg(long, value_name = "N", value_parser = parse_positive)]
    threads: Option<usize>,
    /// Seed of every experiment's trials.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// Runs `tfstl report`.
pub fn run(a: ReportArgs, out: &mut dyn Write) -> Result<Outcome> {
    let threads = a
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let opts = ReportOptions {
        out: a.out,
        quick: a.quick,
        weights: a.weights,
        ablation_dir: a.models,
        threads,
        seed: a.seed,
    };
    let mut log = std::io::stderr();
    let r = report::run(&opts, &mut log)?;
    writeln!(out, "wrote {} ({:.1} s)", r.markdown.display(), r.seconds)?;
    for f in &r.figures {
        writeln!(out, "wrote {}", f.display())?;
    }
    Ok(Outcome::Pass)
}
