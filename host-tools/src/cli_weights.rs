//! Part of the `tfstl` binary (`main.rs`): arguments of `convert`, `export`, `inspect` and
//! `rollout`, handed to the library.

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use std::io::Write;
use std::path::PathBuf;
use tfstl::controller::Strategy;
use tfstl_tools::Outcome;
use tfstl_tools::convert::export::{ExportFormat, Layout};
use tfstl_tools::convert::{ConvertOptions, InputFormat};
use tfstl_tools::rollout_cmd::{self, Disturbance, EnvArg, RolloutOptions};
use tfstl_tools::tfw::TfwFile;

#[derive(Clone, Copy, ValueEnum)]
pub enum FromArg {
    /// A safetensors state_dict of the paper's STLCNNPolicy (or our tensor names).
    Pytorch,
    /// A safetensors file (PyTorch or our names, told apart by the keys).
    Safetensors,
    /// Our JSON document (weights/README.md).
    Json,
}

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

pub fn convert(a: ConvertArgs, out: &mut dyn Write) -> Result<Outcome> {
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
    let c = tfstl_tools::convert::convert(&o)?;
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

#[derive(Clone, Copy, ValueEnum)]
pub enum ToArg {
    Safetensors,
    Json,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum LayoutArg {
    /// Our tensor names and layouts.
    Tfstl,
    /// The paper's STLCNNPolicy state_dict keys, plus stats.mean / stats.std.
    Pytorch,
}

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

pub fn export(a: ExportArgs, out: &mut dyn Write) -> Result<Outcome> {
    let f = TfwFile::read(&a.weights)?;
    let to = match a.to {
        ToArg::Safetensors => ExportFormat::Safetensors,
        ToArg::Json => ExportFormat::Json,
    };
    let layout = match a.layout {
        LayoutArg::Tfstl => Layout::Tfstl,
        LayoutArg::Pytorch => Layout::Pytorch,
    };
    let bytes = tfstl_tools::convert::export::export(&f, to, layout)?;
    std::fs::write(&a.output, &bytes)
        .with_context(|| format!("{}: cannot write", a.output.display()))?;
    writeln!(out, "wrote {} ({} bytes)", a.output.display(), bytes.len())?;
    Ok(Outcome::Pass)
}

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

pub fn inspect(a: InspectArgs, out: &mut dyn Write) -> Result<Outcome> {
    let f = TfwFile::read(&a.weights)?;
    let r = tfstl_tools::inspect::report(&f, &a.weights.display().to_string(), a.samples);
    if a.json {
        serde_json::to_writer_pretty(&mut *out, &r)?;
        writeln!(out)?;
    } else {
        tfstl_tools::inspect::write_text(&r, out)?;
    }
    Ok(Outcome::Pass)
}

#[derive(Args)]
pub struct RolloutArgs {
    /// The blob.
    #[arg(long, value_name = "W.tfw")]
    weights: PathBuf,
    /// Initial state.
    #[arg(long, value_name = "X,Y,PSI,V", value_parser = rollout_cmd::parse_x0, allow_hyphen_values = true)]
    x0: [f32; 4],
    /// Environment parameters, NAME=VALUE (repeat, or separate with commas).
    #[arg(long, value_name = "NAME=VALUE", value_parser = rollout_cmd::parse_env_arg, allow_hyphen_values = true)]
    env: Vec<Vec<EnvArg>>,
    /// The CNN's input image: safetensors with a tensor `image` of shape `[channels, H, W]`, uint8 or float32.
    #[arg(long, value_name = "IMG.safetensors")]
    image: Option<PathBuf>,
    /// Task for environment names and images when the blob's task is not built in.
    #[arg(long, value_name = "NAME|FILE")]
    task: Option<String>,
    /// open-loop, tf, tfstar1, tfstar3 (tfstarN: up to N adaptation steps per step).
    #[arg(long, default_value = "tf", value_parser = rollout_cmd::parse_strategy)]
    strategy: Strategy,
    /// zero, seed=N (Gaussian, the bicycle's std) or file=W.csv (columns a, delta).
    #[arg(long, default_value = "zero", value_parser = rollout_cmd::parse_disturbance)]
    disturbance: Disturbance,
    /// Steps to run (default: the blob's horizon).
    #[arg(long, value_name = "T")]
    steps: Option<usize>,
    /// Seed of the controller's own disturbance samples (TF*).
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

pub fn rollout(a: RolloutArgs, out: &mut dyn Write) -> Result<Outcome> {
    let o = RolloutOptions {
        weights: a.weights,
        x0: a.x0,
        env: a.env.into_iter().flatten().collect(),
        image: a.image,
        task: a.task,
        strategy: a.strategy,
        disturbance: a.disturbance,
        steps: a.steps,
        seed: a.seed,
    };
    let e = rollout_cmd::rollout(&o)?;
    rollout_cmd::write_csv(&e, out)?;
    Ok(Outcome::Pass)
}
