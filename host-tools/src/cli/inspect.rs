//! `tfstl inspect`: what a `.tfw` blob holds and what a firmware needs to run it.

use crate::Outcome;
use crate::tfw::TfwFile;
use anyhow::Result;
use clap::Args;
use std::io::Write;
use std::path::PathBuf;

/// `tfstl inspect`.
#[derive(Args)]
pub struct InspectArgs {
    /// The blob.
    #[arg(value_name = "W.tfw")]
    weights: PathBuf,
    /// Disturbance samples M for the RAM figure (default: the blob's adaptation samples).
    #[arg(long, value_name = "M")]
    samples: Option<usize>,
    /// One JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// Runs `tfstl inspect`.
pub fn run(a: InspectArgs, out: &mut dyn Write) -> Result<Outcome> {
    let f = TfwFile::read(&a.weights)?;
    let r = crate::inspect::report(&f, &a.weights.display().to_string(), a.samples);
    if a.json {
        serde_json::to_writer_pretty(&mut *out, &r)?;
        writeln!(out)?;
    } else {
        crate::inspect::write_text(&r, out)?;
    }
    Ok(Outcome::Pass)
}
