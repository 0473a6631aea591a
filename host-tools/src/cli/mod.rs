//! The `tfstl` command line: one module per subcommand, each with its clap arguments and the
//! glue from them to the library (what it reads, calls and prints). `main.rs` only parses and
//! dispatches; the commands' logic lives in the feature modules.

pub mod convert;
pub mod demos;
pub mod export;
pub mod init;
pub mod inspect;
pub mod merge;
pub mod report;
pub mod rollout;
pub mod simulate;
pub mod spec;
pub mod train;
pub mod verify_latency;

use crate::cli::spec::SpecCmdError;
use clap::Args;
use std::io::{self, Write};

/// `--task`: a built-in name or a TOML file.
#[derive(Args)]
pub struct TaskArg {
    /// Built-in task name (`coverage`) or path to a task TOML file.
    #[arg(long, value_name = "NAME|FILE", default_value = "coverage")]
    pub task: String,
}

/// A whole number ≥ 1.
pub fn parse_positive(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(n) if n > 0 => Ok(n),
        _ => Err(format!("expected a whole number ≥ 1, found `{s}`")),
    }
}

/// A finite number.
pub fn parse_finite(s: &str) -> Result<f32, String> {
    match s.parse::<f32>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(format!("expected a finite number, found `{s}`")),
    }
}

/// Exit status for errors (bad input, unreadable files, internal errors).
pub const EXIT_ERROR: u8 = 2;

/// Joins a message onto one line.
pub fn one_line(s: &str) -> String {
    s.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" ")
}

/// Turns any panic into one line on stderr and exit status 2.
pub fn install_panic_hook() {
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

/// Prints a clap usage error as one line and returns exit status 2; help and version go
/// through clap unchanged (with its exit status).
pub fn clap_error(e: clap::Error) -> u8 {
    use clap::error::ErrorKind;
    match e.kind() {
        ErrorKind::DisplayHelp
        | ErrorKind::DisplayVersion
        | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            let _ = e.print();
            e.exit_code().clamp(0, 255) as u8
        }
        _ => {
            let text = e.render().to_string();
            let head: Vec<&str> = text.lines().take_while(|l| !l.trim().is_empty()).collect();
            let msg = one_line(&head.join("\n"));
            let msg = msg.strip_prefix("error: ").unwrap_or(&msg);
            let _ = writeln!(io::stderr(), "error: {msg} (see --help)");
            EXIT_ERROR
        }
    }
}

/// Prints a command's error as one line on stderr (nothing for a closed pipe, as in
/// `tfstl … | head`) and returns exit status 2.
pub fn report_error(e: &anyhow::Error) -> u8 {
    let broken_pipe = e
        .chain()
        .filter_map(|c| c.downcast_ref::<io::Error>())
        .any(|io| io.kind() == io::ErrorKind::BrokenPipe)
        || matches!(
            e.downcast_ref::<SpecCmdError>(),
            Some(SpecCmdError::Output(io)) if io.kind() == io::ErrorKind::BrokenPipe
        );
    if !broken_pipe {
        let _ = writeln!(io::stderr(), "error: {}", one_line(&format!("{e:#}")));
    }
    EXIT_ERROR
}
