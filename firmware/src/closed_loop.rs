//! The closed-loop binaries: decode the embedded blob, run the fixed episodes of
//! [`tfstl_episodes::fixed`] with the plant simulated on-device, print per step the
//! instructions of `Controller::step` and per episode the robustness and the trajectory hash,
//! compare them with the host's (computed by the build script), report peak stack use, and
//! exit with status 0 only when everything matched.
//!
//! Output lines (parsed by `tfstl verify-latency --qemu`):
//!
//! ```text
//! fw variant=h32 nh=32 ne=16 blob_bytes=44312 episodes=7
//! fpu cpacr=0x00f00000 fpscr=0x00000000 ok
//! decode instr=… ok
//! transpose ok                  (NH = 128: the backward's transposed w_hh attached)
//! episode 0 strategy=tf m=1 steps=55 x_cov_milli=2500
//! step 0 t=0 instr=… adapt=0
//! result 0 hash=0x… rho=0x… rho_milli=… max_adapt=… expected_hash=0x… ok
//! stack peak=… boot=… loop=… size=…
//! summary episodes=7 failed=0 ok
//! ```

use crate::Expected;
use crate::board::{Clock, FpuState};
use cortex_m_semihosting::hprintln;
use static_cell::StaticCell;
use tfstl::controller::StepError;
use tfstl::encoder::MlpEncoder;
use tfstl::model::{NX, ResetError};
use tfstl::nn::Lstm;
use tfstl_episodes::fixed::{CAP, FwModel, FwScratch, FwState, NP, NS, NT};
use tfstl_episodes::{Episode, EpisodeError, Probe, StepInfo, StrategyName, run_episode};

/// One firmware variant: its name, blob, episodes and the host's results for them.
pub struct Variant {
    /// `h32`, `h128`.
    pub name: &'static str,
    /// The blob (16-byte aligned, in flash).
    pub blob: &'static [u8],
    /// The episodes.
    pub episodes: &'static [Episode],
    /// The host's results, one per episode.
    pub expected: &'static [Expected],
}

/// Counts the instructions of each controller step and prints them.
struct StepCounter<'c> {
    clock: &'c Clock,
    start: u64,
}

impl Probe for StepCounter<'_> {
    fn before_step(&mut self, _t: u16) {
        self.start = self.clock.ticks();
    }

    fn after_step(&mut self, info: &StepInfo) {
        let end = self.clock.ticks();
        let instr = Clock::instructions(self.start, end);
        let adapt = info.report.adapt.map_or(0, |a| a.steps);
        hprintln!("step t={} instr={} adapt={}", info.t, instr, adapt);
    }
}

/// An episode error without its float fields: `StateError`'s `Display` prints values, which
/// would link the float formatter (~19 KB of flash) for an error message.
struct EpisodeErrorLine<'e>(&'e EpisodeError);

impl core::fmt::Display for EpisodeErrorLine<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        // Every arm spelled out: delegating to a `Display` that can reach `StateError` would
        // link the float formatter even if that arm never runs.
        const BAD_STATE: &str = "bad state (not finite or out of range)";
        match self.0 {
            EpisodeError::Reset(ResetError::State(_)) => write!(f, "reset: {BAD_STATE}"),
            EpisodeError::Reset(ResetError::Environment(e)) => write!(f, "reset: {e}"),
            EpisodeError::Reset(_) => f.write_str("reset failed"),
            EpisodeError::Step { t, error } => match error {
                StepError::State(_) => write!(f, "step {t}: {BAD_STATE}"),
                StepError::Adapt(e) => write!(f, "step {t}: adaptation: {e}"),
                StepError::NonFiniteControl => write!(f, "step {t}: non-finite control"),
                _ => write!(f, "step {t}: controller not ready"),
            },
            EpisodeError::TooManySteps => f.write_str("episode longer than the buffers"),
            EpisodeError::Robustness(e) => write!(f, "robustness: {e}"),
            _ => f.write_str("episode failed"),
        }
    }
}

fn milli(v: f32) -> i64 {
    if v.is_finite() {
        (v * 1000.0) as i64
    } else {
        i64::MIN
    }
}

/// What a variant does to the decoded LSTM before the episodes: `Ok(None)` nothing, or the
/// cell with a transposed copy of its recurrent weights attached
/// (`Lstm::with_recurrent_transpose_bytes`). A generic, so a variant that attaches nothing
/// links none of that code (the check and its error message).
pub type AttachResult<const NH: usize> =
    Result<Option<Lstm<'static, NX, NH>>, tfstl::nn::TransposeError>;

/// Runs variant `v` with the model, controller state and buffers in `static`s, after
/// `attach` (see [`AttachResult`]); never returns.
pub fn run<
    const NH: usize,
    const NE: usize,
    const S: usize,
    const L: usize,
    const G: usize,
    const W: usize,
    A: FnOnce(Lstm<'static, NX, NH>) -> AttachResult<NH>,
>(
    v: &Variant,
    model: &'static StaticCell<FwModel<'static, NH, NE>>,
    st: &'static mut FwState<NH, S, L, G, W>,
    scratch: &'static mut FwScratch<NE>,
    attach: A,
) -> ! {
    crate::stack::paint();
    let mut ok = true;
    let Some(p) = cortex_m::Peripherals::take() else {
        hprintln!("error peripherals taken");
        crate::board::exit(false)
    };
    let clock = Clock::start(p.SYST);
    hprintln!(
        "fw variant={} nh={} ne={} blob_bytes={} episodes={}",
        v.name,
        NH,
        NE,
        v.blob.len(),
        v.episodes.len()
    );
    let fpu = FpuState::read(&p.SCB);
    let fpu_ok = fpu.ieee();
    ok &= fpu_ok;
    hprintln!(
        "fpu cpacr={:#010x} fpscr={:#010x} {}",
        fpu.cpacr,
        fpu.fpscr,
        if fpu_ok { "ok" } else { "FAILED" }
    );
    let model = decode_into(v.blob, attach, model, &clock);
    // Stack of start-up and decoding, then paint again for the control loop alone.
    let boot_stack = crate::stack::peak();
    crate::stack::paint();
    if v.expected.len() != v.episodes.len() {
        hprintln!("error expected results for {} episodes", v.expected.len());
        ok = false;
    }
    let mut failed = 0usize;
    for (i, ep) in v.episodes.iter().enumerate() {
        hprintln!(
            "episode {} strategy={} m={} steps={} x_cov_milli={}",
            i,
            StrategyName(ep.strategy),
            ep.samples,
            ep.steps,
            milli(ep.x_cov)
        );
        let mut probe = StepCounter {
            clock: &clock,
            start: 0,
        };
        match episode(model, ep, scratch, st, &mut probe) {
            Ok(r) => {
                let want = v.expected.get(i);
                let same = want.is_some_and(|w| {
                    w.hash == r.hash && w.rho_bits == r.rho.to_bits() && w.max_adapt == r.max_adapt
                });
                hprintln!(
                    "result {} hash={:#018x} rho={:#010x} rho_milli={} max_adapt={} expected_hash={:#018x} {}",
                    i,
                    r.hash,
                    r.rho.to_bits(),
                    milli(r.rho),
                    r.max_adapt,
                    want.map_or(0, |w| w.hash),
                    if same { "ok" } else { "MISMATCH" }
                );
                if !same {
                    failed += 1;
                }
            }
            Err(e) => {
                hprintln!("result {} FAILED {}", i, EpisodeErrorLine(&e));
                failed += 1;
            }
        }
    }
    ok &= failed == 0;
    let loop_stack = crate::stack::peak();
    hprintln!(
        "stack peak={} boot={} loop={} size={}",
        boot_stack.max(loop_stack),
        boot_stack,
        loop_stack,
        crate::stack::size()
    );
    hprintln!(
        "summary episodes={} failed={} {}",
        v.episodes.len(),
        failed,
        if ok { "ok" } else { "FAILED" }
    );
    crate::board::exit(ok)
}

/// Decodes the blob straight into the model's `static` (its own frame, not the loop's), then
/// applies `attach`.
#[inline(never)]
fn decode_into<
    const NH: usize,
    const NE: usize,
    A: FnOnce(Lstm<'static, NX, NH>) -> AttachResult<NH>,
>(
    blob: &'static [u8],
    attach: A,
    model: &'static StaticCell<FwModel<'static, NH, NE>>,
    clock: &Clock,
) -> &'static FwModel<'static, NH, NE> {
    let t0 = clock.ticks();
    let decoded = tfstl::weights::decode::<MlpEncoder<'static, NP, NE>, NH, NE, CAP, NS, NT>(blob);
    let instr = Clock::instructions(t0, clock.ticks());
    let mut m = match decoded {
        Ok(d) => {
            hprintln!("decode instr={} ok", instr);
            d.model
        }
        Err(e) => {
            hprintln!("decode FAILED {}", e);
            crate::board::exit(false)
        }
    };
    match attach(m.policy.lstm) {
        Ok(None) => {}
        Ok(Some(l)) => {
            hprintln!("transpose ok");
            m.policy.lstm = l;
        }
        Err(e) => {
            hprintln!("transpose FAILED {}", e);
            crate::board::exit(false)
        }
    }
    model.init(m)
}

/// One episode (its own frame, not the decoder's).
#[inline(never)]
fn episode<
    const NH: usize,
    const NE: usize,
    const S: usize,
    const L: usize,
    const G: usize,
    const W: usize,
>(
    model: &FwModel<'static, NH, NE>,
    ep: &Episode,
    scratch: &mut FwScratch<NE>,
    st: &mut FwState<NH, S, L, G, W>,
    probe: &mut StepCounter<'_>,
) -> Result<tfstl_episodes::EpisodeResult, EpisodeError> {
    run_episode(model, ep, &[ep.x_cov], scratch, st, probe)
}
