//! TF*-n with a line search on the head step: the paper's Algorithm 2 takes one Adam step of
//! fixed size (lr 1e-3) per gradient, and keeps it whether or not E\[ρ\] rose. Here every
//! gradient's Adam step is tried at several multiples of its size, largest first, and the first
//! that raises the estimate is kept; when none does, the head is left as it was and the
//! control step ends. The estimate is deterministic within a control step (its disturbance
//! samples are drawn once), so "raises" is exact for it. Adaptation goes on while the
//! estimate is below a small positive target ([`TARGET`]) rather than below 0.
//!
//! Written against the runtime's public parts only, with fixed-size state and no allocation,
//! so it runs wherever the runtime's adaptation runs. Worst case per control step with `n`
//! gradients and `K` multiples: `M (1 + n (1 + K))` forward rollouts and `n M` backward
//! passes (the paper's TF*-n: `M (1 + n)` and `n M` with a tape per sample).

use tfstl::adapt::{AdaptBuffers, AdaptError, Estimate};
use tfstl::dynamics::Dynamics;
use tfstl::model::{NU, NX};
use tfstl::nn::{Dense, DenseParams, ParamSet};
use tfstl::optim::Adam;
use tfstl::stl::Mode;

/// Step multiples tried per gradient.
pub const SCALES: usize = 3;

/// Default target of the estimate: adaptation goes on while E\[ρ\] is below it, a margin
/// against the error of an estimate from few samples (the paper stops at 0, and an episode
/// whose 4-sample estimate it had just lifted to +0.025 ended at ρ = −0.015).
pub const TARGET: f32 = 0.05;

/// The variant's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LineSearch {
    /// Disturbance samples `M` per estimate.
    pub samples: u16,
    /// Gradients per control step at most (`n`).
    pub max_steps: u8,
    /// Adam, whose step (its lr) is the unit the multiples scale.
    pub adam: Adam,
    /// Multiples of Adam's step tried, largest first.
    pub scales: [f32; SCALES],
    /// Semantics of the estimate and its gradient.
    pub mode: Mode,
    /// Adapt while E\[ρ\] is below this (the paper: 0).
    pub target: f32,
}

impl LineSearch {
    /// The variant with the blob's samples, semantics and Adam, multiples 64, 8, 1 and target
    /// [`TARGET`].
    pub fn new(samples: u16, mode: Mode, adam: Adam, n: u8) -> LineSearch {
        LineSearch {
            samples,
            max_steps: n,
            adam,
            scales: [64.0, 8.0, 1.0],
            mode,
            target: TARGET,
        }
    }
}

/// The adapting head and the optimiser's moments (caller-owned).
#[derive(Clone, Debug)]
pub struct LineSearchState<const NH: usize> {
    /// The head in use.
    pub head: DenseParams<NH, NU>,
    base: DenseParams<NH, NU>,
    dir: DenseParams<NH, NU>,
    m: DenseParams<NH, NU>,
    v: DenseParams<NH, NU>,
    t: u32,
}

impl<const NH: usize> LineSearchState<NH> {
    /// Zeroed; [`LineSearchState::reset`] before use.
    pub const fn new() -> Self {
        LineSearchState {
            head: DenseParams::zeros(),
            base: DenseParams::zeros(),
            dir: DenseParams::zeros(),
            m: DenseParams::zeros(),
            v: DenseParams::zeros(),
            t: 0,
        }
    }

    /// The trained head back, moments cleared.
    pub fn reset(&mut self, trained: Dense<'_, NH, NU>) {
        self.head.copy_from(trained);
        self.m.zero();
        self.v.zero();
        self.t = 0;
    }
}

impl<const NH: usize> Default for LineSearchState<NH> {
    fn default() -> Self {
        Self::new()
    }
}

/// What a call did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LineSearchReport {
    /// E\[ρ\] on entry.
    pub rho_before: f32,
    /// E\[ρ\] on return.
    pub rho_after: f32,
    /// Steps kept.
    pub steps: u8,
    /// Forward rollouts run.
    pub forwards: u32,
    /// Backward passes run.
    pub backwards: u32,
}

/// Adapts `state.head` while E\[ρ\] < `cfg.target`, at most `cfg.max_steps` gradients; `grad` is scratch.
/// On an error the head is the last one whose estimate was finite.
pub fn line_search<
    D: Dynamics<NX, NU>,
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
    cfg: &LineSearch,
    est: &Estimate<'_, '_, D, NX, NU, NH, T, CAP, NS>,
    state: &mut LineSearchState<NH>,
    buf: &mut AdaptBuffers<NX, NU, NH, T, N, NS, CAP, S, L, MT, G, W>,
    grad: &mut DenseParams<NH, NU>,
) -> Result<LineSearchReport, AdaptError> {
    let m = est.w.len() as u32;
    let rho0 = est.value(state.head.view(), buf)?;
    let mut r = LineSearchReport {
        rho_before: rho0,
        rho_after: rho0,
        steps: 0,
        forwards: m,
        backwards: 0,
    };
    if !rho0.is_finite() {
        return Ok(r);
    }
    let tensors = <DenseParams<NH, NU> as ParamSet>::TENSORS;
    let mut rho = rho0;
    while rho < cfg.target && r.steps < cfg.max_steps {
        grad.zero();
        est.value_and_grad(state.head.view(), buf, None, grad)?;
        r.forwards += m;
        r.backwards += m;
        if !grad.all_finite() {
            break;
        }
        // Adam's step for the ascent direction (the optimiser minimises), as a difference.
        grad.scale(-1.0);
        state.t = state.t.saturating_add(1);
        state.base.clone_from(&state.head);
        state.dir.clone_from(&state.head);
        for i in 0..tensors {
            cfg.adam.step(
                state.t,
                state.dir.tensor_mut(i),
                grad.tensor(i),
                state.m.tensor_mut(i),
                state.v.tensor_mut(i),
            );
        }
        for i in 0..tensors {
            let base = state.base.tensor(i);
            for (d, &b) in state.dir.tensor_mut(i).iter_mut().zip(base) {
                *d -= b;
            }
        }
        let mut kept = false;
        for &s in &cfg.scales {
            state.head.clone_from(&state.base);
            state.head.add_scaled(s, &state.dir);
            if !state.head.all_finite() {
                continue;
            }
            let v = est.value(state.head.view(), buf)?;
            r.forwards += m;
            if v.is_finite() && v > rho {
                rho = v;
                kept = true;
                break;
            }
        }
        if !kept {
            state.head.clone_from(&state.base);
            break;
        }
        r.steps += 1;
    }
    r.rho_after = rho;
    Ok(r)
}
