//! QEMU latency: build and run the firmware (`cargo run --release` in `firmware/`, for one of
//! its boards) with the blob, read its output lines (`tfstl_episodes::line`) with their cycle
//! or instruction counts, check its trajectories against the host bit for bit, and read its
//! footprint from the ELF.

use super::footprint::{Footprint, Snapshot};
use super::host::read_blob;
use super::{LatencyError, Percentiles, Sections, sections};
use crate::registry::{lstm_pack, packed};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use tfstl::controller::Strategy;
use tfstl::encoder::{MlpEncoder, MlpEncoderTape};
use tfstl::weights::{AlignedBlob, decode, encoder_kind};
use tfstl_episodes::fixed::{self, CAP, FwState, NP, NS, NT};
use tfstl_episodes::line::{CounterKind, EpisodeOutcome, Run};
use tfstl_episodes::{Episode, NoProbe, StrategyName, run_episode};

/// A firmware board and the QEMU machine that runs it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FwBoard {
    /// QEMU `mps2-an386`, Cortex-M4F (the firmware's default build).
    Mps2An386,
    /// The STM32F405/407 build, run under QEMU `netduinoplus2` (feature `netduinoplus2`).
    Stm32f4,
    /// QEMU `mps2-an500`, Cortex-M7 (feature `mps2-an500`, built for the M7).
    Mps2An500,
}

impl FwBoard {
    /// Every board, in `--board`'s order.
    pub const ALL: [FwBoard; 3] = [FwBoard::Mps2An386, FwBoard::Stm32f4, FwBoard::Mps2An500];

    /// The name `--board` takes, the firmware's `board name=` and the snapshot's `board`.
    pub fn name(self) -> &'static str {
        match self {
            FwBoard::Mps2An386 => "mps2-an386",
            FwBoard::Stm32f4 => "stm32f4",
            FwBoard::Mps2An500 => "mps2-an500",
        }
    }

    /// The QEMU machine.
    pub fn machine(self) -> &'static str {
        match self {
            FwBoard::Mps2An386 => "mps2-an386",
            FwBoard::Stm32f4 => "netduinoplus2",
            FwBoard::Mps2An500 => "mps2-an500",
        }
    }

    /// The firmware feature that selects it (none: the default board).
    fn feature(self) -> Option<&'static str> {
        match self {
            FwBoard::Mps2An386 => None,
            FwBoard::Stm32f4 => Some("netduinoplus2"),
            FwBoard::Mps2An500 => Some("mps2-an500"),
        }
    }

    /// Its cargo configuration in the firmware workspace (QEMU runner, code generation); the
    /// default board's is the workspace's own `.cargo/config.toml`.
    fn config(self) -> Option<&'static str> {
        match self {
            FwBoard::Mps2An386 => None,
            FwBoard::Stm32f4 => Some("boards/netduinoplus2/config.toml"),
            FwBoard::Mps2An500 => Some("boards/mps2-an500/config.toml"),
        }
    }

    /// Parses a `--board` value.
    pub fn parse(s: &str) -> Result<FwBoard, LatencyError> {
        FwBoard::ALL
            .into_iter()
            .find(|b| b.name() == s)
            .ok_or_else(|| {
                LatencyError::Usage(format!(
                    "--board: unknown board `{s}` (expected {})",
                    FwBoard::ALL.map(FwBoard::name).join(", ")
                ))
            })
    }
}

/// What to run.
#[derive(Clone, Debug)]
pub struct QemuOptions {
    /// The blob (NH 32 or 128, MLP encoder over `[x_cov]`).
    pub weights: PathBuf,
    /// The firmware workspace.
    pub firmware: PathBuf,
    /// The board to build for and the QEMU machine to run it on.
    pub board: FwBoard,
    /// Cargo features of the firmware build (e.g. `h128-full-gates`).
    pub features: Vec<String>,
    /// Strategies whose steps count (episodes of other strategies are still checked).
    pub strategies: Vec<Strategy>,
    /// Only TF* episodes with this `M` count (default: all).
    pub samples: Option<u16>,
    /// Core clock in MHz for converting instructions to time (cycles are converted at the
    /// clock the firmware reports).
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

/// Latency of one strategy on the target.
#[derive(Clone, Debug, Serialize)]
pub struct TargetLatency {
    /// `tf`, `tfstar3`, …
    pub strategy: String,
    /// `M`.
    pub samples: u16,
    /// Instructions per step (a run that counts instructions).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub instructions: Option<Percentiles>,
    /// Core cycles per step (a run that counts cycles).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cycles: Option<Percentiles>,
    /// Worst-case step time, ms: cycles at the clock reached, instructions at `mhz` and `cpi`.
    pub worst_ms: f64,
    /// Most adaptation steps at one step.
    pub max_adapt: u8,
}

impl TargetLatency {
    fn counts(&self) -> &Percentiles {
        self.cycles
            .as_ref()
            .or(self.instructions.as_ref())
            .unwrap_or(&Percentiles {
                n: 0,
                p50: 0.0,
                p99: 0.0,
                p999: 0.0,
                max: 0.0,
            })
    }
}

/// The board as the firmware described it.
#[derive(Clone, Debug, Serialize)]
pub struct BoardReport {
    /// `mps2-an386`, `stm32f4`, `mps2-an500`.
    pub name: String,
    /// The QEMU machine it ran on.
    pub machine: &'static str,
    /// SCB CPUID.
    pub cpuid: u32,
    /// Core clock reached, Hz (what the part's registers say).
    pub sysclk_hz: u32,
    /// How it was reached.
    pub clock: String,
    /// Flash wait states, where the part has them.
    pub flash_ws: Option<u8>,
    /// `cycles` or `instructions`.
    pub counter: &'static str,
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
    /// The board.
    pub board: BoardReport,
    /// Cargo features of the firmware build.
    pub features: Vec<String>,
    /// Clock for converting instructions to time, MHz.
    pub mhz: f64,
    /// Cycles per instruction assumed.
    pub cpi: f64,
    /// Deadline, ms.
    pub deadline_ms: f64,
    /// Per strategy (and `M`).
    pub strategies: Vec<TargetLatency>,
    /// Instructions to decode the blob at boot (a run that counts instructions).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub decode_instr: Option<u64>,
    /// Cycles to decode the blob at boot (a run that counts cycles).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub decode_cycles: Option<u64>,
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
        let b = &self.board;
        let ws = b
            .flash_ws
            .map(|w| format!(", {w} flash wait states"))
            .unwrap_or_default();
        let _ = writeln!(
            s,
            "verify-latency qemu: firmware {}{features} with {}, board {} under QEMU {} (CPUID \
             {:#010x}; clock {:.1} MHz reached ({}){ws})",
            self.variant,
            self.weights,
            b.name,
            b.machine,
            b.cpuid,
            f64::from(b.sysclk_hz) / 1e6,
            b.clock
        );
        let unit = if b.counter == "cycles" {
            let _ = writeln!(
                s,
                "counts: core cycles (DWT CYCCNT); times at the {:.1} MHz reached",
                f64::from(b.sysclk_hz) / 1e6
            );
            "cycles"
        } else {
            // The M7 issues up to two instructions a cycle; the M4 one at most.
            let bound = if (b.cpuid >> 4) & 0xFFF == 0xC27 {
                "the Cortex-M7 issues up to two instructions a cycle: CPI 1 is no lower bound"
            } else {
                "on a single-issue core such as the M4, CPI 1 is a lower bound"
            };
            let _ = writeln!(
                s,
                "counts: instructions (QEMU -icount, SysTick; QEMU counts instructions, not \
                 cycles); times at {} MHz x {} cycles/instruction ({bound})",
                self.mhz, self.cpi
            );
            "instr"
        };
        let _ = writeln!(
            s,
            "{:<10} {:>3} {:>6} {:>12} {:>12} {:>12} {:>10} {:>9}",
            "strategy",
            "M",
            "steps",
            format!("p50 {unit}"),
            format!("p99 {unit}"),
            format!("max {unit}"),
            "max ms",
            "max adapt"
        );
        for r in &self.strategies {
            let c = r.counts();
            let _ = writeln!(
                s,
                "{:<10} {:>3} {:>6} {:>12.0} {:>12.0} {:>12.0} {:>10.3} {:>9}",
                r.strategy, r.samples, c.n, c.p50, c.p99, c.max, r.worst_ms, r.max_adapt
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
    let mut features = opts.features.clone();
    if let Some(f) = opts.board.feature() {
        features.push(format!("tfstl-firmware/{f}"));
    }
    let mut cargo = Command::new("cargo");
    cargo.args(["run", "--release", "--quiet", "--bin", &bin]);
    if !features.is_empty() {
        cargo.args(["--features", &features.join(",")]);
    }
    if let Some(c) = opts.board.config() {
        cargo.arg("--config").arg(fw.join(c));
    }
    let out = cargo
        .current_dir(&fw)
        .env(format!("TFSTL_FW_BLOB_{}", v.name.to_uppercase()), &weights)
        .output()
        .map_err(|e| LatencyError::Io("running cargo in the firmware directory".into(), e))?;
    let text = String::from_utf8_lossy(&out.stdout);
    let parsed = Run::parse(&text).map_err(|e| LatencyError::Firmware(e.to_string()))?;
    if parsed.firmware.is_none() {
        let err = String::from_utf8_lossy(&out.stderr);
        // Cargo's own `error:` line if there is one, else the last line said.
        let last = err
            .lines()
            .find(|l| l.starts_with("error"))
            .or_else(|| err.lines().rev().find(|l| !l.trim().is_empty()))
            .unwrap_or("");
        return Err(LatencyError::Firmware(format!(
            "`cargo run --release --bin {bin}` in {} (board {}) produced no firmware output \
             ({}): {last}",
            fw.display(),
            opts.board.name(),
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
    evaluate(
        opts,
        &v,
        &host,
        dt,
        &parsed,
        (out.status.success(), &out.status.to_string()),
        secs,
    )
}

/// Checks a run's parsed output (and how the process exited: success, status text) against
/// the host's results (`host`, the blob's Δt `dt`), the deadline, the budgets and the
/// snapshot; `secs` are the ELF's sections.
fn evaluate(
    opts: &QemuOptions,
    v: &VariantInfo,
    host: &[Option<(u64, u32)>],
    dt: f32,
    parsed: &Run,
    (exit_ok, status): (bool, &str),
    secs: Sections,
) -> Result<QemuReport, LatencyError> {
    let Some(fw_line) = &parsed.firmware else {
        return Err(LatencyError::Firmware("no `fw` line in its output".into()));
    };
    let mut failures = Vec::new();
    if fw_line.variant != v.name {
        failures.push(format!(
            "the firmware says variant {}, not {}",
            fw_line.variant, v.name
        ));
    }
    let board = match &parsed.board {
        Some(b) => BoardReport {
            name: b.name.clone(),
            machine: opts.board.machine(),
            cpuid: b.cpuid,
            sysclk_hz: b.sysclk_hz,
            clock: b.clock.clone(),
            flash_ws: b.flash_ws,
            counter: match b.counter {
                CounterKind::Cycles => "cycles",
                CounterKind::Instructions => "instructions",
            },
        },
        None => {
            return Err(LatencyError::Firmware(
                "no `board` line in its output".into(),
            ));
        }
    };
    let kind = parsed
        .board
        .as_ref()
        .map_or(CounterKind::Instructions, |b| b.counter);
    if board.name != opts.board.name() {
        failures.push(format!(
            "the firmware says board {}, not {}",
            board.name,
            opts.board.name()
        ));
    }
    let stack = parsed.stack;
    let footprint = Footprint {
        flash_bytes: secs.flash(),
        ram_static_bytes: secs.ram(),
        stack_peak_bytes: stack.map_or(0, |s| u64::from(s.peak)),
    };
    if !exit_ok || !parsed.summary.is_some_and(|s| s.ok) {
        failures.push(format!("the firmware reported failure ({status})"));
    }
    if let Some(p) = &parsed.panic {
        failures.push(format!("the firmware panicked: {p}"));
    }
    for e in &parsed.errors {
        failures.push(format!("the firmware reported: {e}"));
    }
    if !parsed.fpu.is_some_and(|f| f.ok) {
        failures.push("FPU not in IEEE mode (CPACR / FPSCR.FZ / DN / RMode)".into());
    }
    match stack {
        None => failures.push("no `stack` line".into()),
        // Painting cannot see past the region's bottom: a peak at the size may be an overflow.
        Some(s) if s.peak >= s.size => failures.push(format!(
            "stack peak {} B reaches the stack's {} B region (overflow?)",
            s.peak, s.size
        )),
        Some(_) => {}
    }
    if parsed.episodes.len() != v.episodes.len() {
        failures.push(format!(
            "{} of {} episodes reported",
            parsed.episodes.len(),
            v.episodes.len()
        ));
    }
    for (i, (e, want)) in parsed.episodes.iter().zip(v.episodes).enumerate() {
        let same = e.start.strategy == want.strategy
            && e.start.samples == want.samples
            && e.start.steps == want.steps;
        if !same {
            failures.push(format!(
                "episode {i} is {} M={} steps={}, the host's list says {} M={} steps={}",
                StrategyName(e.start.strategy),
                e.start.samples,
                e.start.steps,
                StrategyName(want.strategy),
                want.samples,
                want.steps
            ));
        }
        if e.steps.iter().any(|s| s.count.kind != kind) {
            failures.push(format!(
                "episode {i} has step counts of another kind than the board's {}",
                board.counter
            ));
        }
    }
    let host_equal: Vec<bool> = parsed
        .episodes
        .iter()
        .zip(host)
        .map(|(e, h)| match (&e.end, h) {
            (Some(EpisodeOutcome::Ran(r)), Some((hash, rho))) => {
                r.hash == *hash && r.rho_bits == *rho
            }
            _ => false,
        })
        .collect();
    if host_equal.iter().any(|&b| !b) {
        failures.push("trajectories differ between host and target".into());
    }
    // Cycles are time at the clock reached; instructions need a clock and a CPI.
    let ms_per_count = match kind {
        CounterKind::Cycles => 1e3 / f64::from(board.sysclk_hz.max(1)),
        CounterKind::Instructions => opts.cpi / (opts.mhz * 1e3),
    };
    let mut strategies = Vec::new();
    for st in &opts.strategies {
        let mut groups: Vec<u16> = parsed
            .episodes
            .iter()
            .filter(|e| e.start.strategy == *st)
            .map(|e| e.start.samples)
            .filter(|&m| !matches!(st, Strategy::TfStar(_)) || opts.samples.is_none_or(|s| s == m))
            .collect();
        groups.sort_unstable();
        groups.dedup();
        let name = StrategyName(*st).to_string();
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
                    .map(|e| format!("{} M={}", StrategyName(e.start.strategy), e.start.samples))
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        for m in groups {
            let eps = parsed
                .episodes
                .iter()
                .filter(|e| e.start.strategy == *st && e.start.samples == m);
            let mut counts: Vec<f64> = eps
                .clone()
                .flat_map(|e| e.steps.iter().map(|s| s.count.n as f64))
                .collect();
            let max_adapt = eps
                .flat_map(|e| e.steps.iter().map(|s| s.adapt))
                .max()
                .unwrap_or(0);
            if let Some(p) = Percentiles::of(&mut counts) {
                strategies.push(TargetLatency {
                    strategy: name.clone(),
                    samples: if matches!(st, Strategy::TfStar(_)) {
                        m
                    } else {
                        0
                    },
                    instructions: (kind == CounterKind::Instructions).then_some(p),
                    cycles: (kind == CounterKind::Cycles).then_some(p),
                    worst_ms: p.max * ms_per_count,
                    max_adapt,
                });
            }
        }
    }
    let decode = parsed.decode.as_ref().map(|d| d.count);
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
        let snap = Snapshot::parse(&text)
            .map_err(|e| LatencyError::Usage(format!("{}: {e}", p.display())))?;
        if snap.variant != v.name || snap.board != opts.board.name() {
            return Err(LatencyError::Usage(format!(
                "{} is the snapshot of {} on {}, not {} on {}",
                p.display(),
                snap.variant,
                snap.board,
                v.name,
                opts.board.name()
            )));
        }
        let (lines, regressed) = footprint.compare(&snap.footprint, opts.tolerance);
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
        let snap = Snapshot {
            variant: v.name.to_owned(),
            board: opts.board.name().to_owned(),
            footprint,
        };
        std::fs::write(p, snap.to_text())
            .map_err(|e| LatencyError::Io(format!("writing {}", p.display()), e))?;
    }
    Ok(QemuReport {
        mode: "qemu",
        weights: opts.weights.display().to_string(),
        variant: v.name.to_owned(),
        board,
        features: opts.features.clone(),
        mhz: opts.mhz,
        cpi: opts.cpi,
        deadline_ms,
        strategies,
        decode_instr: decode
            .filter(|c| c.kind == CounterKind::Instructions)
            .map(|c| c.n),
        decode_cycles: decode
            .filter(|c| c.kind == CounterKind::Cycles)
            .map(|c| c.n),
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
    fn boards() {
        for b in FwBoard::ALL {
            assert_eq!(FwBoard::parse(b.name()).unwrap(), b);
        }
        assert_eq!(FwBoard::Stm32f4.machine(), "netduinoplus2");
        assert!(FwBoard::Mps2An386.feature().is_none() && FwBoard::Mps2An386.config().is_none());
        let e = FwBoard::parse("stm32f7").unwrap_err().to_string();
        assert!(e.contains("mps2-an386, stm32f4, mps2-an500"), "{e}");
    }

    fn opts(board: FwBoard) -> QemuOptions {
        QemuOptions {
            weights: PathBuf::from("w.tfw"),
            firmware: PathBuf::from("firmware"),
            board,
            features: Vec::new(),
            strategies: vec![Strategy::Tf, Strategy::TfStar(3)],
            samples: None,
            mhz: 168.0,
            cpi: 1.0,
            deadline_s: None,
            flash_budget: 1 << 20,
            ram_budget: 192 << 10,
            snapshot: None,
            write_snapshot: None,
            tolerance: 0.02,
        }
    }

    const EPISODES: &[Episode] = &[
        Episode {
            x_cov: 2.5,
            x0: [0.0; 4],
            strategy: Strategy::Tf,
            samples: 1,
            seed: 1,
            plant_seed: 2,
            steps: 2,
        },
        Episode {
            x_cov: 4.0,
            x0: [0.0; 4],
            strategy: Strategy::TfStar(3),
            samples: 4,
            seed: 3,
            plant_seed: 4,
            steps: 1,
        },
    ];

    /// The output of a two-episode run, with the board line and counts given.
    fn output(board: &str, counts: [&str; 3], stack: &str) -> String {
        format!(
            "fw variant=h32 nh=32 ne=16 blob_bytes=100 episodes=2\n\
             {board}\n\
             fpu cpacr=0x00f00000 fpscr=0x00000000 ok\n\
             decode {} ok\n\
             episode 0 strategy=tf m=1 steps=2 x_cov_milli=2500\n\
             step t=0 {} adapt=0\n\
             step t=1 {} adapt=0\n\
             result 0 hash=0x0000000000000011 rho=0x3f800000 rho_milli=1000 max_adapt=0 \
             expected_hash=0x0000000000000011 ok\n\
             episode 1 strategy=tfstar3 m=4 steps=1 x_cov_milli=4000\n\
             step t=0 {} adapt=3\n\
             result 1 hash=0x0000000000000022 rho=0xbf800000 rho_milli=-1000 max_adapt=3 \
             expected_hash=0x0000000000000022 ok\n\
             {stack}\n\
             summary episodes=2 failed=0 ok\n",
            counts[0], counts[0], counts[1], counts[2]
        )
    }

    const HOST: [Option<(u64, u32)>; 2] = [Some((0x11, 0x3f80_0000)), Some((0x22, 0xbf80_0000))];

    fn secs() -> Sections {
        Sections {
            flash_ro: 1000,
            data: 0,
            bss: 500,
        }
    }

    fn eval(o: &QemuOptions, text: &str) -> QemuReport {
        let v = VariantInfo {
            name: "h32",
            ne: 16,
            episodes: EPISODES,
        };
        let run = Run::parse(text).unwrap();
        evaluate(o, &v, &HOST, 0.5, &run, (true, "exit status: 0"), secs()).unwrap()
    }

    /// A real part's run counts cycles: reported as cycles, timed at the clock it reached
    /// (not at `--mhz`, not with `--cpi`).
    #[test]
    fn cycles_are_cycles() {
        let mut o = opts(FwBoard::Stm32f4);
        o.cpi = 3.0;
        let text = output(
            "board name=stm32f4 cpuid=0x410fc241 sysclk_hz=168000000 clock=pll-hse flash_ws=5 \
             counter=cycles",
            ["cycles=1680", "cycles=3360", "cycles=84000000"],
            "stack peak=100 boot=100 loop=90 size=65536",
        );
        let r = eval(&o, &text);
        assert!(r.pass, "{:?}", r.failures);
        assert_eq!(r.board.counter, "cycles");
        assert_eq!((r.decode_cycles, r.decode_instr), (Some(1680), None));
        let tf = &r.strategies[0];
        assert!(tf.instructions.is_none());
        assert_eq!(tf.cycles.unwrap().max, 3360.0);
        assert!((tf.worst_ms - 0.02).abs() < 1e-12);
        let s3 = &r.strategies[1];
        assert_eq!((s3.samples, s3.max_adapt), (4, 3));
        assert!((s3.worst_ms - 500.0).abs() < 1e-9);
        assert!(r.render().contains("max cycles"));
        assert!(serde_json::to_string(&r).unwrap().contains("\"cycles\":{"));
    }

    /// QEMU's counts are instructions: timed at `--mhz` × `--cpi`.
    #[test]
    fn instructions_are_instructions() {
        let mut o = opts(FwBoard::Mps2An386);
        o.cpi = 2.0;
        let text = output(
            "board name=mps2-an386 cpuid=0x410fc240 sysclk_hz=25000000 clock=fixed \
             counter=instr",
            ["instr=400", "instr=840", "instr=42000000"],
            "stack peak=100 boot=100 loop=90 size=2000",
        );
        let r = eval(&o, &text);
        assert!(r.pass, "{:?}", r.failures);
        assert_eq!(r.decode_instr, Some(400));
        let s3 = &r.strategies[1];
        assert!(s3.cycles.is_none());
        assert_eq!(s3.instructions.unwrap().max, 42e6);
        assert!((s3.worst_ms - 500.0).abs() < 1e-9);
        assert!(r.render().contains("max instr"));
        assert!(r.render().contains("CPI 1 is a lower bound"));
    }

    /// On the dual-issue M7, instructions at CPI 1 are not said to bound the time.
    #[test]
    fn m7_instructions_bound_nothing() {
        let text = output(
            "board name=mps2-an500 cpuid=0x411fc270 sysclk_hz=25000000 clock=fixed \
             counter=instr",
            ["instr=400", "instr=840", "instr=42000"],
            "stack peak=100 boot=100 loop=90 size=2000",
        );
        let r = eval(&opts(FwBoard::Mps2An500), &text);
        assert!(r.pass, "{:?}", r.failures);
        let out = r.render();
        assert!(out.contains("CPI 1 is no lower bound"), "{out}");
        assert!(!out.contains("CPI 1 is a lower bound"), "{out}");
    }

    /// What must fail: another board than asked for, counts of two kinds, a stack that
    /// reached its region's end, a deadline missed, a trajectory unlike the host's.
    #[test]
    fn failures() {
        let nd = "board name=stm32f4 cpuid=0x410fc240 sysclk_hz=16000000 clock=hsi flash_ws=0 \
                  counter=instr";
        let fine = "stack peak=100 boot=100 loop=90 size=65536";
        let counts = ["instr=1", "instr=2", "instr=3"];
        let cases = [
            (
                FwBoard::Mps2An386,
                output(nd, counts, fine),
                "board stm32f4, not mps2-an386",
            ),
            (
                FwBoard::Stm32f4,
                output(nd, ["instr=1", "cycles=2", "instr=3"], fine),
                "another kind",
            ),
            (
                FwBoard::Stm32f4,
                output(nd, counts, "stack peak=65536 boot=65536 loop=90 size=65536"),
                "overflow",
            ),
            (
                FwBoard::Stm32f4,
                output(nd, ["instr=1", "instr=2", "instr=84000001"], fine),
                "exceeds the deadline",
            ),
            (
                FwBoard::Stm32f4,
                output(nd, counts, fine)
                    .replace("0x0000000000000022 rho", "0x0000000000000023 rho"),
                "differ between host and target",
            ),
        ];
        for (b, text, want) in cases {
            let r = eval(&opts(b), &text);
            assert!(!r.pass, "{want}");
            assert!(
                r.failures.iter().any(|f| f.contains(want)),
                "{want}: {:?}",
                r.failures
            );
        }
    }
}
