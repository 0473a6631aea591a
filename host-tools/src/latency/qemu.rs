//! QEMU latency: build and run the firmware (`cargo run --release` in `firmware/`) with the
//! blob, parse its instruction counts, check its trajectories against the host bit for bit,
//! and read its footprint from the ELF.

use super::footprint::Footprint;
use super::host::read_blob;
use super::{LatencyError, Percentiles, sections};
use crate::registry::{lstm_pack, packed};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use tfstl::controller::Strategy;
use tfstl::encoder::{MlpEncoder, MlpEncoderTape};
use tfstl::weights::{AlignedBlob, decode, encoder_kind};
use tfstl_episodes::fixed::{self, CAP, FwState, NP, NS, NT};
use tfstl_episodes::{Episode, NoProbe, StrategyName, run_episode};

/// What to run.
#[derive(Clone, Debug)]
pub struct QemuOptions {
    /// The blob (NH 32 or 128, MLP encoder over `[x_cov]`).
    pub weights: PathBuf,
    /// The firmware workspace.
    pub firmware: PathBuf,
    /// Cargo features of the firmware build (e.g. `h128-full-gates`).
    pub features: Vec<String>,
    /// Strategies whose steps count (episodes of other strategies are still checked).
    pub strategies: Vec<Strategy>,
    /// Only TF* episodes with this `M` count (default: all).
    pub samples: Option<u16>,
    /// Core clock in MHz for the time conversion.
    pub mhz: f64,
    /// Cycles per instruction assumed (1 = lower bound).
    pub cpi: f64,
    /// Deadline in seconds (default: the blob's Δt).
    pub deadline_s: Option<f64>,
    /// Flash budget in bytes.
    pub flash_budget: u64,
    /// RAM budget in bytes (static + peak stack).
    pub ram_budget: u64,
    /// Compare the footprint with this snapshot.
    pub snapshot: Option<PathBuf>,
    /// Write the footprint snapshot here.
    pub write_snapshot: Option<PathBuf>,
    /// Allowed growth over the snapshot (fraction).
    pub tolerance: f64,
}

/// One episode as the firmware reported it.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct FwEpisode {
    /// Strategy name.
    pub strategy: String,
    /// `M`.
    pub samples: u16,
    /// Steps.
    pub steps: u16,
    /// `(t, instructions, adaptation steps)` per step.
    pub step: Vec<(u16, u64, u8)>,
    /// Trajectory hash.
    pub hash: Option<u64>,
    /// Robustness bits.
    pub rho_bits: Option<u32>,
    /// The firmware's own check against the build-time host results.
    pub fw_ok: bool,
}

/// The firmware's output, parsed.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct FwRun {
    /// Variant name.
    pub variant: String,
    /// FPU configured for IEEE arithmetic.
    pub fpu_ok: bool,
    /// Instructions to decode the blob.
    pub decode_instr: Option<u64>,
    /// Episodes.
    pub episodes: Vec<FwEpisode>,
    /// Peak stack (bytes).
    pub stack_peak: Option<u64>,
    /// The firmware's summary line said ok.
    pub summary_ok: bool,
}

fn field<'a>(line: &'a str, key: &str) -> Option<&'a str> {
    line.split_whitespace()
        .find_map(|w| w.strip_prefix(key).and_then(|r| r.strip_prefix('=')))
}

fn num<T: std::str::FromStr>(line: &str, key: &str) -> Option<T> {
    field(line, key)?.parse().ok()
}

fn hex(line: &str, key: &str) -> Option<u64> {
    u64::from_str_radix(field(line, key)?.strip_prefix("0x")?, 16).ok()
}

/// Parses the firmware's semihosting output (see `firmware/src/closed_loop.rs`).
pub fn parse_output(text: &str) -> FwRun {
    let mut r = FwRun::default();
    for line in text.lines().map(str::trim) {
        let first = line.split_whitespace().next().unwrap_or("");
        match first {
            "fw" => r.variant = field(line, "variant").unwrap_or("").to_owned(),
            "fpu" => r.fpu_ok = line.ends_with(" ok"),
            "decode" => r.decode_instr = num(line, "instr"),
            "episode" => r.episodes.push(FwEpisode {
                strategy: field(line, "strategy").unwrap_or("").to_owned(),
                samples: num(line, "m").unwrap_or(0),
                steps: num(line, "steps").unwrap_or(0),
                ..FwEpisode::default()
            }),
            "step" => {
                if let (Some(e), Some(t), Some(i)) =
                    (r.episodes.last_mut(), num(line, "t"), num(line, "instr"))
                {
                    e.step.push((t, i, num(line, "adapt").unwrap_or(0)));
                }
            }
            "result" => {
                if let Some(e) = r.episodes.last_mut() {
                    e.hash = hex(line, "hash");
                    e.rho_bits = hex(line, "rho").map(|v| v as u32);
                    e.fw_ok = line.ends_with(" ok");
                }
            }
            "stack" => r.stack_peak = num(line, "peak"),
            "summary" => r.summary_ok = line.ends_with(" ok"),
            _ => {}
        }
    }
    r
}

/// Latency of one strategy on the target.
#[derive(Clone, Debug, Serialize)]
pub struct TargetLatency {
    /// `tf`, `tfstar3`, …
    pub strategy: String,
    /// `M`.
    pub samples: u16,
    /// Instructions per step.
    pub instructions: Percentiles,
    /// Worst-case step time at `mhz` and `cpi`, ms.
    pub worst_ms: f64,
    /// Most adaptation steps at one step.
    pub max_adapt: u8,
}

/// The QEMU report.
#[derive(Clone, Debug, Serialize)]
pub struct QemuReport {
    /// `qemu`.
    pub mode: &'static str,
    /// The blob.
    pub weights: String,
    /// Firmware variant.
    pub variant: String,
    /// Cargo features of the firmware build.
    pub features: Vec<String>,
    /// Clock and CPI of the conversion.
    pub mhz: f64,
    /// Cycles per instruction assumed.
    pub cpi: f64,
    /// Deadline, ms.
    pub deadline_ms: f64,
    /// Per strategy (and `M`).
    pub strategies: Vec<TargetLatency>,
    /// Instructions to decode the blob at boot.
    pub decode_instr: Option<u64>,
    /// Footprint.
    pub footprint: Footprint,
    /// Budgets (flash, RAM), bytes.
    pub budget: (u64, u64),
    /// Per episode: the firmware's trajectory hash equals the host's.
    pub host_equal: Vec<bool>,
    /// Footprint against the snapshot (lines), if one was given.
    pub snapshot_diff: Vec<String>,
    /// Reasons for failure (empty: pass).
    pub failures: Vec<String>,
    /// Everything held.
    pub pass: bool,
}

impl QemuReport {
    /// Human-readable report.
    pub fn render(&self) -> String {
        let mut s = String::new();
        let features = if self.features.is_empty() {
            String::new()
        } else {
            format!(" (features {})", self.features.join(","))
        };
        let _ = writeln!(
            s,
            "verify-latency qemu: firmware {}{features} with {} (Cortex-M4F under QEMU -icount; \
             times at {} MHz x {} cycles/instruction: QEMU counts instructions, so CPI 1 is a \
             lower bound)",
            self.variant, self.weights, self.mhz, self.cpi
        );
        let _ = writeln!(
            s,
            "{:<10} {:>3} {:>6} {:>12} {:>12} {:>12} {:>10} {:>9}",
            "strategy", "M", "steps", "p50 instr", "p99 instr", "max instr", "max ms", "max adapt"
        );
        for r in &self.strategies {
            let _ = writeln!(
                s,
                "{:<10} {:>3} {:>6} {:>12.0} {:>12.0} {:>12.0} {:>10.3} {:>9}",
                r.strategy,
                r.samples,
                r.instructions.n,
                r.instructions.p50,
                r.instructions.p99,
                r.instructions.max,
                r.worst_ms,
                r.max_adapt
            );
        }
        let f = &self.footprint;
        let _ = writeln!(
            s,
            "footprint: flash {} B ({:.1} KiB, budget {:.0} KiB), RAM {} B static + {} B peak \
             stack = {:.1} KiB (budget {:.0} KiB)",
            f.flash_bytes,
            f.flash_bytes as f64 / 1024.0,
            self.budget.0 as f64 / 1024.0,
            f.ram_static_bytes,
            f.stack_peak_bytes,
            f.ram_total() as f64 / 1024.0,
            self.budget.1 as f64 / 1024.0
        );
        let same = self.host_equal.iter().filter(|&&b| b).count();
        let _ = writeln!(
            s,
            "host = target: {same}/{} episodes bit-identical (trajectory hash and robustness)",
            self.host_equal.len()
        );
        for l in &self.snapshot_diff {
            let _ = writeln!(s, "snapshot: {l}");
        }
        for l in &self.failures {
            let _ = writeln!(s, "FAIL: {l}");
        }
        let _ = writeln!(
            s,
            "deadline {:.1} ms, budgets: {}",
            self.deadline_ms,
            if self.pass { "PASS" } else { "FAIL" }
        );
        s
    }
}

/// Whether `qemu-system-arm` is on the `PATH`.
pub fn qemu_available() -> bool {
    std::env::var_os("PATH")
        .is_some_and(|p| std::env::split_paths(&p).any(|d| d.join("qemu-system-arm").is_file()))
}

struct VariantInfo {
    name: &'static str,
    ne: usize,
    episodes: &'static [Episode],
}

fn variant(nh: u16) -> Option<VariantInfo> {
    match nh as usize {
        fixed::h32::NH => Some(VariantInfo {
            name: "h32",
            ne: fixed::h32::NE,
            episodes: fixed::h32::EPISODES,
        }),
        fixed::h128::NH => Some(VariantInfo {
            name: "h128",
            ne: fixed::h128::NE,
            episodes: fixed::h128::EPISODES,
        }),
        _ => None,
    }
}

/// The host's results for the firmware's episodes: `(hash, rho bits)` each, and the blob's Δt.
fn host_results<const NH: usize, const NE: usize>(
    blob: &AlignedBlob,
    episodes: &[Episode],
) -> Result<(Vec<Option<(u64, u32)>>, f32), LatencyError> {
    let d = decode::<MlpEncoder<'_, NP, NE>, NH, NE, CAP, NS, NT>(blob.bytes())
        .map_err(|e| LatencyError::Weights(format!("blob: {e}")))?;
    // The host's packed LSTM copy, so host = target also checks its bits against the
    // firmware's plain products.
    let pack = lstm_pack(&d.model);
    let model = packed(&d.model, &pack);
    let mut st = Box::new(FwState::<NH>::new());
    let mut scratch = MlpEncoderTape::<NE>::zeros();
    let out = episodes
        .iter()
        .map(|ep| {
            run_episode(&model, ep, &[ep.x_cov], &mut scratch, &mut st, &mut NoProbe)
                .ok()
                .map(|r| (r.hash, r.rho.to_bits()))
        })
        .collect();
    Ok((out, d.model.config.dynamics.dt))
}

/// The firmware workspace's target directory as cargo resolves it (`CARGO_TARGET_DIR`, config),
/// `<firmware>/target` when cargo cannot say.
fn target_dir(fw: &Path) -> PathBuf {
    Command::new("cargo")
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .current_dir(fw)
        .output()
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| serde_json::from_slice::<serde_json::Value>(&o.stdout).ok())
        .and_then(|v| v["target_directory"].as_str().map(PathBuf::from))
        .unwrap_or_else(|| fw.join("target"))
}

fn absolute(p: &Path) -> Result<PathBuf, LatencyError> {
    std::fs::canonicalize(p).map_err(|e| LatencyError::Io(format!("{}", p.display()), e))
}

/// Builds and runs the firmware, and checks it.
pub fn run(opts: &QemuOptions) -> Result<QemuReport, LatencyError> {
    if !qemu_available() {
        return Err(LatencyError::Missing(
            "qemu-system-arm not found on PATH (install it: apt-get install qemu-system-arm)"
                .into(),
        ));
    }
    let (blob, header) = read_blob(&opts.weights)?;
    let k = header.key;
    let v = variant(k.nh).ok_or_else(|| {
        LatencyError::Weights(format!(
            "{}: hidden size {} has no firmware variant (32 or 128)",
            opts.weights.display(),
            k.nh
        ))
    })?;
    if k.encoder != encoder_kind::MLP || k.env_in != NP as u16 || k.code as usize != v.ne {
        return Err(LatencyError::Weights(format!(
            "{}: firmware {} runs the MLP encoder over [x_cov] with NE {}; the blob has encoder \
             kind {}, input {}, NE {} (a CNN blob cannot run on the MCU)",
            opts.weights.display(),
            v.name,
            v.ne,
            k.encoder,
            k.env_in,
            k.code
        )));
    }
    let (host, dt) = match v.name {
        "h32" => host_results::<{ fixed::h32::NH }, { fixed::h32::NE }>(&blob, v.episodes)?,
        _ => host_results::<{ fixed::h128::NH }, { fixed::h128::NE }>(&blob, v.episodes)?,
    };
    let weights = absolute(&opts.weights)?;
    let fw = absolute(&opts.firmware)?;
    let bin = format!("closed-loop-{}", v.name);
    let mut cargo = Command::new("cargo");
    cargo.args(["run", "--release", "--quiet", "--bin", &bin]);
    if !opts.features.is_empty() {
        cargo.args(["--features", &opts.features.join(",")]);
    }
    let out = cargo
        .current_dir(&fw)
        .env(format!("TFSTL_FW_BLOB_{}", v.name.to_uppercase()), &weights)
        .output()
        .map_err(|e| LatencyError::Io("running cargo in the firmware directory".into(), e))?;
    let text = String::from_utf8_lossy(&out.stdout);
    let parsed = parse_output(&text);
    if parsed.variant.is_empty() {
        let err = String::from_utf8_lossy(&out.stderr);
        // Cargo's own `error:` line if there is one, else the last line said.
        let last = err
            .lines()
            .find(|l| l.starts_with("error"))
            .or_else(|| err.lines().rev().find(|l| !l.trim().is_empty()))
            .unwrap_or("");
        return Err(LatencyError::Firmware(format!(
            "`cargo run --release --bin {bin}` in {} produced no firmware output ({}): {last}",
            fw.display(),
            out.status
        )));
    }
    let elf = target_dir(&fw)
        .join("thumbv7em-none-eabihf/release")
        .join(&bin);
    let bytes =
        std::fs::read(&elf).map_err(|e| LatencyError::Io(format!("{}", elf.display()), e))?;
    let secs =
        sections(&bytes).map_err(|e| LatencyError::Firmware(format!("{}: {e}", elf.display())))?;
    let footprint = Footprint {
        flash_bytes: secs.flash(),
        ram_static_bytes: secs.ram(),
        stack_peak_bytes: parsed.stack_peak.unwrap_or(0),
    };
    let mut failures = Vec::new();
    if !out.status.success() || !parsed.summary_ok {
        failures.push(format!("the firmware reported failure ({})", out.status));
    }
    if !parsed.fpu_ok {
        failures.push("FPU not in IEEE mode (CPACR / FPSCR.FZ / DN / RMode)".into());
    }
    if parsed.episodes.len() != v.episodes.len() {
        failures.push(format!(
            "{} of {} episodes reported",
            parsed.episodes.len(),
            v.episodes.len()
        ));
    }
    let host_equal: Vec<bool> = parsed
        .episodes
        .iter()
        .zip(&host)
        .map(|(e, h)| matches!((e.hash, e.rho_bits, h), (Some(a), Some(r), Some((b, s))) if a == *b && r == *s))
        .collect();
    if host_equal.iter().any(|&b| !b) {
        failures.push("trajectories differ between host and target".into());
    }
    let mut strategies = Vec::new();
    for st in &opts.strategies {
        let name = StrategyName(*st).to_string();
        let mut groups: Vec<u16> = parsed
            .episodes
            .iter()
            .filter(|e| e.strategy == name)
            .map(|e| e.samples)
            .filter(|&m| !matches!(st, Strategy::TfStar(_)) || opts.samples.is_none_or(|s| s == m))
            .collect();
        groups.sort_unstable();
        groups.dedup();
        if groups.is_empty() {
            return Err(LatencyError::Usage(format!(
                "firmware {} runs no {name} episode{} (it runs: {})",
                v.name,
                opts.samples
                    .map(|m| format!(" with M = {m}"))
                    .unwrap_or_default(),
                parsed
                    .episodes
                    .iter()
                    .map(|e| format!("{} M={}", e.strategy, e.samples))
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        for m in groups {
            let eps = parsed
                .episodes
                .iter()
                .filter(|e| e.strategy == name && e.samples == m);
            let mut instr: Vec<f64> = eps
                .clone()
                .flat_map(|e| e.step.iter().map(|s| s.1 as f64))
                .collect();
            let max_adapt = eps
                .flat_map(|e| e.step.iter().map(|s| s.2))
                .max()
                .unwrap_or(0);
            if let Some(p) = Percentiles::of(&mut instr) {
                strategies.push(TargetLatency {
                    strategy: name.clone(),
                    samples: if matches!(st, Strategy::TfStar(_)) {
                        m
                    } else {
                        0
                    },
                    instructions: p,
                    worst_ms: p.max * opts.cpi / (opts.mhz * 1e3),
                    max_adapt,
                });
            }
        }
    }
    let deadline_ms = opts.deadline_s.unwrap_or(f64::from(dt)) * 1e3;
    for r in &strategies {
        if r.worst_ms > deadline_ms {
            failures.push(format!(
                "{} (M {}) worst step {:.3} ms exceeds the deadline {:.1} ms",
                r.strategy, r.samples, r.worst_ms, deadline_ms
            ));
        }
    }
    if footprint.flash_bytes > opts.flash_budget {
        failures.push(format!(
            "flash {} B exceeds the budget {} B",
            footprint.flash_bytes, opts.flash_budget
        ));
    }
    if footprint.ram_total() > opts.ram_budget {
        failures.push(format!(
            "RAM {} B (static + stack) exceeds the budget {} B",
            footprint.ram_total(),
            opts.ram_budget
        ));
    }
    let mut snapshot_diff = Vec::new();
    if let Some(p) = &opts.snapshot {
        let text = std::fs::read_to_string(p)
            .map_err(|e| LatencyError::Io(format!("reading {}", p.display()), e))?;
        let (sv, snap) = Footprint::parse(&text)
            .map_err(|e| LatencyError::Usage(format!("{}: {e}", p.display())))?;
        if sv != v.name {
            return Err(LatencyError::Usage(format!(
                "{} is the snapshot of {sv}, not {}",
                p.display(),
                v.name
            )));
        }
        let (lines, regressed) = footprint.compare(&snap, opts.tolerance);
        snapshot_diff = lines;
        if regressed {
            failures.push(format!(
                "footprint grew more than {:.1}% over {}",
                opts.tolerance * 100.0,
                p.display()
            ));
        }
    }
    if let Some(p) = &opts.write_snapshot {
        std::fs::write(p, footprint.to_snapshot(v.name))
            .map_err(|e| LatencyError::Io(format!("writing {}", p.display()), e))?;
    }
    Ok(QemuReport {
        mode: "qemu",
        weights: opts.weights.display().to_string(),
        variant: v.name.to_owned(),
        features: opts.features.clone(),
        mhz: opts.mhz,
        cpi: opts.cpi,
        deadline_ms,
        strategies,
        decode_instr: parsed.decode_instr,
        footprint,
        budget: (opts.flash_budget, opts.ram_budget),
        host_equal,
        snapshot_diff,
        pass: failures.is_empty(),
        failures,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_firmware_output() {
        let text = "fw variant=h32 nh=32 ne=16 blob_bytes=1 episodes=1\n\
                    fpu cpacr=0x00f00000 fpscr=0x00000000 ok\n\
                    decode instr=400 ok\n\
                    episode 0 strategy=tfstar3 m=4 steps=2 x_cov_milli=8000\n\
                    step t=0 instr=1000 adapt=3\n\
                    step t=1 instr=800 adapt=2\n\
                    result 0 hash=0x00000000000000ff rho=0xc0900000 rho_milli=-4500 \
                    max_adapt=3 expected_hash=0x00000000000000ff ok\n\
                    stack peak=9000 boot=1 loop=9000 size=2\n\
                    summary episodes=1 failed=0 ok\n";
        let r = parse_output(text);
        assert_eq!(r.variant, "h32");
        assert!(r.fpu_ok && r.summary_ok);
        assert_eq!(r.decode_instr, Some(400));
        assert_eq!(r.stack_peak, Some(9000));
        let e = &r.episodes[0];
        assert_eq!((e.strategy.as_str(), e.samples, e.steps), ("tfstar3", 4, 2));
        assert_eq!(e.step, vec![(0, 1000, 3), (1, 800, 2)]);
        assert_eq!(
            (e.hash, e.rho_bits, e.fw_ok),
            (Some(255), Some(0xc090_0000), true)
        );
        let bad = parse_output("fw variant=h32\nsummary episodes=1 failed=1 FAILED\n");
        assert!(!bad.summary_ok);
    }
}
