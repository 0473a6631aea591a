//! `tfstl init`: an untrained blob (PyTorch-default initialisation) for development.

use crate::Outcome;
use crate::init::{self, EncoderChoice, InitOptions};
use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use std::io::Write;
use std::path::PathBuf;

/// `--encoder`.
#[derive(Clone, Copy, ValueEnum)]
pub enum Encoder {
    /// MLP over the environment parameters (the MCU choice).
    Mlp,
    /// The paper's CNN over a 4×480×480 image.
    Cnn,
}

/// `tfstl init`.
#[derive(Args)]
pub struct InitArgs {
    /// Task (only `coverage` for now).
    #[arg(long, default_value = "coverage")]
    task: String,
    /// LSTM hidden size (16, 32, 64 or 128).
    #[arg(long, value_name = "N")]
    nh: usize,
    /// Environment encoder.
    #[arg(long, value_enum, default_value = "mlp")]
    encoder: Encoder,
    /// Code size of the MLP encoder (16, 32 or 64; default 16); the CNN's is 64.
    #[arg(long, value_name = "N")]
    ne: Option<usize>,
    /// Initialisation seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Creation date for the provenance (default: today, UTC).
    #[arg(long, value_name = "YYYY-MM-DD")]
    created: Option<String>,
    /// Output blob.
    #[arg(short = 'o', long = "output", value_name = "W.tfw")]
    output: PathBuf,
}

/// Runs `tfstl init`.
pub fn run(a: InitArgs, out: &mut dyn Write) -> Result<Outcome> {
    let opts = InitOptions {
        task: a.task,
        nh: a.nh,
        encoder: match a.encoder {
            Encoder::Mlp => EncoderChoice::Mlp,
            Encoder::Cnn => EncoderChoice::Cnn,
        },
        ne: a.ne,
        seed: a.seed,
        created: a.created.unwrap_or_else(init::today_utc),
    };
    let bytes = init::init_blob(&opts)?;
    std::fs::write(&a.output, &bytes).with_context(|| format!("writing {}", a.output.display()))?;
    writeln!(
        out,
        "wrote {} ({} bytes, NH {}, seed {})",
        a.output.display(),
        bytes.len(),
        opts.nh,
        opts.seed
    )?;
    Ok(Outcome::Pass)
}
