//! `tfstl spec check` and `tfstl spec eval`: arguments, and the commands' output format.

use crate::Outcome;
use crate::spec::csv::{CsvError, SignalTable};
use crate::spec::eval::{eval_json, evaluate, explain};
use crate::spec::{
    HostFormula, SignalNames, SpecError, parse_host, print, signal_name, signals_read,
};
use clap::{Args, Subcommand};
use std::fmt;
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use tfstl::stl::{Mode, StlError};

/// `tfstl spec …`.
#[derive(Subcommand)]
pub enum SpecCommand {
    /// Parse a spec; print its canonical form, depth, horizon and the signals it reads.
    #[command(after_help = GRAMMAR_HELP)]
    Check(CheckArgs),
    /// Robustness ρ of a spec on signals from a CSV file (header row of signal names).
    #[command(after_help = GRAMMAR_HELP)]
    Eval(EvalArgs),
}

/// The grammar pointer under every `spec` command's help.
pub const GRAMMAR_HELP: &str = "Spec grammar (operators, intervals, precedence, definitions, comments): docs/spec.md. \
F/eventually, G/always, U/until, ->/implies, !, &, |; e.g. 'always[0,10] (V < 2) & eventually d_goal < 0'.";

/// The spec, inline or from a file.
#[derive(Args)]
#[group(required = true, multiple = false)]
pub struct SpecArg {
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
    fn input(&self) -> SpecInput {
        match (&self.spec, &self.spec_file) {
            (Some(t), _) => SpecInput::Text(t.clone()),
            (None, Some(p)) => SpecInput::File(p.clone()),
            // clap's group makes exactly one of them present.
            (None, None) => SpecInput::Text(String::new()),
        }
    }
}

/// `tfstl spec check`.
#[derive(Args)]
pub struct CheckArgs {
    #[command(flatten)]
    spec: SpecArg,
}

/// `tfstl spec eval`.
#[derive(Args)]
pub struct EvalArgs {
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

fn parse_beta(s: &str) -> Result<f32, String> {
    match s.parse::<f32>() {
        Ok(b) if b.is_finite() && b > 0.0 => Ok(b),
        _ => Err(format!("expected a finite number > 0, found `{s}`")),
    }
}

/// Runs `tfstl spec …`.
pub fn run(c: &SpecCommand, out: &mut dyn Write) -> Result<Outcome, SpecCmdError> {
    match c {
        SpecCommand::Check(a) => check(&a.spec.input(), out),
        SpecCommand::Eval(a) => {
            let opts = EvalOptions {
                smooth: a.smooth,
                json: a.json,
                explain: a.explain,
            };
            eval(&a.spec.input(), &a.signals, &opts, out)
        }
    }
}

/// Where a spec's text comes from.
#[derive(Clone, Debug)]
pub enum SpecInput {
    /// Given inline (`--spec`).
    Text(String),
    /// A file (`--spec-file`).
    File(PathBuf),
}

/// Why a spec command failed; displays as one line.
#[derive(Debug)]
#[non_exhaustive]
pub enum SpecCmdError {
    /// The spec text is invalid; `source` is `spec` or the spec file's path.
    Spec {
        /// Where the text came from.
        source: String,
        /// The parse error.
        error: SpecError,
    },
    /// A spec file could not be read.
    ReadSpec {
        /// The file.
        path: PathBuf,
        /// Why.
        error: io::Error,
    },
    /// The signal table is invalid.
    Csv(CsvError),
    /// Evaluation failed.
    Stl(StlError),
    /// Writing the output failed.
    Output(io::Error),
}

impl fmt::Display for SpecCmdError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SpecCmdError::Spec { source, error } => error.in_source(source).fmt(f),
            SpecCmdError::ReadSpec { path, error } => {
                write!(f, "cannot read spec file {}: {error}", path.display())
            }
            SpecCmdError::Csv(e) => e.fmt(f),
            SpecCmdError::Stl(e) => write!(f, "evaluation failed: {e}"),
            SpecCmdError::Output(e) => write!(f, "cannot write output: {e}"),
        }
    }
}

impl std::error::Error for SpecCmdError {}

impl From<CsvError> for SpecCmdError {
    fn from(e: CsvError) -> Self {
        SpecCmdError::Csv(e)
    }
}

impl From<StlError> for SpecCmdError {
    fn from(e: StlError) -> Self {
        SpecCmdError::Stl(e)
    }
}

impl From<io::Error> for SpecCmdError {
    fn from(e: io::Error) -> Self {
        SpecCmdError::Output(e)
    }
}

impl SpecInput {
    /// The text, and the name errors should cite (`spec` or the file's path).
    pub fn load(&self) -> Result<(String, String), SpecCmdError> {
        match self {
            SpecInput::Text(t) => Ok((t.clone(), "spec".to_owned())),
            SpecInput::File(p) => std::fs::read_to_string(p)
                .map(|t| (t, p.display().to_string()))
                .map_err(|error| SpecCmdError::ReadSpec {
                    path: p.clone(),
                    error,
                }),
        }
    }

    /// Loads and parses the spec with `names`.
    pub fn parse(&self, names: &mut SignalNames) -> Result<HostFormula, SpecCmdError> {
        let (text, source) = self.load()?;
        parse_host(&text, names).map_err(|error| SpecCmdError::Spec { source, error })
    }
}

/// `spec check`: parses (signals in order of first appearance) and writes
/// `formula: …`, `nodes: …`, `depth: …`, `horizon: …` (samples, `inf` if unbounded) and
/// `signals: …` lines.
pub fn check(input: &SpecInput, out: &mut dyn Write) -> Result<Outcome, SpecCmdError> {
    let mut names = SignalNames::in_order();
    let f = input.parse(&mut names)?;
    let read: Vec<String> = signals_read(&f)
        .into_iter()
        .map(|i| signal_name(names.names(), i))
        .collect();
    writeln!(out, "formula: {}", print(&f, names.names()))?;
    writeln!(out, "nodes: {}", f.len())?;
    writeln!(out, "depth: {}", f.depth())?;
    match f.horizon() {
        Some(h) => writeln!(out, "horizon: {h}")?,
        None => writeln!(out, "horizon: inf")?,
    }
    writeln!(out, "signals: {}", read.join(", "))?;
    Ok(Outcome::Pass)
}

/// Options of `spec eval`.
#[derive(Clone, Copy, Debug, Default)]
pub struct EvalOptions {
    /// Smooth mode at this temperature instead of exact mode.
    pub smooth: Option<f32>,
    /// One JSON object instead of text.
    pub json: bool,
    /// Explain which predicate and sample decide ρ(0).
    pub explain: bool,
}

/// `spec eval`: robustness of the spec on the CSV at `signals`. Text output: ρ(0) on the first
/// line, then (with `explain`) the deciding chain; JSON: see [`eval_json`].
pub fn eval(
    input: &SpecInput,
    signals: &Path,
    opts: &EvalOptions,
    out: &mut dyn Write,
) -> Result<Outcome, SpecCmdError> {
    let table = SignalTable::from_path(signals)?;
    let mut names = SignalNames::fixed(table.names().iter().cloned());
    let f = input.parse(&mut names)?;
    let mode = match opts.smooth {
        Some(beta) => Mode::Smooth { beta },
        None => Mode::Exact,
    };
    let why = if opts.explain {
        Some(explain(&f, &table)?)
    } else {
        None
    };
    if opts.json {
        let ev = evaluate(&f, &table, mode)?;
        writeln!(out, "{}", eval_json(&ev, table.names(), why.as_ref()))?;
    } else {
        let ev = evaluate(&f, &table, mode)?;
        writeln!(out, "{}", ev.rho)?;
        if let Some(w) = &why {
            for line in w.lines(table.names(), opts.smooth.is_some()) {
                writeln!(out, "{line}")?;
            }
        }
    }
    Ok(Outcome::Pass)
}
