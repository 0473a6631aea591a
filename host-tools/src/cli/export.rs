//! `tfstl export`: a `.tfw` blob back as safetensors or JSON (`convert` gives the same blob
//! back).

use crate::Outcome;
use crate::convert::export::{ExportFormat, Layout, export};
use crate::tfw::TfwFile;
use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use std::io::Write;
use std::path::PathBuf;

/// `--to`.
#[derive(Clone, Copy, ValueEnum)]
pub enum ToArg {
    /// A safetensors file.
    Safetensors,
    /// Our JSON document (docs/blob-format.md).
    Json,
}

/// `--layout`.
#[derive(Clone, Copy, ValueEnum)]
pub enum LayoutArg {
    /// Our tensor names and layouts.
    Tfstl,
    /// The paper's STLCNNPolicy state_dict keys, plus stats.mean / stats.std.
    Pytorch,
}

/// `tfstl export`.
#[derive(Args)]
pub struct ExportArgs {
    /// The blob.
    #[arg(value_name = "W.tfw")]
    weights: PathBuf,
    /// Output format.
    #[arg(long, value_enum)]
    to: ToArg,
    /// Tensor naming of a safetensors export.
    #[arg(long, value_enum, default_value = "tfstl")]
    layout: LayoutArg,
    /// Where to write.
    #[arg(short, long, value_name = "FILE")]
    output: PathBuf,
}

/// Runs `tfstl export`.
pub fn run(a: ExportArgs, out: &mut dyn Write) -> Result<Outcome> {
    let f = TfwFile::read(&a.weights)?;
    let to = match a.to {
        ToArg::Safetensors => ExportFormat::Safetensors,
        ToArg::Json => ExportFormat::Json,
    };
    let layout = match a.layout {
        LayoutArg::Tfstl => Layout::Tfstl,
        LayoutArg::Pytorch => Layout::Pytorch,
    };
    let bytes = export(&f, to, layout)?;
    std::fs::write(&a.output, &bytes)
        .with_context(|| format!("{}: cannot write", a.output.display()))?;
    writeln!(out, "wrote {} ({} bytes)", a.output.display(), bytes.len())?;
    Ok(Outcome::Pass)
}
