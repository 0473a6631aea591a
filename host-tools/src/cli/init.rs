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
    /// The paper's CNN over a 4×S×S image (S = --image-side).
    Cnn,
}

/// `tfstl init`.
#[derive(Args)]
pub struct InitArgs {
    /// Task (only `coverage` for now).
    #[arg(long, default_value = "coverage")]
    task: String,
    /// LSTM hidden size (16, 32, 64 or 128; a shape this build lacks is refused with the
    /// list of those it runs).
    #[arg(long, value_name = "N")]
    nh: usize,
    /// Environment encoder.
    #[arg(long, value_enum, default_value = "mlp")]
    encoder: Encoder,
    /// Code size of the MLP encoder (16, 32 or 64; default 16); the CNN's follows from its
    /// image side (64 at 480).
    #[arg(long, value_name = "N")]
    ne: Option<usize>,
    /// The CNN's image side in pixels (default 480, the paper's).
    #[arg(long, value_name = "S")]
    image_side: Option<usize>,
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
        image_side: a.image_side,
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
