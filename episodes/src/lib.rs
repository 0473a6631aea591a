//! Closed-loop coverage episodes that run the same way on the host and on the firmware.
//!
//! [`run_episode`] resets a controller for an [`Episode`], simulates the bicycle plant under a
//! seeded control disturbance, calls the controller once per step (bracketed by a [`Probe`],
//! which the firmware uses to count instructions and the host to time), and folds every state
//! and control into an FNV-1a hash of their bits. Equal hashes on x86-64 and thumbv7em mean
//! bit-identical trajectories. [`fixed`] holds the episode sets the firmware runs,
//! [`line`](mod@line) the text of the firmware's output lines.
#![no_std]

#[cfg(feature = "std")]
extern crate std;

pub mod fixed;
mod hash;
pub mod line;

pub use hash::Fnv1a;

use core::fmt;
use tfstl::controller::{ControllerState, StepError, StepReport, Strategy};
use tfstl::dynamics::Dynamics;
use tfstl::model::{EnvEncoder, Model, NU, NX, ResetError};
use tfstl::rng::Rng;
use tfstl::robustness::RobustnessError;

/// One closed-loop episode: environment, initial state, controller and seeds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Episode {
    /// Coverage-disc centre `x_cov` (environment parameter 0, also the MLP encoder's input).
    pub x_cov: f32,
    /// Initial state `[x, y, ψ, V]`.
    pub x0: [f32; NX],
    /// How controls are chosen.
    pub strategy: Strategy,
    /// Disturbance samples `M` per adaptation estimate (TF* only; at most the state's `M`).
    pub samples: u16,
    /// Seed of the controller's disturbance samples.
    pub seed: u64,
    /// Seed of the plant's disturbance.
    pub plant_seed: u64,
    /// Control steps to run (the horizon, or fewer for a short worst-case probe).
    pub steps: u16,
}

/// Short name of a strategy: `open-loop`, `tf`, `tfstar<n>`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StrategyName(pub Strategy);

impl fmt::Display for StrategyName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            Strategy::OpenLoop => f.write_str("open-loop"),
            Strategy::Tf => f.write_str("tf"),
            Strategy::TfStar(n) => write!(f, "tfstar{n}"),
        }
    }
}

/// What one controller step did, as handed to [`Probe::after_step`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepInfo {
    /// Time index of the consumed state.
    pub t: u16,
    /// The control.
    pub u: [f32; NU],
    /// The controller's report (adaptation steps, E\[ρ\] before and after).
    pub report: StepReport,
}

/// Brackets every controller step: `before_step` right before `Controller::step`,
/// `after_step` right after it (read the clock first).
pub trait Probe {
    /// The step at time `t` is about to run.
    fn before_step(&mut self, t: u16);
    /// It ran.
    fn after_step(&mut self, info: &StepInfo);
}

/// A probe that does nothing (to compute hashes).
#[derive(Clone, Copy, Debug, Default)]
pub struct NoProbe;

impl Probe for NoProbe {
    fn before_step(&mut self, _: u16) {}
    fn after_step(&mut self, _: &StepInfo) {}
}

/// How an episode ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeResult {
    /// FNV-1a over the bits of `x_0, u_0, x_1, u_1, …, x_K` (little-endian `f32` words).
    pub hash: u64,
    /// Exact robustness ρ(0) of the realised trajectory `x_0 ..= x_K`.
    pub rho: f32,
    /// Steps run `K`.
    pub steps: u16,
    /// Most adaptation steps taken at one control step.
    pub max_adapt: u8,
    /// Control steps with at least one adaptation step.
    pub adapted_steps: u16,
}

/// Why an episode stopped.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum EpisodeError {
    /// More steps than the controller state holds.
    TooManySteps,
    /// The controller could not be reset.
    Reset(ResetError),
    /// A step failed.
    Step {
        /// At which time.
        t: u16,
        /// Why.
        error: StepError,
    },
    /// The trajectory's robustness could not be evaluated.
    Robustness(RobustnessError),
}

impl fmt::Display for EpisodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EpisodeError::TooManySteps => f.write_str("episode longer than the buffers"),
            EpisodeError::Reset(e) => write!(f, "reset: {e}"),
            EpisodeError::Step { t, error } => write!(f, "step {t}: {error}"),
            EpisodeError::Robustness(e) => write!(f, "robustness: {e}"),
        }
    }
}

impl core::error::Error for EpisodeError {}

/// Runs `ep` with `model`: reset (encoder input `input`), then `ep.steps` controller steps in
/// closed loop with the plant `x' = f(x, actuate(u, w))`, `w ~ N(0, σ²)` from `ep.plant_seed`.
pub fn run_episode<
    E: EnvEncoder<NE>,
    P: Probe,
    const NH: usize,
    const NE: usize,
    const CAP: usize,
    const NS: usize,
    const NT: usize,
    const T: usize,
    const N: usize,
    const M: usize,
    const S: usize,
    const L: usize,
    const MT: usize,
    const G: usize,
    const W: usize,
>(
    model: &Model<'_, E, NH, NE, CAP, NS, NT>,
    ep: &Episode,
    input: &E::Input,
    scratch: &mut E::Scratch,
    st: &mut ControllerState<NX, NU, NH, T, N, M, NS, CAP, S, L, MT, G, W>,
    probe: &mut P,
) -> Result<EpisodeResult, EpisodeError> {
    let k = ep.steps as usize;
    if k > T {
        return Err(EpisodeError::TooManySteps);
    }
    let mut ctl = model.controller(ep.strategy);
    ctl.adapt.samples = ep.samples;
    let env = [ep.x_cov];
    model
        .reset(&ctl, st, &env, input, &ep.x0, ep.seed, scratch)
        .map_err(EpisodeError::Reset)?;
    let plant = &model.config.dynamics;
    let std = plant.disturbance_std();
    let mut rng = Rng::new(ep.plant_seed);
    let mut hash = Fnv1a::new();
    let mut result = EpisodeResult {
        hash: 0,
        rho: 0.0,
        steps: ep.steps,
        max_adapt: 0,
        adapted_steps: 0,
    };
    let mut x = ep.x0;
    for t in 0..k {
        hash.f32s(&x);
        probe.before_step(t as u16);
        let step = ctl.step(st, &x);
        let (u, report) = step.map_err(|error| EpisodeError::Step { t: t as u16, error })?;
        let info = StepInfo {
            t: t as u16,
            u,
            report,
        };
        probe.after_step(&info);
        hash.f32s(&u);
        if let Some(a) = report.adapt {
            result.max_adapt = result.max_adapt.max(a.steps);
            result.adapted_steps += u16::from(a.steps > 0);
        }
        let w: [f32; NU] = core::array::from_fn(|i| std[i] * rng.gaussian());
        x = plant.step(&x, &plant.actuate(&u, &w));
    }
    hash.f32s(&x);
    result.hash = hash.finish();
    result.rho = ctl
        .episode_robustness(st, &[x])
        .map_err(EpisodeError::Robustness)?;
    Ok(result)
}
