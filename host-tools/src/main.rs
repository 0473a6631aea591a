//! The `tfstl` command-line tool: a thin layer over the `tfstl_tools` library.
//!
//! Exit status: 0 done / passed, 1 checked and failed, 2 bad input or any other error (one
//! line on stderr, never a Rust panic message).

mod cli_init;
mod cli_latency;
mod cli_report;
mod cli_simulate;
mod cli_weights;

use anyhow::Result;
use clap::{Args, Parser, Subcommand};
use std::io::{self, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use tfstl_tools::Outcome;
use tfstl_tools::demos::{self, GenerateOptions};
use tfstl_tools::spec_cmd::{self, EvalOptions, SpecInput};
use tfstl_tools::task::Task;
use tfstl_tools::train;

/// Exit status for errors (bad input, unreadable files, internal errors).
const EXIT_ERROR: u8 = 2;

/// tfstl host tools: STL specs, and (later) conversion, training, simulation, latency checks.
#[derive(Parser)]
#[command(name = "tfstl", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// STL specifications: check them, evaluate robustness on recorded signals.
    #[command(subcommand)]
    Spec(SpecCommand),
    /// Convert a PyTorch (safetensors) or JSON model into a .tfw weights blob.
    Convert(cli_weights::ConvertArgs),
    /// Write a .tfw blob back as safetensors or JSON (convert gives the same blob back).
    Export(cli_weights::ExportArgs),
    /// Show what a .tfw blob holds and what a firmware needs to run it.
    Inspect(cli_weights::InspectArgs),
    /// Run one closed-loop episode of a blob's controller; CSV of states and controls, then rho.
    Rollout(cli_weights::RolloutArgs),
    /// Write an untrained model blob (PyTorch-default initialisation) for development.
    Init(cli_init::InitArgs),
    /// Check that the controller step fits its deadline (host, or the firmware under QEMU).
    VerifyLatency(cli_latency::LatencyArgs),
    /// Closed-loop evaluation: every strategy on random environments and initial states under
    /// disturbance; success rate, robustness and per-step compute time.
    Simulate(cli_simulate::SimulateArgs),
    /// The paper's experiments (γ and K ablations, x_cov = 11, 100 trials): DIR/report.md + PNGs.
    Report(cli_report::ReportArgs),
    /// Train a controller (Algorithm 1): writes NAME.tfw, NAME.report.json, NAME.metrics.json.
    Train(TrainArgs),
    /// Expert demonstrations: generate human-like runs, import recorded ones, plot them.
    #[command(subcommand)]
    Demos(DemosCommand),
    /// Panics on purpose, so tests can check that the panic hook reports one line.
    #[command(hide = true)]
    InternalPanic,
}

#[derive(Subcommand)]
enum SpecCommand {
    /// Parse a spec; print its canonical form, depth, horizon and the signals it reads.
    Check(CheckArgs),
    /// Robustness ρ of a spec on signals from a CSV file (header row of signal names).
    Eval(EvalArgs),
}

/// The spec, inline or from a file.
#[derive(Args)]
#[group(required = true, multiple = false)]
struct SpecArg {
    /// Spec text.
    #[arg(
        long,
        value_name = "TEXT",
        help = "Spec text, e.g. 'G[0,10] (V < 2) & F d_goal < 0'"
    )]
    spec: Option<String>,
    /// Read the spec text from a file.
    #[arg(long, value_name = "PATH")]
    spec_file: Option<PathBuf>,
}

impl SpecArg {
    fn input(self) -> SpecInput {
        match (self.spec, self.spec_file) {
            (Some(t), _) => SpecInput::Text(t),
            (None, Some(p)) => SpecInput::File(p),
            // clap's group makes exactly one of them present.
            (None, None) => SpecInput::Text(String::new()),
        }
    }
}

#[derive(Args)]
struct CheckArgs {
    #[command(flatten)]
    spec: SpecArg,
}

#[derive(Args)]
struct EvalArgs {
    #[command(flatten)]
    spec: SpecArg,
    /// CSV file: a header row of signal names, then one row per sample.
    #[arg(long, value_name = "FILE")]
    signals: PathBuf,
    /// Smooth (log-sum-exp) semantics at temperature BETA instead of exact min/max.
    #[arg(long, value_name = "BETA", value_parser = parse_beta)]
    smooth: Option<f32>,
    /// Print one JSON object: {"rho", "trace", "grad"} (and "explain" with --explain).
    #[arg(long)]
    json: bool,
    /// Explain which predicate and sample decide ρ(0) (exact semantics).
    #[arg(long)]
    explain: bool,
}

#[derive(Subcommand)]
enum DemosCommand {
    /// Drive the task like a person with a joystick; keep runs that satisfy the spec.
    Generate(GenerateArgs),
    /// Validate demonstration CSVs recorded elsewhere and write them in canonical form.
    Import(ImportArgs),
    /// Draw the demonstrations of a folder over their environments (PNG).
    Plot(PlotArgs),
}

/// The task: a built-in name or a TOML file.
#[derive(Args)]
struct TaskArg {
    /// Built-in task name (`coverage`) or path to a task TOML file.
    #[arg(long, value_name = "NAME|FILE", default_value = "coverage")]
    task: String,
}

#[derive(Args)]
struct GenerateArgs {
    #[command(flatten)]
    task: TaskArg,
    /// Number of demonstrations.
    #[arg(long, default_value_t = 32, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    count: u32,
    /// Seed (the same seed writes byte-identical files).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder.
    #[arg(short, long, value_name = "DIR")]
    out: PathBuf,
    /// Replace the demonstrations already in DIR.
    #[arg(long)]
    force: bool,
}

#[derive(Args)]
struct ImportArgs {
    #[command(flatten)]
    task: TaskArg,
    /// Demonstration CSV files (`# tfstl-demo v1 ...` comment, header t,x,y,psi,V,a,delta).
    #[arg(required = true, value_name = "FILES")]
    files: Vec<PathBuf>,
    /// Output folder.
    #[arg(short, long, value_name = "DIR")]
    out: PathBuf,
    /// Replace the demonstrations already in DIR.
    #[arg(long)]
    force: bool,
    /// Keep runs that violate the spec (rho <= 0) instead of failing.
    #[arg(long)]
    allow_violating: bool,
}

#[derive(Args)]
struct PlotArgs {
    #[command(flatten)]
    task: TaskArg,
    /// Demonstration folder (with index.json).
    #[arg(value_name = "DIR")]
    dir: PathBuf,
    /// PNG file to write.
    #[arg(short, long, value_name = "PNG")]
    out: PathBuf,
}

fn demos_cmd(c: DemosCommand, out: &mut dyn Write) -> Result<Outcome> {
    Ok(match c {
        DemosCommand::Generate(a) => {
            let task = Task::load(&a.task.task)?;
            let opts = GenerateOptions {
                count: a.count as usize,
                seed: a.seed,
                ..GenerateOptions::default()
            };
            demos::cmd::generate(&task, &opts, &a.out, a.force, out)?
        }
        DemosCommand::Import(a) => {
            let task = Task::load(&a.task.task)?;
            demos::cmd::import(&task, &a.files, &a.out, a.force, a.allow_violating, out)?
        }
        DemosCommand::Plot(a) => {
            let task = Task::load(&a.task.task)?;
            demos::cmd::plot(&task, &a.dir, &a.out, out)?
        }
    })
}

fn parse_beta(s: &str) -> Result<f32, String> {
    match s.parse::<f32>() {
        Ok(b) if b.is_finite() && b > 0.0 => Ok(b),
        _ => Err(format!("expected a finite number > 0, found `{s}`")),
    }
}

#[derive(Args)]
struct TrainArgs {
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

fn run(cli: Cli, out: &mut dyn Write) -> Result<Outcome> {
    Ok(match cli.command {
        Command::Spec(SpecCommand::Check(a)) => spec_cmd::check(&a.spec.input(), out)?,
        Command::Spec(SpecCommand::Eval(a)) => {
            let opts = EvalOptions {
                smooth: a.smooth,
                json: a.json,
                explain: a.explain,
            };
            spec_cmd::eval(&a.spec.input(), &a.signals, &opts, out)?
        }
        Command::Convert(a) => cli_weights::convert(a, out)?,
        Command::Export(a) => cli_weights::export(a, out)?,
        Command::Inspect(a) => cli_weights::inspect(a, out)?,
        Command::Rollout(a) => cli_weights::rollout(a, out)?,
        Command::Init(a) => cli_init::run(a, out)?,
        Command::VerifyLatency(a) => cli_latency::run(a, out)?,
        Command::Demos(c) => demos_cmd(c, out)?,
        Command::Simulate(a) => cli_simulate::run(a, out)?,
        Command::Report(a) => cli_report::run(a, out)?,
        Command::Train(a) => {
            let opts = train::TrainOptions {
                config: a.config,
                out_dir: a.out,
                threads: a.threads.map(usize::from),
                resume: a.resume,
                stop_after: a.stop_after,
                progress: !a.quiet,
                eval_only: a.eval_only,
            };
            train::train(&opts, out)?
        }
        Command::InternalPanic => panic!("internal-panic was asked for"),
    })
}

/// Joins a message onto one line.
fn one_line(s: &str) -> String {
    s.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" ")
}

/// Turns any panic into one line on stderr and exit status 2.
fn install_panic_hook() {
    std::panic::set_hook(Box::new(|info| {
        let payload = info.payload();
        let msg = payload
            .downcast_ref::<&str>()
            .map(|s| (*s).to_owned())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown panic".to_owned());
        let at = info
            .location()
            .map(|l| format!(" at {}:{}", l.file(), l.line()))
            .unwrap_or_default();
        let _ = writeln!(
            io::stderr(),
            "error: internal error: {}{at} (please report this)",
            one_line(&msg)
        );
        std::process::exit(EXIT_ERROR as i32);
    }));
}

/// A clap usage error as one line; help and version go through clap unchanged.
fn clap_error(e: clap::Error) -> ExitCode {
    use clap::error::ErrorKind;
    match e.kind() {
        ErrorKind::DisplayHelp
        | ErrorKind::DisplayVersion
        | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            let _ = e.print();
            ExitCode::from(e.exit_code().clamp(0, 255) as u8)
        }
        _ => {
            let text = e.render().to_string();
            let head: Vec<&str> = text.lines().take_while(|l| !l.trim().is_empty()).collect();
            let msg = one_line(&head.join("\n"));
            let msg = msg.strip_prefix("error: ").unwrap_or(&msg);
            let _ = writeln!(io::stderr(), "error: {msg} (see --help)");
            ExitCode::from(EXIT_ERROR)
        }
    }
}

fn main() -> ExitCode {
    install_panic_hook();
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => return clap_error(e),
    };
    let mut out = io::BufWriter::new(io::stdout().lock());
    let result = run(cli, &mut out).and_then(|o| {
        out.flush()?;
        Ok(o)
    });
    match result {
        Ok(o) => ExitCode::from(o.exit_status()),
        Err(e) => {
            // A closed pipe (`tfstl … | head`) is not worth a message.
            if e.chain()
                .filter_map(|c| c.downcast_ref::<io::Error>())
                .any(|io| io.kind() == io::ErrorKind::BrokenPipe)
                || matches!(
                    e.downcast_ref::<spec_cmd::SpecCmdError>(),
                    Some(spec_cmd::SpecCmdError::Output(io)) if io.kind() == io::ErrorKind::BrokenPipe
                )
            {
                return ExitCode::from(EXIT_ERROR);
            }
            let _ = writeln!(io::stderr(), "error: {}", one_line(&format!("{e:#}")));
            ExitCode::from(EXIT_ERROR)
        }
    }
}
