//! First-order optimisers over one parameter slice, with caller-owned state.
//!
//! The update formulas are those of `torch.optim.Adam` / `AdamW` / `SGD`, element by element in
//! index order. They **minimise**: for gradient ascent pass the negated gradient.

use core::fmt;
use libm::{powf, sqrtf};
use serde::{Deserialize, Serialize};

/// Adam (Kingma & Ba) as in `torch.optim.Adam`, or AdamW when `decoupled_weight_decay`.
///
/// With `g ← g + λ·p` (L2 weight decay, Adam only) and `t` the 1-based step count:
/// `m ← β₁m + (1−β₁)g`, `v ← β₂v + (1−β₂)g²`,
/// `p ← p − (lr/(1−β₁ᵗ)) · m / (√v/√(1−β₂ᵗ) + ε)`.
/// AdamW instead first shrinks `p ← p·(1 − lr·λ)` and uses the raw gradient.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Adam {
    /// Learning rate.
    pub lr: f32,
    /// Decay of the first moment.
    pub beta1: f32,
    /// Decay of the second moment.
    pub beta2: f32,
    /// Added to the denominator.
    pub eps: f32,
    /// Weight decay λ (0 disables it).
    pub weight_decay: f32,
    /// `false`: L2 penalty added to the gradient (`torch.optim.Adam`); `true`: decoupled
    /// decay (`torch.optim.AdamW`).
    pub decoupled_weight_decay: bool,
}

impl Default for Adam {
    /// lr 1e-3, β 0.9 / 0.999, ε 1e-8, no weight decay (torch's defaults).
    fn default() -> Self {
        Adam {
            lr: 1e-3,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
            decoupled_weight_decay: false,
        }
    }
}

/// Stochastic gradient descent with optional momentum, as `torch.optim.SGD` with dampening 0.
///
/// `g ← g + λ·p`; with momentum μ > 0: `b ← μb + g` and the step direction is `b` (or
/// `g + μb` with Nesterov); `p ← p − lr·direction`. The momentum buffer starts at zero, which
/// matches torch's first step (`b = g`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sgd {
    /// Learning rate.
    pub lr: f32,
    /// Momentum μ (0 disables the buffer).
    pub momentum: f32,
    /// L2 weight decay λ added to the gradient.
    pub weight_decay: f32,
    /// Nesterov momentum.
    pub nesterov: bool,
}

impl Default for Sgd {
    /// lr 1e-3, no momentum, no weight decay.
    fn default() -> Self {
        Sgd {
            lr: 1e-3,
            momentum: 0.0,
            weight_decay: 0.0,
            nesterov: false,
        }
    }
}

/// Either optimiser, for callers that choose at run time (e.g. from a weights blob).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Optimizer {
    /// [`Adam`].
    Adam(Adam),
    /// [`Sgd`]; its momentum buffer is the `m` slice of [`Optimizer::step`].
    Sgd(Sgd),
}

/// Why optimiser hyper-parameters were rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum OptimError {
    /// The named hyper-parameter is NaN or infinite.
    NotFinite {
        /// Hyper-parameter name.
        field: &'static str,
    },
    /// The named hyper-parameter is outside its valid range.
    OutOfRange {
        /// Hyper-parameter name.
        field: &'static str,
    },
}

impl fmt::Display for OptimError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            OptimError::NotFinite { field } => write!(f, "optimiser {field} is not finite"),
            OptimError::OutOfRange { field } => write!(f, "optimiser {field} out of range"),
        }
    }
}

impl core::error::Error for OptimError {}

fn finite(field: &'static str, v: f32) -> Result<(), OptimError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(OptimError::NotFinite { field })
    }
}

fn range(field: &'static str, ok: bool) -> Result<(), OptimError> {
    if ok {
        Ok(())
    } else {
        Err(OptimError::OutOfRange { field })
    }
}

impl Adam {
    /// Checks: all finite, `lr ≥ 0`, `0 ≤ β₁, β₂ < 1`, `ε > 0`, `weight_decay ≥ 0`.
    pub fn check(&self) -> Result<(), OptimError> {
        finite("lr", self.lr)?;
        finite("beta1", self.beta1)?;
        finite("beta2", self.beta2)?;
        finite("eps", self.eps)?;
        finite("weight_decay", self.weight_decay)?;
        range("lr", self.lr >= 0.0)?;
        range("beta1", self.beta1 >= 0.0 && self.beta1 < 1.0)?;
        range("beta2", self.beta2 >= 0.0 && self.beta2 < 1.0)?;
        range("eps", self.eps > 0.0)?;
        range("weight_decay", self.weight_decay >= 0.0)
    }

    /// One update of `p` with gradient `g` and moments `m`, `v` (start them at zero). `t` is
    /// the 1-based step count for bias correction (0 is treated as 1). All slices should have
    /// the same length; only the common prefix is updated.
    pub fn step(&self, t: u32, p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]) {
        debug_assert!(p.len() == g.len() && p.len() == m.len() && p.len() == v.len());
        let t = if t == 0 { 1.0 } else { t as f32 };
        let (b1, b2) = (self.beta1, self.beta2);
        let step_size = self.lr / (1.0 - powf(b1, t));
        let inv_bc2_sqrt = 1.0 / sqrtf(1.0 - powf(b2, t));
        let (l2, shrink) = if self.decoupled_weight_decay {
            (0.0, 1.0 - self.lr * self.weight_decay)
        } else {
            (self.weight_decay, 1.0)
        };
        for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
            let g = g + l2 * *p;
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            let denom = sqrtf(*v) * inv_bc2_sqrt + self.eps;
            *p = *p * shrink - step_size * *m / denom;
        }
    }
}

impl Sgd {
    /// Checks: all finite, `lr ≥ 0`, `momentum ≥ 0`, `weight_decay ≥ 0`, Nesterov only with
    /// momentum.
    pub fn check(&self) -> Result<(), OptimError> {
        finite("lr", self.lr)?;
        finite("momentum", self.momentum)?;
        finite("weight_decay", self.weight_decay)?;
        range("lr", self.lr >= 0.0)?;
        range("momentum", self.momentum >= 0.0)?;
        range("weight_decay", self.weight_decay >= 0.0)?;
        range("nesterov", !self.nesterov || self.momentum > 0.0)
    }

    /// One update of `p` with gradient `g`; `buf` is the momentum buffer (start it at zero;
    /// untouched and may be empty when `momentum == 0`).
    pub fn step(&self, p: &mut [f32], g: &[f32], buf: &mut [f32]) {
        debug_assert!(p.len() == g.len());
        let (lr, wd, mu) = (self.lr, self.weight_decay, self.momentum);
        if mu == 0.0 {
            for (p, &g) in p.iter_mut().zip(g) {
                *p -= lr * (g + wd * *p);
            }
            return;
        }
        debug_assert!(p.len() == buf.len());
        for ((p, &g), b) in p.iter_mut().zip(g).zip(buf.iter_mut()) {
            let g = g + wd * *p;
            *b = mu * *b + g;
            let d = if self.nesterov { g + mu * *b } else { *b };
            *p -= lr * d;
        }
    }
}

impl Optimizer {
    /// Checks the hyper-parameters.
    pub fn check(&self) -> Result<(), OptimError> {
        match self {
            Optimizer::Adam(a) => a.check(),
            Optimizer::Sgd(s) => s.check(),
        }
    }

    /// One update: Adam uses `m`, `v` and `t`; SGD uses `m` as its momentum buffer.
    pub fn step(&self, t: u32, p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]) {
        match self {
            Optimizer::Adam(a) => a.step(t, p, g, m, v),
            Optimizer::Sgd(s) => s.step(p, g, m),
        }
    }
}
