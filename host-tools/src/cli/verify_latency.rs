//! `tfstl verify-latency`: the controller step against its deadline, on the host or on the
//! firmware under QEMU.

use crate::Outcome;
use crate::latency::host::{self, HostOptions};
use crate::latency::qemu::{self, FwBoard, QemuOptions};
use crate::latency::{LatencyError, parse_strategies};
use anyhow::Result;
use clap::Args;
use std::io::Write;
use std::path::PathBuf;

/// `tfstl verify-latency`.
#[derive(Args)]
#[command(after_help = "--weights is required, e.g.\n  \
    tfstl verify-latency --weights weights/coverage-h32.tfw          # host, pinned cores\n  \
    tfstl verify-latency --qemu --weights weights/coverage-h32.tfw   # the firmware under QEMU")]
pub struct LatencyArgs {
    /// The weights blob (required), e.g. weights/coverage-h32.tfw.
    #[arg(long, value_name = "W.tfw")]
    weights: PathBuf,
    /// Host: the task the random episodes' environments and initial states are drawn from
    /// (built-in name or TOML file).
    #[arg(long, value_name = "NAME|FILE", default_value = "coverage")]
    task: String,
    /// Strategies to time (tf, open-loop, tfstarN).
    #[arg(long, default_value = "tf,tfstar1,tfstar3")]
    strategies: String,
    /// Disturbance samples M for TF* (host: default the blob's; qemu: filter).
    #[arg(long, value_name = "M")]
    samples: Option<u16>,
    /// Deadline per step, e.g. 500ms, 0.5s, 800us (default: the blob's control period).
    #[arg(long, value_name = "TIME", value_parser = parse_time)]
    deadline: Option<f64>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    json: bool,
    /// Host: episodes per strategy.
    #[arg(long, default_value_t = 20)]
    episodes: usize,
    /// Host: most cores (and worker threads) to use, each thread pinned to one.
    #[arg(long, default_value_t = 2)]
    cores: usize,
    /// Host: keep the cores not used by the workers busy.
    #[arg(long)]
    load: bool,
    /// Host: seed of the random episodes.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Build and run the firmware under QEMU (Cortex-M4F) instead of timing on the host.
    #[arg(long)]
    qemu: bool,
    /// QEMU: the firmware workspace.
    #[arg(long, value_name = "DIR")]
    firmware: Option<PathBuf>,
    /// QEMU: the board to build for (mps2-an386: Cortex-M4F; stm32f4: the STM32F405/407
    /// build, run under QEMU netduinoplus2; mps2-an500: a Cortex-M7 build).
    #[arg(long, default_value = "mps2-an386")]
    board: String,
    /// QEMU: cargo features of the firmware build, comma-separated (`h128-full-gates`: the
    /// NH = 128 tape keeps every step's gates, for a part with at least 162 KiB of RAM).
    #[arg(long, value_name = "LIST", default_value = "")]
    firmware_features: String,
    /// QEMU: core clock for converting instructions to time.
    #[arg(long, default_value_t = 168.0)]
    mhz: f64,
    /// QEMU: cycles per instruction assumed (1 = a lower bound on time).
    #[arg(long, default_value_t = 1.0)]
    cpi: f64,
    /// QEMU: flash budget in KiB.
    #[arg(long, default_value_t = 1024)]
    flash_kib: u64,
    /// QEMU: RAM budget in KiB (static + peak stack).
    #[arg(long, default_value_t = 192)]
    ram_kib: u64,
    /// QEMU: compare the footprint with this snapshot (fail on growth over --tolerance).
    #[arg(long, value_name = "FILE")]
    snapshot: Option<PathBuf>,
    /// QEMU: write the footprint snapshot to FILE.
    #[arg(long, value_name = "FILE")]
    write_snapshot: Option<PathBuf>,
    /// QEMU: allowed footprint growth over the snapshot, percent.
    #[arg(long, default_value_t = 2.0)]
    tolerance_pct: f64,
}

/// `500ms`, `0.5s`, `800us`, or seconds.
fn parse_time(s: &str) -> Result<f64, String> {
    let (num, scale) = if let Some(n) = s.strip_suffix("ms") {
        (n, 1e-3)
    } else if let Some(n) = s.strip_suffix("us") {
        (n, 1e-6)
    } else if let Some(n) = s.strip_suffix('s') {
        (n, 1.0)
    } else {
        (s, 1.0)
    };
    match num.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v * scale),
        _ => Err(format!("expected a positive time like 500ms, found `{s}`")),
    }
}

/// `a,b-c` → `["a", "b-c"]`; a name that is not a cargo feature name is a usage error.
fn parse_features(s: &str) -> Result<Vec<String>, LatencyError> {
    let names: Vec<String> = s
        .split(',')
        .map(str::trim)
        .filter(|f| !f.is_empty())
        .map(str::to_owned)
        .collect();
    for f in &names {
        let ok = f
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
        if !ok {
            return Err(LatencyError::Usage(format!(
                "--firmware-features: `{f}` is not a feature name (letters, digits, - and _)"
            )));
        }
    }
    Ok(names)
}

fn default_firmware() -> PathBuf {
    let here = PathBuf::from("firmware");
    if here.join("Cargo.toml").is_file() {
        return here;
    }
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../firmware"))
}

/// Runs `tfstl verify-latency`.
pub fn run(a: LatencyArgs, out: &mut dyn Write) -> Result<Outcome> {
    let strategies = parse_strategies(&a.strategies)?;
    for (name, v) in [
        ("--mhz", a.mhz),
        ("--cpi", a.cpi),
        ("--tolerance-pct", a.tolerance_pct + 1.0),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(LatencyError::Usage(format!("{name} must be a positive number")).into());
        }
    }
    let features = parse_features(&a.firmware_features)?;
    let pass = if a.qemu {
        let r = qemu::run(&QemuOptions {
            weights: a.weights,
            firmware: a.firmware.unwrap_or_else(default_firmware),
            board: FwBoard::parse(&a.board)?,
            features,
            strategies,
            samples: a.samples,
            mhz: a.mhz,
            cpi: a.cpi,
            deadline_s: a.deadline,
            flash_budget: a.flash_kib * 1024,
            ram_budget: a.ram_kib * 1024,
            snapshot: a.snapshot,
            write_snapshot: a.write_snapshot,
            tolerance: a.tolerance_pct / 100.0,
        })?;
        if a.json {
            writeln!(out, "{}", serde_json::to_string(&r)?)?;
        } else {
            write!(out, "{}", r.render())?;
        }
        r.pass
    } else {
        if a.cores == 0 {
            return Err(LatencyError::Usage("--cores must be at least 1".into()).into());
        }
        let r = host::run(&HostOptions {
            weights: a.weights,
            task: a.task,
            episodes: a.episodes,
            strategies,
            samples: a.samples,
            cores: a.cores,
            load: a.load,
            deadline_s: a.deadline,
            seed: a.seed,
        })?;
        if a.json {
            writeln!(out, "{}", serde_json::to_string(&r)?)?;
        } else {
            write!(out, "{}", r.render())?;
        }
        r.pass
    };
    Ok(if pass { Outcome::Pass } else { Outcome::Fail })
}
