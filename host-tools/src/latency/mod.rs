//! `tfstl verify-latency`: does the controller step fit its deadline, and the firmware its
//! memory budget?
//!
//! - [`host`]: runs the step loop of N closed-loop episodes per strategy on this machine,
//!   pinned to at most `cores` cores (optionally with the other cores kept busy), and reports
//!   percentiles of the wall-clock time of `Controller::step`.
//! - [`qemu`]: builds and runs the firmware on QEMU's Cortex-M4F (`firmware/`), reads its
//!   instruction counts, converts them to time at a clock and cycles-per-instruction
//!   assumption (QEMU counts instructions, not cycles: CPI 1 is a lower bound), checks the
//!   trajectories against the host bit for bit, and reads flash and RAM from the ELF.

mod elf;
pub mod footprint;
pub mod host;
pub mod qemu;

use std::fmt;
use tfstl::controller::Strategy;

pub use crate::stats::Percentiles;
pub use elf::{ElfError, Sections, sections};

/// Why verify-latency could not run (exit status 2).
#[derive(Debug)]
pub enum LatencyError {
    /// Bad arguments.
    Usage(String),
    /// The weights file.
    Weights(String),
    /// A tool is missing (QEMU, cargo).
    Missing(String),
    /// Building or running the firmware failed before it reported anything.
    Firmware(String),
    /// An I/O error.
    Io(String, std::io::Error),
}

impl fmt::Display for LatencyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LatencyError::Usage(m) | LatencyError::Weights(m) | LatencyError::Missing(m) => {
                f.write_str(m)
            }
            LatencyError::Firmware(m) => write!(f, "firmware: {m}"),
            LatencyError::Io(what, e) => write!(f, "{what}: {e}"),
        }
    }
}

impl std::error::Error for LatencyError {}

/// Parses `tf,tfstar1,tfstar3` (also `open-loop`, `tfstarN`).
pub fn parse_strategies(s: &str) -> Result<Vec<Strategy>, LatencyError> {
    let mut out = Vec::new();
    for name in s.split(',').map(str::trim).filter(|n| !n.is_empty()) {
        let st = match name {
            "tf" => Strategy::Tf,
            "open-loop" | "openloop" => Strategy::OpenLoop,
            n => match n.strip_prefix("tfstar").map(str::parse::<u8>) {
                Some(Ok(k)) if k > 0 => Strategy::TfStar(k),
                _ => {
                    return Err(LatencyError::Usage(format!(
                        "unknown strategy `{n}` (expected tf, open-loop or tfstarN with N ≥ 1)"
                    )));
                }
            },
        };
        if !out.contains(&st) {
            out.push(st);
        }
    }
    if out.is_empty() {
        return Err(LatencyError::Usage("no strategy given".into()));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strategies() {
        assert_eq!(
            parse_strategies("tf, tfstar1,tfstar3,tf").unwrap(),
            vec![Strategy::Tf, Strategy::TfStar(1), Strategy::TfStar(3)]
        );
        assert!(parse_strategies("tfstar0").is_err());
        assert!(parse_strategies("fast").is_err());
        assert!(parse_strategies("").is_err());
    }
}
