//! The `tfstl` command-line tool: a thin layer over the `tfstl_tools` library.
//!
//! Exit status: 0 done / passed, 1 checked and failed, 2 bad input or any other error (one
//! line on stderr, never a Rust panic message).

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
    /// Expert demonstrations: generate human-like runs, import recorded ones, plot them.
    #[command(subcommand)]
    Demos(DemosCommand),
    /// Write an untrained model blob (PyTorch-default initialisation) for development.
    Init(init_cli::InitArgs),
    /// Closed-loop evaluation: every strategy on random environments and initial states under
    /// disturbance; success rate, robustness and per-step compute time.
    Simulate(simulate_cli::SimulateArgs),
    /// The paper's experiments (γ and K ablations, x_cov = 11, 100 trials): DIR/report.md + PNGs.
    Report(report_cli::ReportArgs),
    /// Train a controller (Algorithm 1): writes NAME.tfw, NAME.report.json, NAME.metrics.json.
    Train(TrainArgs),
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
    #[arg(long, default_value_t = 32)]
    count: usize,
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

fn demos_cmd(c: DemosCommand, out: &mut dyn Write) -> Result<Outcome> {
    Ok(match c {
        DemosCommand::Generate(a) => {
            let task = Task::load(&a.task.task)?;
            let opts = GenerateOptions {
                count: a.count,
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
        Command::Demos(c) => demos_cmd(c, out)?,
        Command::Init(a) => init_cli::run(a, out)?,
        Command::Simulate(a) => simulate_cli::run(a, out)?,
        Command::Report(a) => report_cli::run(a, out)?,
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

/// `tfstl init`.
mod init_cli {
    use anyhow::{Context, Result};
    use clap::{Args, ValueEnum};
    use std::io::Write;
    use std::path::PathBuf;
    use tfstl_tools::Outcome;
    use tfstl_tools::init::{self, EncoderChoice, InitOptions};

    #[derive(Clone, Copy, ValueEnum)]
    pub enum Encoder {
        /// MLP over the environment parameters (the MCU choice).
        Mlp,
        /// The paper's CNN over a 4×480×480 image.
        Cnn,
    }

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
        std::fs::write(&a.output, &bytes)
            .with_context(|| format!("writing {}", a.output.display()))?;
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
}

/// `tfstl simulate`.
mod simulate_cli {
    use anyhow::Result;
    use clap::Args;
    use std::io::Write;
    use std::path::PathBuf;
    use tfstl_tools::Outcome;
    use tfstl_tools::simulate::{self, DEFAULT_TRIALS, DEFAULT_WEIGHTS, SimOptions, StrategyKind};
    use tfstl_tools::task::Task;

    /// A parsed `--strategies` list.
    #[derive(Clone)]
    pub struct Strategies(Vec<StrategyKind>);

    fn parse_strategies(s: &str) -> Result<Strategies, String> {
        StrategyKind::parse_list(s).map(Strategies)
    }

    fn parse_positive(s: &str) -> Result<usize, String> {
        match s.parse::<usize>() {
            Ok(n) if n > 0 => Ok(n),
            _ => Err(format!("expected a whole number ≥ 1, found `{s}`")),
        }
    }

    fn parse_finite(s: &str) -> Result<f32, String> {
        match s.parse::<f32>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(format!("expected a finite number, found `{s}`")),
        }
    }

    #[derive(Args)]
    pub struct SimulateArgs {
        /// Controller blob (default: the shipped paper-size model, LSTM 128 + CNN encoder).
        #[arg(long, value_name = "W.tfw", default_value = DEFAULT_WEIGHTS)]
        weights: PathBuf,
        /// Task: environment and initial-state sampling, rendering (built-in name or TOML file).
        #[arg(long, value_name = "NAME|FILE", default_value = "coverage")]
        task: String,
        /// Comma-separated: open-loop, tf, tfstarN (up to N adaptation steps per step), baseline.
        #[arg(long, value_name = "LIST", value_parser = parse_strategies,
              default_value = "open-loop,tf,tfstar1,tfstar3,baseline")]
        strategies: Strategies,
        /// Number of trials (environment, initial state, disturbance sequence).
        #[arg(long, value_name = "N", value_parser = parse_positive, default_value_t = DEFAULT_TRIALS)]
        trials: usize,
        /// Seed of the trials (same seed: same trajectories and table, timings aside).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Fix the environment: coverage disc at X (e.g. 11, out of distribution).
        #[arg(long, value_name = "X", value_parser = parse_finite, allow_negative_numbers = true)]
        x_cov: Option<f32>,
        /// Print one JSON object instead of the table.
        #[arg(long)]
        json: bool,
        /// Write trajectories.png, robustness.png and step_times.png into DIR.
        #[arg(long, value_name = "DIR")]
        plots: Option<PathBuf>,
        /// Worker threads (1 keeps step timings on one otherwise idle core).
        #[arg(long, value_name = "N", value_parser = parse_positive, default_value_t = 1)]
        threads: usize,
    }

    pub fn run(a: SimulateArgs, out: &mut dyn Write) -> Result<Outcome> {
        let opts = SimOptions {
            weights: a.weights,
            task: a.task,
            strategies: a.strategies.0,
            trials: a.trials,
            seed: a.seed,
            x_cov: a.x_cov,
            threads: a.threads,
            progress: true,
        };
        let sim = simulate::simulate(&opts)?;
        let plots = match &a.plots {
            Some(dir) => {
                let task = Task::load(&opts.task)?;
                simulate::plot::write_plots(&sim, &task, dir)?
            }
            None => Vec::new(),
        };
        if a.json {
            let mut v = sim.to_json();
            v["plots"] = serde_json::json!(plots);
            writeln!(out, "{}", serde_json::to_string_pretty(&v)?)?;
        } else {
            write!(out, "{}", sim.text())?;
            for p in &plots {
                writeln!(out, "wrote {}", p.display())?;
            }
        }
        Ok(Outcome::Pass)
    }
}

/// `tfstl report`.
mod report_cli {
    use anyhow::Result;
    use clap::Args;
    use std::io::Write;
    use std::path::PathBuf;
    use tfstl_tools::Outcome;
    use tfstl_tools::report::{self, ABLATION_DIR, ReportOptions};

    fn parse_positive(s: &str) -> Result<usize, String> {
        match s.parse::<usize>() {
            Ok(n) if n > 0 => Ok(n),
            _ => Err(format!("expected a whole number ≥ 1, found `{s}`")),
        }
    }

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
        /// Folder of trained ablation models (NAME.tfw + NAME.toml), read unless --quick.
        #[arg(long, value_name = "DIR", default_value = ABLATION_DIR)]
        ablation_dir: PathBuf,
        /// Worker threads for training and untimed runs (default: every core).
        #[arg(long, value_name = "N", value_parser = parse_positive)]
        threads: Option<usize>,
        /// Seed of every experiment's trials.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    }

    pub fn run(a: ReportArgs, out: &mut dyn Write) -> Result<Outcome> {
        let threads = a
            .threads
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
        let opts = ReportOptions {
            out: a.out,
            quick: a.quick,
            weights: a.weights,
            ablation_dir: a.ablation_dir,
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
