//! The firmware's output lines: one definition of their text, written by the firmware
//! (`Display`, no_std, no allocation) and read back by the host (`parse`, feature `std`).
//!
//! Every line is a tag and `key=value` fields separated by single spaces; a verdict (`ok`,
//! `FAILED <message>`, `MISMATCH`) ends the lines that have one. A closed-loop run prints, in
//! this order (the lines below are checked by this module's tests to parse and to print back
//! unchanged):
//!
//! ```text
//! fw variant=h32 nh=32 ne=16 blob_bytes=44312 episodes=7
//! board name=stm32f4 cpuid=0x410fc241 sysclk_hz=168000000 clock=pll-hse flash_ws=5 counter=cycles
//! fpu cpacr=0x00f00000 fpscr=0x00000000 ok
//! decode cycles=1204113 ok
//! transpose ok
//! episode 0 strategy=tf m=1 steps=55 x_cov_milli=2500
//! step t=0 cycles=61234 adapt=0
//! step t=1 cycles=60877 adapt=0
//! result 0 hash=0x1c8e0b5b2f0a93d4 rho=0x3e4ccccd rho_milli=200 max_adapt=0 expected_hash=0x1c8e0b5b2f0a93d4 ok
//! episode 1 strategy=tfstar3 m=4 steps=1 x_cov_milli=8000
//! step t=0 instr=172685040 adapt=3
//! result 1 FAILED step 0: non-finite control
//! stack peak=6132 boot=6132 loop=5472 size=8060
//! summary episodes=2 failed=1 FAILED
//! ```
//!
//! - `board`: the core (`cpuid`, SCB CPUID), the clock the board reached and how (`clock`,
//!   a board's word: `fixed`, `hsi`, `pll-hse`, …), the flash wait states where the part has
//!   them, and what the step counts are: `cycles` (the DWT cycle counter of a real part) or
//!   `instr` (instructions, from SysTick under QEMU `-icount`, where the DWT does not count).
//! - `step`: one `Controller::step`, its count and adaptation steps; `decode`: decoding the
//!   blob at boot.
//! - `result`: the trajectory hash and robustness bits of an episode, and whether they equal
//!   the host's (`expected_hash`, computed by the firmware's build script).
//! - `stack`: peak stack by painting, at boot and in the control loop, and the stack's size.
//! - `error` (a message) and `PANIC` (a message; the firmware halts after it) may come anywhere.

use crate::StrategyName;
use core::fmt;
use tfstl::controller::Strategy;

#[cfg(feature = "std")]
mod parse;
#[cfg(feature = "std")]
pub use parse::{EpisodeRecord, Line, LineError, Run, RunError, parse_line};

/// `v × 1000` truncated toward zero, `i64::MIN` when `v` is not finite (the `*_milli` fields).
pub fn milli(v: f32) -> i64 {
    if v.is_finite() {
        (v * 1000.0) as i64
    } else {
        i64::MIN
    }
}

/// What the step and decode counts are.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CounterKind {
    /// Core clock cycles (DWT `CYCCNT`).
    Cycles,
    /// Retired instructions (SysTick under QEMU `-icount shift=0`).
    Instructions,
}

impl CounterKind {
    /// The field key: `cycles`, `instr`.
    pub const fn key(self) -> &'static str {
        match self {
            CounterKind::Cycles => "cycles",
            CounterKind::Instructions => "instr",
        }
    }
}

/// A count and its kind: `cycles=N` or `instr=N`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Count {
    /// Cycles or instructions.
    pub kind: CounterKind,
    /// How many.
    pub n: u64,
}

impl fmt::Display for Count {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}={}", self.kind.key(), self.n)
    }
}

/// How a checked thing ended: ` ok` or ` FAILED <message>`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome<S> {
    /// It worked.
    Ok,
    /// It failed, and why (one line, no leading or trailing blanks).
    Failed(S),
}

impl<S: fmt::Display> fmt::Display for Outcome<S> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Outcome::Ok => f.write_str(" ok"),
            Outcome::Failed(m) => write!(f, " FAILED {m}"),
        }
    }
}

fn verdict(ok: bool) -> &'static str {
    if ok { "ok" } else { "FAILED" }
}

/// `fw …`: which firmware variant runs what.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Firmware<S> {
    /// `h32`, `h128`.
    pub variant: S,
    /// Hidden size.
    pub nh: u32,
    /// Code size.
    pub ne: u32,
    /// Blob size in bytes.
    pub blob_bytes: u32,
    /// Episodes it will run.
    pub episodes: u32,
}

impl<S: fmt::Display> fmt::Display for Firmware<S> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "fw variant={} nh={} ne={} blob_bytes={} episodes={}",
            self.variant, self.nh, self.ne, self.blob_bytes, self.episodes
        )
    }
}

/// `board …`: the board, its core, the clock it reached and what the counts count.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Board<S> {
    /// `mps2-an386`, `stm32f4`, …
    pub name: S,
    /// SCB CPUID (implementer, variant, part number, revision).
    pub cpuid: u32,
    /// Core clock reached, Hz.
    pub sysclk_hz: u32,
    /// How it was reached (one word).
    pub clock: S,
    /// Flash wait states, on a part with a flash interface.
    pub flash_ws: Option<u8>,
    /// What `step` and `decode` count.
    pub counter: CounterKind,
}

impl<S: fmt::Display> fmt::Display for Board<S> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "board name={} cpuid={:#010x} sysclk_hz={} clock={}",
            self.name, self.cpuid, self.sysclk_hz, self.clock
        )?;
        if let Some(ws) = self.flash_ws {
            write!(f, " flash_ws={ws}")?;
        }
        write!(f, " counter={}", self.counter.key())
    }
}

/// `fpu …`: CPACR, FPSCR and whether they give IEEE-754 arithmetic as on the host.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Fpu {
    /// CPACR.
    pub cpacr: u32,
    /// FPSCR.
    pub fpscr: u32,
    /// CP10/CP11 on, no flush-to-zero, no default NaN, round to nearest.
    pub ok: bool,
}

impl fmt::Display for Fpu {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "fpu cpacr={:#010x} fpscr={:#010x} {}",
            self.cpacr,
            self.fpscr,
            verdict(self.ok)
        )
    }
}

/// `decode …`: decoding the blob at boot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Decode<S> {
    /// What it took.
    pub count: Count,
    /// Whether the blob decoded.
    pub outcome: Outcome<S>,
}

impl<S: fmt::Display> fmt::Display for Decode<S> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "decode {}{}", self.count, self.outcome)
    }
}

/// `transpose …`: the backward pass's transposed recurrent weights attached (NH = 128).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Transpose<S> {
    /// Whether the copy matched `w_hh`.
    pub outcome: Outcome<S>,
}

impl<S: fmt::Display> fmt::Display for Transpose<S> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "transpose{}", self.outcome)
    }
}

/// `episode …`: an episode starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EpisodeStart {
    /// Its index in the variant's list.
    pub index: u32,
    /// How controls are chosen.
    pub strategy: Strategy,
    /// Disturbance samples `M`.
    pub samples: u16,
    /// Control steps.
    pub steps: u16,
    /// The environment parameter `x_cov`, [`milli`].
    pub x_cov_milli: i64,
}

impl fmt::Display for EpisodeStart {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "episode {} strategy={} m={} steps={} x_cov_milli={}",
            self.index,
            StrategyName(self.strategy),
            self.samples,
            self.steps,
            self.x_cov_milli
        )
    }
}

/// `step …`: one controller step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Step {
    /// Time index of the consumed state.
    pub t: u16,
    /// What `Controller::step` took.
    pub count: Count,
    /// Adaptation steps it took.
    pub adapt: u8,
}

impl fmt::Display for Step {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "step t={} {} adapt={}", self.t, self.count, self.adapt)
    }
}

/// What an episode that ran gave, against the host's result.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Ran {
    /// Trajectory hash.
    pub hash: u64,
    /// Bits of the robustness (`rho_milli` is printed from them).
    pub rho_bits: u32,
    /// Most adaptation steps at one control step.
    pub max_adapt: u8,
    /// The host's trajectory hash.
    pub expected_hash: u64,
    /// Hash, robustness and adaptation steps all equal the host's.
    pub matched: bool,
}

/// How an episode ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EpisodeOutcome<S> {
    /// It ran to its last step.
    Ran(Ran),
    /// It stopped, and why.
    Failed(S),
}

/// `result …`: an episode ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EpisodeEnd<S> {
    /// Its index.
    pub index: u32,
    /// How.
    pub outcome: EpisodeOutcome<S>,
}

impl<S: fmt::Display> fmt::Display for EpisodeEnd<S> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.outcome {
            EpisodeOutcome::Ran(r) => write!(
                f,
                "result {} hash={:#018x} rho={:#010x} rho_milli={} max_adapt={} \
                 expected_hash={:#018x} {}",
                self.index,
                r.hash,
                r.rho_bits,
                milli(f32::from_bits(r.rho_bits)),
                r.max_adapt,
                r.expected_hash,
                if r.matched { "ok" } else { "MISMATCH" }
            ),
            EpisodeOutcome::Failed(m) => write!(f, "result {} FAILED {m}", self.index),
        }
    }
}

/// `stack …`: peak stack use by painting, bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Stack {
    /// The larger of the two below.
    pub peak: u32,
    /// Start-up and decoding.
    pub boot: u32,
    /// The control loop.
    pub control_loop: u32,
    /// The stack's region.
    pub size: u32,
}

impl fmt::Display for Stack {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "stack peak={} boot={} loop={} size={}",
            self.peak, self.boot, self.control_loop, self.size
        )
    }
}

/// `summary …`: the last line of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Summary {
    /// Episodes run.
    pub episodes: u32,
    /// Episodes that failed or differed from the host.
    pub failed: u32,
    /// Everything held (FPU, decode, every episode).
    pub ok: bool,
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "summary episodes={} failed={} {}",
            self.episodes,
            self.failed,
            verdict(self.ok)
        )
    }
}

/// `error <message>`: something the run could not do.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Error<S>(pub S);

impl<S: fmt::Display> fmt::Display for Error<S> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "error {}", self.0)
    }
}

/// `PANIC <message>`: the firmware panicked and halts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Panic<S>(pub S);

impl<S: fmt::Display> fmt::Display for Panic<S> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "PANIC {}", self.0)
    }
}
