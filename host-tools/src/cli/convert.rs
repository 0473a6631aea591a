//! `tfstl convert`: a PyTorch (safetensors) or JSON model → a `.tfw` blob.

use crate::Outcome;
use crate::convert::{ConvertOptions, InputFormat};
use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use std::io::Write;
use std::path::PathBuf;

/// `--from`.
#[derive(Clone, Copy, ValueEnum)]
pub enum FromArg {
    /// A safetensors state_dict of the paper's STLCNNPolicy (or our tensor names).
    Pytorch,
    /// A safetensors file (PyTorch or our names, told apart by the keys).
    Safetensors,
    /// Our JSON document (docs/blob-format.md).
    Json,
}

/// `tfstl convert`.
#[derive(Args)]
pub struct ConvertArgs {
    /// Input format.
    #[arg(long, value_enum)]
    from: FromArg,
    /// The model file.
    #[arg(value_name = "FILE")]
    input: PathBuf,
    /// The task: a built-in name (coverage) or a task TOML file.
    #[arg(long, value_name = "NAME|FILE")]
    task: Option<String>,
    /// Standardisation statistics: JSON `{"mean": [6 numbers], "std": [6 numbers]}` over `x, y, psi, V, a, delta`.
    #[arg(long, value_name = "FILE")]
    stats: Option<PathBuf>,
    /// CNN image side in pixels (default: the input's, else 480).
    #[arg(long, value_name = "S")]
    image_side: Option<usize>,
    /// Provenance note of a fresh conversion.
    #[arg(long, value_name = "TEXT")]
    note: Option<String>,
    /// Where to write the blob.
    #[arg(short, long, value_name = "OUT.tfw")]
    output: PathBuf,
}

/// Runs `tfstl convert`.
pub fn run(a: ConvertArgs, out: &mut dyn Write) -> Result<Outcome> {
    let o = ConvertOptions {
        from: Some(match a.from {
            FromArg::Pytorch | FromArg::Safetensors => InputFormat::Safetensors,
            FromArg::Json => InputFormat::Json,
        }),
        input: a.input,
        task: a.task,
        stats: a.stats,
        image_side: a.image_side,
        note: a.note,
    };
    let c = crate::convert::convert(&o)?;
    std::fs::write(&a.output, &c.bytes)
        .with_context(|| format!("{}: cannot write", a.output.display()))?;
    writeln!(
        out,
        "wrote {} ({} bytes): NH {}, encoder {}, from {} tensors",
        a.output.display(),
        c.bytes.len(),
        c.shape.nh,
        c.shape.encoder.describe(),
        c.layout
    )?;
    Ok(Outcome::Pass)
}
