//! The `tfstl` command-line tool: parses the command line and dispatches to
//! [`tfstl_tools::cli`], one module per subcommand.
//!
//! Exit status: 0 done / passed, 1 checked and failed, 2 bad input or any other error (one
//! line on stderr, never a Rust panic message).

use anyhow::Result;
use clap::{Parser, Subcommand};
use std::io::{self, Write};
use std::process::ExitCode;
use tfstl_tools::Outcome;
use tfstl_tools::cli::{
    self, convert, demos, export, init, inspect, merge, report, rollout, simulate, spec, train,
    verify_latency,
};

/// tfstl host tools: STL specs, training, conversion, simulation, latency checks.
#[derive(Parser)]
#[command(name = "tfstl", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// STL specifications: check them, evaluate robustness on recorded signals.
    #[command(subcommand, after_help = spec::GRAMMAR_HELP)]
    Spec(spec::SpecCommand),
    /// Convert a PyTorch (safetensors) or JSON model into a .tfw weights blob.
    Convert(convert::ConvertArgs),
    /// Write a .tfw blob back as safetensors or JSON (convert gives the same blob back).
    Export(export::ExportArgs),
    /// Show what a .tfw blob holds and what a firmware needs to run it.
    Inspect(inspect::InspectArgs),
    /// Run one closed-loop episode of a blob's controller (given, or a trial of simulate);
    /// CSV of states and controls, then rho.
    Rollout(rollout::RolloutArgs),
    /// Write an untrained model blob (PyTorch-default initialisation) for development.
    Init(init::InitArgs),
    /// Check that the controller step fits its deadline (host, or the firmware under QEMU).
    VerifyLatency(verify_latency::LatencyArgs),
    /// Closed-loop evaluation: every strategy on random environments and initial states under
    /// disturbance; success rate, robustness and per-step compute time.
    Simulate(simulate::SimulateArgs),
    /// The shards of a sharded simulate run (simulate --shard I/N --out DIR) → the table and
    /// JSON of one unsharded run, after checking they are complete and of one run.
    Merge(merge::MergeArgs),
    /// The paper's experiments (γ and K ablations, x_cov = 11, 100 trials): DIR/report.md + PNGs.
    Report(report::ReportArgs),
    /// Train a controller (Algorithm 1): writes NAME.tfw, NAME.report.json, NAME.metrics.json.
    Train(train::TrainArgs),
    /// Expert demonstrations: generate human-like runs, import recorded ones, plot them.
    #[command(subcommand)]
    Demos(demos::DemosCommand),
    /// Panics on purpose, so tests can check that the panic hook reports one line.
    #[command(hide = true)]
    InternalPanic,
}

fn run(c: Command, out: &mut dyn Write) -> Result<Outcome> {
    Ok(match c {
        Command::Spec(c) => spec::run(&c, out)?,
        Command::Convert(a) => convert::run(a, out)?,
        Command::Export(a) => export::run(a, out)?,
        Command::Inspect(a) => inspect::run(a, out)?,
        Command::Rollout(a) => rollout::run(a, out)?,
        Command::Init(a) => init::run(a, out)?,
        Command::VerifyLatency(a) => verify_latency::run(a, out)?,
        Command::Simulate(a) => simulate::run(a, out)?,
        Command::Merge(a) => merge::run(a, out)?,
        Command::Report(a) => report::run(a, out)?,
        Command::Train(a) => train::run(a, out)?,
        Command::Demos(c) => demos::run(&c, out)?,
        Command::InternalPanic => panic!("internal-panic was asked for"),
    })
}

fn main() -> ExitCode {
    cli::install_panic_hook();
    let c = match Cli::try_parse() {
        Ok(c) => c.command,
        Err(e) => return ExitCode::from(cli::clap_error(e)),
    };
    let mut out = io::BufWriter::new(io::stdout().lock());
    let result = run(c, &mut out).and_then(|o| {
        out.flush()?;
        Ok(o)
    });
    ExitCode::from(match result {
        Ok(o) => o.exit_status(),
        Err(e) => cli::report_error(&e),
    })
}
