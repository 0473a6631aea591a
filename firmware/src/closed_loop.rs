//! The closed-loop binaries: decode the embedded blob, run the fixed episodes of
//! [`tfstl_episodes::fixed`] with the plant simulated on-device, print per step what
//! `Controller::step` took (cycles or instructions, whatever the board counts) and per episode
//! the robustness and the trajectory hash, compare them with the host's (computed by the build
//! script), report peak stack use, and exit with status 0 only when everything matched.
//!
//! The output lines are [`tfstl_episodes::line`]'s (which `tfstl verify-latency --qemu`
//! parses): `fw`, `board`, `fpu`, `decode`, `transpose` (NH = 128), then per episode
//! `episode`, one `step` per control step and `result`, then `stack` and `summary`.

use crate::board::{Active, Board, FpuState};
use crate::{Expected, outln};
use static_cell::StaticCell;
use tfstl::controller::StepError;
use tfstl::encoder::MlpEncoder;
use tfstl::model::{NX, ResetError};
use tfstl::nn::Lstm;
use tfstl_episodes::fixed::{CAP, FwModel, FwScratch, FwState, NP, NS, NT};
use tfstl_episodes::line::{self, EpisodeOutcome, Outcome, milli};
use tfstl_episodes::{Episode, EpisodeError, Probe, StepInfo, run_episode};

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

/// Counts each controller step and prints it.
struct StepCounter<'b> {
    board: &'b Active,
    start: u64,
}

impl Probe for StepCounter<'_> {
    fn before_step(&mut self, _t: u16) {
        self.start = self.board.now();
    }

    fn after_step(&mut self, info: &StepInfo) {
        let end = self.board.now();
        outln!(
            "{}",
            line::Step {
                t: info.t,
                count: self.board.count(self.start, end),
                adapt: info.report.adapt.map_or(0, |a| a.steps),
            }
        );
    }
}

/// An episode error without its float fields: `StateError`'s `Display` prints values, which
/// would link the float formatter for an error message.
struct EpisodeErrorLine(EpisodeError);

impl core::fmt::Display for EpisodeErrorLine {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        // Every arm spelled out: delegating to a `Display` that can reach `StateError` would
        // link the float formatter even if that arm never runs.
        const BAD_STATE: &str = "bad state (not finite or out of range)";
        match &self.0 {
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
        crate::board::exit(false)
    };
    let fpu = FpuState::read(&p.SCB);
    let board = Active::start(p);
    outln!(
        "{}",
        line::Firmware {
            variant: v.name,
            nh: NH as u32,
            ne: NE as u32,
            blob_bytes: v.blob.len() as u32,
            episodes: v.episodes.len() as u32,
        }
    );
    outln!("{}", board.describe());
    ok &= fpu.ieee();
    outln!("{}", fpu.line());
    let model = decode_into(v.blob, attach, model, &board);
    // Stack of start-up and decoding, then paint again for the control loop alone.
    let boot_stack = crate::stack::peak();
    crate::stack::paint();
    if v.expected.len() != v.episodes.len() {
        outln!(
            "{}",
            line::Error(ExpectedCount(v.expected.len(), v.episodes.len()))
        );
        ok = false;
    }
    let mut failed = 0u32;
    for (i, ep) in v.episodes.iter().enumerate() {
        outln!(
            "{}",
            line::EpisodeStart {
                index: i as u32,
                strategy: ep.strategy,
                samples: ep.samples,
                steps: ep.steps,
                x_cov_milli: milli(ep.x_cov),
            }
        );
        let mut probe = StepCounter {
            board: &board,
            start: 0,
        };
        let outcome = match episode(model, ep, scratch, st, &mut probe) {
            Ok(r) => {
                let want = v.expected.get(i);
                let matched = want.is_some_and(|w| {
                    w.hash == r.hash && w.rho_bits == r.rho.to_bits() && w.max_adapt == r.max_adapt
                });
                EpisodeOutcome::Ran(line::Ran {
                    hash: r.hash,
                    rho_bits: r.rho.to_bits(),
                    max_adapt: r.max_adapt,
                    expected_hash: want.map_or(0, |w| w.hash),
                    matched,
                })
            }
            Err(e) => EpisodeOutcome::Failed(EpisodeErrorLine(e)),
        };
        if !matches!(
            outcome,
            EpisodeOutcome::Ran(line::Ran { matched: true, .. })
        ) {
            failed += 1;
        }
        outln!(
            "{}",
            line::EpisodeEnd {
                index: i as u32,
                outcome,
            }
        );
    }
    ok &= failed == 0;
    let loop_stack = crate::stack::peak();
    outln!(
        "{}",
        line::Stack {
            peak: boot_stack.max(loop_stack) as u32,
            boot: boot_stack as u32,
            control_loop: loop_stack as u32,
            size: crate::stack::size() as u32,
        }
    );
    outln!(
        "{}",
        line::Summary {
            episodes: v.episodes.len() as u32,
            failed,
            ok,
        }
    );
    crate::board::exit(ok)
}

/// `expected results for N episodes, the variant runs M`.
struct ExpectedCount(usize, usize);

impl core::fmt::Display for ExpectedCount {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "expected results for {} episodes, the variant runs {}",
            self.0, self.1
        )
    }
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
    board: &Active,
) -> &'static FwModel<'static, NH, NE> {
    let t0 = board.now();
    let decoded = tfstl::weights::decode::<MlpEncoder<'static, NP, NE>, NH, NE, CAP, NS, NT>(blob);
    let count = board.count(t0, board.now());
    let mut m = match decoded {
        Ok(d) => {
            outln!(
                "{}",
                line::Decode::<&str> {
                    count,
                    outcome: Outcome::Ok
                }
            );
            d.model
        }
        Err(_) => {
            // No `BlobError` message: its `Display` costs over a kilobyte of flash, and the
            // build script decoded these bytes with the same code, so the image is damaged.
            outln!(
                "{}",
                line::Decode {
                    count,
                    outcome: Outcome::Failed(
                        "the blob the build script decoded does not decode here"
                    )
                }
            );
            crate::board::exit(false)
        }
    };
    match attach(m.policy.lstm) {
        Ok(None) => {}
        Ok(Some(l)) => {
            outln!(
                "{}",
                line::Transpose::<&str> {
                    outcome: Outcome::Ok
                }
            );
            m.policy.lstm = l;
        }
        Err(e) => {
            outln!(
                "{}",
                line::Transpose {
                    outcome: Outcome::Failed(e)
                }
            );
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
