//! Online adaptation (Algorithm 2 of the paper): estimate the expected robustness of the
//! predicted trajectory over `M` disturbance samples; while it is negative and fewer than
//! `N_gd` steps were taken, take one optimiser step on the head along ∇E\[ρ\].
//!
//! Worst-case work per call is fixed by `(M, N_gd, K)` and the buffers: one forward pass of `M`
//! rollouts, then per step `M` backward passes and `M` forward passes for the new estimate.
//! The gradient re-runs the forward passes of the samples whose rollouts are no longer on a
//! tape: with one tape (the firmware's [`AdaptBuffers`]) `M − 1` of them — for M = 1 and
//! N_gd = 3, four forward and three backward passes — with a tape per sample none. A step that
//! yields a non-finite parameter, gradient or robustness is undone: the head returns to the
//! last good one and the optimiser state is cleared.

use crate::dynamics::Dynamics;
use crate::footprint::{Abi, Shape, floats, mul, record};
use crate::nn::kernel::LOCK_STEP;
use crate::nn::{Dense, DenseParams, ParamSet, dense_params_bytes};
use crate::optim::{OptimError, Optimizer};
use crate::robustness::{
    RobustnessError, TrajectoryBuffers, robustness, robustness_grad, trajectory_buffers_bytes,
};
use crate::rollout::{
    GateTape, Grads, Rollout, RolloutError, Start, Tape, gate_tape_bytes, tape_bytes,
};
use crate::stl::{Formula, Mode, SignalSet};
use core::fmt;

/// How adaptation runs.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AdaptConfig {
    /// Disturbance samples `M` per estimate (at most the state's sample capacity).
    pub samples: u16,
    /// Largest number of optimiser steps `N_gd` per control step.
    pub max_steps: u8,
    /// The optimiser (Adam, lr 1e-3, by default).
    pub optimizer: Optimizer,
    /// Robustness semantics used for the estimate and its gradient.
    pub mode: Mode,
}

impl Default for AdaptConfig {
    fn default() -> Self {
        AdaptConfig {
            samples: 4,
            max_steps: 3,
            optimizer: Optimizer::Adam(Default::default()),
            mode: Mode::Exact,
        }
    }
}

/// What an adaptation call did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdaptReport {
    /// E\[ρ\] with the head as it was on entry.
    pub rho_before: f32,
    /// E\[ρ\] with the head as it is on return.
    pub rho_after: f32,
    /// Optimiser steps kept.
    pub steps: u8,
    /// Whether a step was undone because something became non-finite.
    pub reverted: bool,
}

/// Why adaptation could not run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum AdaptError {
    /// `samples` is zero or exceeds the disturbance buffer.
    BadSampleCount,
    /// The optimiser configuration is invalid.
    Optimizer(OptimError),
    /// A rollout failed.
    Rollout(RolloutError),
    /// Judging a predicted trajectory failed.
    Robustness(RobustnessError),
}

impl fmt::Display for AdaptError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AdaptError::BadSampleCount => f.write_str("adaptation sample count out of range"),
            AdaptError::Optimizer(e) => write!(f, "optimiser: {e}"),
            AdaptError::Rollout(e) => write!(f, "rollout: {e}"),
            AdaptError::Robustness(e) => write!(f, "robustness: {e}"),
        }
    }
}

impl core::error::Error for AdaptError {}

impl From<RolloutError> for AdaptError {
    fn from(e: RolloutError) -> Self {
        AdaptError::Rollout(e)
    }
}

impl From<RobustnessError> for AdaptError {
    fn from(e: RobustnessError) -> Self {
        AdaptError::Robustness(e)
    }
}

/// The adaptable head and its optimiser state (caller-owned, `static`-friendly).
#[derive(Clone, Debug)]
pub struct HeadState<const NH: usize, const NU: usize> {
    /// The head in use.
    pub head: DenseParams<NH, NU>,
    good: DenseParams<NH, NU>,
    grad: DenseParams<NH, NU>,
    m: DenseParams<NH, NU>,
    v: DenseParams<NH, NU>,
    t: u32,
}

impl<const NH: usize, const NU: usize> HeadState<NH, NU> {
    /// Zeroed state (usable in a `static`); call [`HeadState::reset`] before use.
    pub const fn new() -> Self {
        HeadState {
            head: DenseParams::zeros(),
            good: DenseParams::zeros(),
            grad: DenseParams::zeros(),
            m: DenseParams::zeros(),
            v: DenseParams::zeros(),
            t: 0,
        }
    }

    /// Restores the head from the trained weights and clears the optimiser.
    pub fn reset(&mut self, trained: Dense<'_, NH, NU>) {
        self.head.copy_from(trained);
        self.clear_optimizer();
    }

    /// The same head and optimiser state, bit for bit (the scratch copies aside).
    pub(crate) fn same_as(&self, other: &Self) -> bool {
        let bits = |a: &DenseParams<NH, NU>, b: &DenseParams<NH, NU>| {
            (0..<DenseParams<NH, NU> as ParamSet>::TENSORS).all(|i| {
                a.tensor(i)
                    .iter()
                    .map(|v| v.to_bits())
                    .eq(b.tensor(i).iter().map(|v| v.to_bits()))
            })
        };
        bits(&self.head, &other.head)
            && bits(&self.m, &other.m)
            && bits(&self.v, &other.v)
            && self.t == other.t
    }

    fn clear_optimizer(&mut self) {
        self.m.zero();
        self.v.zero();
        self.t = 0;
    }
}

/// `size_of::<HeadState<NH, NU>>()` for `shape`'s `nh, nu`.
pub const fn head_state_bytes(shape: &Shape) -> usize {
    let p = dense_params_bytes(shape.nh, shape.nu);
    record(&[mul(5, p), 4], 4)
}

impl<const NH: usize, const NU: usize> Default for HeadState<NH, NU> {
    fn default() -> Self {
        Self::new()
    }
}

/// Rollout tapes and trajectory buffers shared by the samples of an estimate.
///
/// `MT` tapes (default 1) hold the last `MT` samples' rollouts from one estimate to the
/// gradient that follows it, so with `MT ≥ M` an adaptation step runs no forward pass for its
/// gradient (one tape, the firmware's choice, re-runs `M − 1` of them). `G` is 0 (recompute
/// mode: the backward pass recomputes the LSTM gates) or `MT`: a [`GateTape`] of `W` steps
/// beside each tape, `16 · NH · W` bytes each (full mode with the default `W = T`; with
/// `W < T`, a window that a checkpointed tape refills segment by segment). Every choice gives
/// the same bits.
#[derive(Clone)]
pub struct AdaptBuffers<
    const NX: usize,
    const NU: usize,
    const NH: usize,
    const T: usize,
    const N: usize,
    const NS: usize,
    const CAP: usize,
    const S: usize = 0,
    const L: usize = N,
    const MT: usize = 1,
    const G: usize = 0,
    const W: usize = T,
> {
    /// Rollout tapes (with `S` checkpoints of segments of `L` LSTM states, see [`Tape`]).
    pub tapes: [Tape<NX, NU, NH, T, N, S, L>; MT],
    gates: [GateTape<NH, W>; G],
    gx: [[f32; NX]; N],
    /// Trajectory → robustness buffers.
    pub traj: TrajectoryBuffers<NX, N, NS, CAP>,
}

impl<
    const NX: usize,
    const NU: usize,
    const NH: usize,
    const T: usize,
    const N: usize,
    const NS: usize,
    const CAP: usize,
    const S: usize,
    const L: usize,
    const MT: usize,
    const G: usize,
    const W: usize,
> AdaptBuffers<NX, NU, NH, T, N, NS, CAP, S, L, MT, G, W>
{
    const SHAPE_OK: () = assert!(
        MT > 0 && (G == 0 || G == MT),
        "AdaptBuffers: need MT > 0 tapes and G = 0 or G = MT gate tapes"
    );

    /// Zeroed buffers (usable in a `static`).
    pub const fn new() -> Self {
        let () = Self::SHAPE_OK;
        AdaptBuffers {
            tapes: [const { Tape::new() }; MT],
            gates: [const { GateTape::new() }; G],
            gx: [[0.0; NX]; N],
            traj: TrajectoryBuffers::new(),
        }
    }

    /// The first tape (an open-loop plan, or any single rollout).
    pub fn tape(&mut self) -> &mut Tape<NX, NU, NH, T, N, S, L> {
        &mut self.tapes[0]
    }
}

/// `size_of::<AdaptBuffers<NX, NU, NH, T, N, NS, CAP, S, L, MT, G, W>>()` for `shape` (its
/// `m` is not part of the buffers).
pub const fn adapt_buffers_bytes(abi: Abi, shape: &Shape) -> usize {
    record(
        &[
            mul(tape_bytes(abi, shape), shape.mt),
            mul(gate_tape_bytes(abi, shape), shape.g),
            floats(mul(shape.nx, shape.n)),
            trajectory_buffers_bytes(shape),
        ],
        abi.usize_bytes,
    )
}

impl<
    const NX: usize,
    const NU: usize,
    const NH: usize,
    const T: usize,
    const N: usize,
    const NS: usize,
    const CAP: usize,
    const S: usize,
    const L: usize,
    const MT: usize,
    const G: usize,
    const W: usize,
> Default for AdaptBuffers<NX, NU, NH, T, N, NS, CAP, S, L, MT, G, W>
{
    fn default() -> Self {
        Self::new()
    }
}

/// Everything an estimate of E\[ρ\] reads: the closed loop, the spec, where the prediction
/// starts, the observed history and the disturbance samples (`w[m][k]`, `k < steps`).
pub struct Estimate<
    'a,
    'w,
    D,
    const NX: usize,
    const NU: usize,
    const NH: usize,
    const T: usize,
    const CAP: usize,
    const NS: usize,
> {
    /// Policy and plant.
    pub rollout: Rollout<'a, 'w, D, NX, NU, NH>,
    /// The specification.
    pub formula: &'a Formula<CAP>,
    /// Its signals for the current environment.
    pub signals: &'a SignalSet<NS>,
    /// Start of the prediction (the current state and cached LSTM state).
    pub start: Start<'a, NX, NH>,
    /// Observed states `x_0 ..= x_t` (the last one is the start state).
    pub history: &'a [[f32; NX]],
    /// Disturbance samples.
    pub w: &'a [[[f32; NU]; T]],
    /// Steps to predict.
    pub steps: usize,
    /// Robustness semantics.
    pub mode: Mode,
}

impl<
    D: Dynamics<NX, NU>,
    const NX: usize,
    const NU: usize,
    const NH: usize,
    const T: usize,
    const CAP: usize,
    const NS: usize,
> Estimate<'_, '_, D, NX, NU, NH, T, CAP, NS>
{
    fn check(&self) -> Result<(), AdaptError> {
        if self.w.is_empty() {
            return Err(AdaptError::BadSampleCount);
        }
        if self.steps > T {
            return Err(RolloutError::TooManySteps.into());
        }
        Ok(())
    }

    /// Sample `i`'s rollout onto `tape` (and `gates`).
    fn roll<const N: usize, const S: usize, const L: usize, const W: usize>(
        &self,
        head: Dense<'_, NH, NU>,
        i: usize,
        tape: &mut Tape<NX, NU, NH, T, N, S, L>,
        gates: Option<&mut GateTape<NH, W>>,
    ) -> Result<(), RolloutError> {
        let w = self.w.get(i).ok_or(RolloutError::LengthMismatch)?;
        let w = w.get(..self.steps).ok_or(RolloutError::TooManySteps)?;
        self.rollout.forward(head, self.start, w, None, tape, gates)
    }

    /// Rolls sample `i` out on tape `i % MT` (and its gate tape), or with `MT ≥`
    /// [`LOCK_STEP`] that many samples from `i` on in lock step ([`Rollout::forward_many`],
    /// the same bits) when they and their tapes are there; returns how many it rolled out.
    fn roll_from<
        const N: usize,
        const S: usize,
        const L: usize,
        const MT: usize,
        const G: usize,
        const W: usize,
    >(
        &self,
        head: Dense<'_, NH, NU>,
        i: usize,
        buf: &mut AdaptBuffers<NX, NU, NH, T, N, NS, CAP, S, L, MT, G, W>,
    ) -> Result<usize, AdaptError> {
        let slot = i % MT;
        // `LOCK_STEP` samples and tapes from `slot` on (with one tape, never: this folds away).
        let group = if MT >= LOCK_STEP {
            self.w
                .get(i..)
                .and_then(|w| w.first_chunk::<LOCK_STEP>())
                .zip(
                    buf.tapes
                        .get_mut(slot..)
                        .and_then(|t| t.first_chunk_mut::<LOCK_STEP>()),
                )
        } else {
            None
        };
        match group {
            Some((ws, tapes)) => {
                let gates = buf
                    .gates
                    .get_mut(slot..)
                    .and_then(|g| g.first_chunk_mut::<LOCK_STEP>())
                    .map(|g| g.each_mut());
                self.rollout.forward_many(
                    head,
                    self.start,
                    ws.each_ref().map(|w| &w[..self.steps]),
                    tapes.each_mut(),
                    gates,
                )?;
                Ok(LOCK_STEP)
            }
            None => {
                self.roll(head, i, &mut buf.tapes[slot], buf.gates.get_mut(slot))?;
                Ok(1)
            }
        }
    }

    /// E\[ρ\] with head `head`. Sample `i` is rolled out on tape `i % MT`, so the last
    /// `min(M, MT)` rollouts stay on the tapes for [`adapt`]'s gradient; with `MT ≥`
    /// [`LOCK_STEP`] (four with AVX-512 or AVX2, else two), that many samples at a time in lock step
    /// ([`Rollout::forward_many`], the same bits).
    pub fn value<
        const N: usize,
        const S: usize,
        const L: usize,
        const MT: usize,
        const G: usize,
        const W: usize,
    >(
        &self,
        head: Dense<'_, NH, NU>,
        buf: &mut AdaptBuffers<NX, NU, NH, T, N, NS, CAP, S, L, MT, G, W>,
    ) -> Result<f32, AdaptError> {
        self.check()?;
        let mut sum = 0.0f32;
        let mut i = 0;
        while i < self.w.len() {
            let slot = i % MT;
            let n = self.roll_from(head, i, buf)?;
            for j in slot..slot + n {
                sum += robustness(
                    self.formula,
                    self.signals,
                    self.history,
                    &buf.tapes[j].states()[1..],
                    self.mode,
                    &mut buf.traj,
                )?;
            }
            i += n;
        }
        Ok(sum / self.w.len() as f32)
    }

    /// E\[ρ\] with head `head`, and ∂E\[ρ\]/∂head accumulated into `grad`. With `gates` the
    /// full tape mode is used (as it is with buffers that have gate tapes), otherwise gates are
    /// recomputed; both give the same bits. With a tape and a gate tape per sample (`MT = G ≥
    /// M`, `MT ≥` [`LOCK_STEP`], no checkpoints) and no `gates`, the rollouts and backward
    /// passes run [`LOCK_STEP`] at a time in lock step ([`Rollout::forward_many`],
    /// [`Rollout::backward_many`]); the bits are the same again.
    pub fn value_and_grad<
        const N: usize,
        const S: usize,
        const L: usize,
        const MT: usize,
        const G: usize,
        const W: usize,
    >(
        &self,
        head: Dense<'_, NH, NU>,
        buf: &mut AdaptBuffers<NX, NU, NH, T, N, NS, CAP, S, L, MT, G, W>,
        gates: Option<&mut GateTape<NH, W>>,
        grad: &mut DenseParams<NH, NU>,
    ) -> Result<f32, AdaptError> {
        self.value_and_grad_from(head, buf, gates, grad, false)
    }

    /// [`Estimate::value_and_grad`]; with `held` the tapes hold the last `min(M, MT)`
    /// samples' rollouts at this head (as [`Estimate::value`] leaves them) and their forward
    /// passes are skipped. Samples are processed last first, then in order, whatever the
    /// tapes hold, so the gradient's bits do not depend on `MT`; the value is summed in sample
    /// order, so it equals [`Estimate::value`] bit for bit.
    fn value_and_grad_from<
        const N: usize,
        const S: usize,
        const L: usize,
        const MT: usize,
        const G: usize,
        const W: usize,
    >(
        &self,
        head: Dense<'_, NH, NU>,
        buf: &mut AdaptBuffers<NX, NU, NH, T, N, NS, CAP, S, L, MT, G, W>,
        mut gates: Option<&mut GateTape<NH, W>>,
        grad: &mut DenseParams<NH, NU>,
        held: bool,
    ) -> Result<f32, AdaptError> {
        self.check()?;
        let m = self.w.len();
        // A tape and a gate tape per sample: backward passes in lock step.
        if gates.is_none() && G == MT && S == 0 && MT >= LOCK_STEP && MT >= m {
            return self.grad_lock_step(head, buf, grad, held);
        }
        let last = m - 1;
        // Samples `first_held..m` are on tapes `i % MT`; the others reuse the last one's tape
        // once its backward pass is done.
        let first_held = if held && gates.is_none() {
            m - m.min(MT)
        } else {
            m
        };
        let free = last % MT;
        let k = self.steps;
        let (mut sum, mut rho_last) = (0.0f32, 0.0f32);
        for i in core::iter::once(last).chain(0..last) {
            let slot = if i >= first_held { i % MT } else { free };
            if i < first_held {
                let gt = match gates.as_deref_mut() {
                    Some(g) => Some(g),
                    None => buf.gates.get_mut(slot),
                };
                self.roll(head, i, &mut buf.tapes[slot], gt)?;
            }
            let gt = match gates.as_deref_mut() {
                Some(g) => Some(g),
                None => buf.gates.get_mut(slot),
            };
            let rho = self.backprop(
                head,
                &mut buf.tapes[slot],
                gt,
                &mut buf.gx[..k + 1],
                &mut buf.traj,
                grad,
            )?;
            if i == last {
                rho_last = rho;
            } else {
                sum += rho;
            }
        }
        Ok((sum + rho_last) / m as f32)
    }

    /// [`Estimate::value_and_grad_from`] with a tape and a gate tape per sample (`MT = G ≥ M`,
    /// `MT ≥` [`LOCK_STEP`], no checkpoints): the samples go through their backward passes
    /// [`LOCK_STEP`] at a time in lock step ([`Rollout::backward_many`]), each group rolled out
    /// in lock step first unless `held`. The head terms are added afterwards in the order of
    /// the one-at-a-time pass (the last sample, then the others in order), and the value is
    /// summed in sample order, so every bit is the same.
    #[inline(never)]
    fn grad_lock_step<
        const N: usize,
        const S: usize,
        const L: usize,
        const MT: usize,
        const G: usize,
        const W: usize,
    >(
        &self,
        head: Dense<'_, NH, NU>,
        buf: &mut AdaptBuffers<NX, NU, NH, T, N, NS, CAP, S, L, MT, G, W>,
        grad: &mut DenseParams<NH, NU>,
        held: bool,
    ) -> Result<f32, AdaptError> {
        let m = self.w.len();
        let last = m - 1;
        let mut rho = [0.0f32; MT];
        // The last sample's group (full, or the samples after the last full group).
        let group0 = last - last % LOCK_STEP;
        let full_last = group0 + LOCK_STEP == m;
        let mut du_last = [[[0.0f32; NU]; T]; LOCK_STEP];
        if full_last {
            self.group(head, buf, group0, held, &mut rho, &mut du_last)?;
            self.rollout
                .head_grad(head, &buf.tapes[last], &du_last[LOCK_STEP - 1], grad)?;
        } else {
            self.one(head, buf, last, held, &mut rho, grad)?;
        }
        let mut du = [[[0.0f32; NU]; T]; LOCK_STEP];
        for g in (0..group0).step_by(LOCK_STEP) {
            self.group(head, buf, g, held, &mut rho, &mut du)?;
            for (j, d) in du.iter().enumerate() {
                self.rollout.head_grad(head, &buf.tapes[g + j], d, grad)?;
            }
        }
        for i in group0..last {
            if full_last {
                let d = &du_last[i - group0];
                self.rollout.head_grad(head, &buf.tapes[i], d, grad)?;
            } else {
                self.one(head, buf, i, held, &mut rho, grad)?;
            }
        }
        let mut sum = 0.0f32;
        for r in &rho[..last] {
            sum += r;
        }
        Ok((sum + rho[last]) / m as f32)
    }

    /// Samples `g .. g + LOCK_STEP` on their tapes: rolled out in lock step (unless `held`),
    /// their robustness gradients, and one backward pass in lock step recording each one's
    /// control adjoints in `du`.
    fn group<
        const N: usize,
        const S: usize,
        const L: usize,
        const MT: usize,
        const G: usize,
        const W: usize,
    >(
        &self,
        head: Dense<'_, NH, NU>,
        buf: &mut AdaptBuffers<NX, NU, NH, T, N, NS, CAP, S, L, MT, G, W>,
        g: usize,
        held: bool,
        rho: &mut [f32; MT],
        du: &mut [[[f32; NU]; T]; LOCK_STEP],
    ) -> Result<(), AdaptError> {
        let k = self.steps;
        if !held && self.roll_from(head, g, buf)? != LOCK_STEP {
            return Err(RolloutError::LengthMismatch.into());
        }
        let mut gx = [[[0.0f32; NX]; N]; LOCK_STEP];
        for (j, gxj) in gx.iter_mut().enumerate() {
            let gxj = gxj.get_mut(..k + 1).ok_or(RolloutError::TooManySteps)?;
            rho[g + j] = self.rho_grad(buf.tapes[g + j].states(), &mut buf.traj, gxj)?;
        }
        let (Some(tapes), Some(gates)) = (
            buf.tapes
                .get_mut(g..)
                .and_then(|t| t.first_chunk_mut::<LOCK_STEP>()),
            buf.gates
                .get(g..)
                .and_then(|t| t.first_chunk::<LOCK_STEP>()),
        ) else {
            return Err(RolloutError::LengthMismatch.into());
        };
        self.rollout.backward_many(
            head,
            tapes.each_mut(),
            gates.each_ref(),
            gx.each_mut().map(|x| &mut x[..k + 1]),
            du.each_mut().map(|d| &mut d[..]),
        )?;
        Ok(())
    }

    /// Sample `i` alone on its tape: rolled out (unless `held`), its robustness gradient and
    /// a backward pass adding its head terms into `grad`.
    fn one<
        const N: usize,
        const S: usize,
        const L: usize,
        const MT: usize,
        const G: usize,
        const W: usize,
    >(
        &self,
        head: Dense<'_, NH, NU>,
        buf: &mut AdaptBuffers<NX, NU, NH, T, N, NS, CAP, S, L, MT, G, W>,
        i: usize,
        held: bool,
        rho: &mut [f32; MT],
        grad: &mut DenseParams<NH, NU>,
    ) -> Result<(), AdaptError> {
        if !held {
            self.roll(head, i, &mut buf.tapes[i], buf.gates.get_mut(i))?;
        }
        let k = self.steps;
        rho[i] = self.backprop(
            head,
            &mut buf.tapes[i],
            buf.gates.get_mut(i),
            &mut buf.gx[..k + 1],
            &mut buf.traj,
            grad,
        )?;
        Ok(())
    }

    /// One sample's robustness gradient on `tape` (into `gx`, `steps + 1` long) and its
    /// backward pass, adding its head terms into `grad` (`gates`: its gate tape in full mode);
    /// returns its ρ.
    fn backprop<const N: usize, const S: usize, const L: usize, const W: usize>(
        &self,
        head: Dense<'_, NH, NU>,
        tape: &mut Tape<NX, NU, NH, T, N, S, L>,
        gates: Option<&mut GateTape<NH, W>>,
        gx: &mut [[f32; NX]],
        traj: &mut TrajectoryBuffers<NX, N, NS, CAP>,
        grad: &mut DenseParams<NH, NU>,
    ) -> Result<f32, AdaptError> {
        let rho = self.rho_grad(tape.states(), traj, gx)?;
        let grads = Grads {
            head: Some(grad),
            lstm: None,
        };
        self.rollout
            .backward(head, tape, gates, None, gx, None, grads)?;
        Ok(rho)
    }

    /// A sample's robustness from its predicted `states` (`x̂_0 ..`) and, into `gx`
    /// (overwritten), its gradient with respect to them scaled by `1 / M`.
    fn rho_grad<const N: usize>(
        &self,
        states: &[[f32; NX]],
        traj: &mut TrajectoryBuffers<NX, N, NS, CAP>,
        gx: &mut [[f32; NX]],
    ) -> Result<f32, AdaptError> {
        gx.fill([0.0; NX]);
        let scale = 1.0 / self.w.len() as f32;
        Ok(robustness_grad(
            self.formula,
            self.signals,
            self.history,
            &states[1..],
            self.mode,
            scale,
            traj,
            gx,
        )?)
    }
}

/// Algorithm 2: adapts `state.head` in place; returns what it did.
///
/// An `Err` comes only before the first optimiser step, with `state` as it was (its scratch
/// copies aside): the errors an estimate or a gradient can raise besides a NaN depend only on
/// the shapes, so the first estimate and the first gradient raise them. After a step, a
/// failure of any kind — a non-finite gradient, head or robustness, or an estimate that fails
/// on the trajectory that step predicts — undoes that step: the head returns to the last good
/// one, the optimiser state is cleared, and the call returns `Ok` with `reverted`.
pub fn adapt<
    D: Dynamics<NX, NU>,
    const NX: usize,
    const NU: usize,
    const NH: usize,
    const T: usize,
    const N: usize,
    const NS: usize,
    const CAP: usize,
    const S: usize,
    const L: usize,
    const MT: usize,
    const G: usize,
    const W: usize,
>(
    cfg: &AdaptConfig,
    est: &Estimate<'_, '_, D, NX, NU, NH, T, CAP, NS>,
    state: &mut HeadState<NH, NU>,
    buf: &mut AdaptBuffers<NX, NU, NH, T, N, NS, CAP, S, L, MT, G, W>,
) -> Result<AdaptReport, AdaptError> {
    cfg.optimizer.check().map_err(AdaptError::Optimizer)?;
    let rho0 = est.value(state.head.view(), buf)?;
    let mut report = AdaptReport {
        rho_before: rho0,
        rho_after: rho0,
        steps: 0,
        reverted: false,
    };
    if !rho0.is_finite() {
        return Ok(report);
    }
    let mut rho = rho0;
    state.good.clone_from(&state.head);
    while rho < 0.0 && report.steps < cfg.max_steps {
        state.grad.zero();
        // `value` just left the last samples' rollouts at this head on the tapes.
        let grad = est.value_and_grad_from(state.head.view(), buf, None, &mut state.grad, true);
        let next = match grad {
            // No step taken yet: nothing to undo.
            Err(e) if report.steps == 0 => return Err(e),
            Ok(_) if state.grad.all_finite() => {
                // Ascent on E[ρ]: the optimisers minimise, so step along −∇.
                state.grad.scale(-1.0);
                state.t = state.t.saturating_add(1);
                for i in 0..<DenseParams<NH, NU> as ParamSet>::TENSORS {
                    cfg.optimizer.step(
                        state.t,
                        state.head.tensor_mut(i),
                        state.grad.tensor(i),
                        state.m.tensor_mut(i),
                        state.v.tensor_mut(i),
                    );
                }
                if state.head.all_finite() {
                    est.value(state.head.view(), buf).unwrap_or(f32::NAN)
                } else {
                    f32::NAN
                }
            }
            _ => f32::NAN,
        };
        if !next.is_finite() {
            state.head.clone_from(&state.good);
            state.clear_optimizer();
            report.reverted = true;
            break;
        }
        state.good.clone_from(&state.head);
        rho = next;
        report.steps += 1;
    }
    report.rho_after = rho;
    Ok(report)
}
