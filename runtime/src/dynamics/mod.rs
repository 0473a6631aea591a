//! Discrete-time plant models: one step, its vector–Jacobian product, control bounds and how a
//! disturbance enters.
//!
//! The rollout unrolls `x_{t+1} = step(x_t, actuate(u_t, w_t))` with `w_t ~ N(0, diag(σ²))`
//! ([`Dynamics::disturbance_std`]) and back-propagates through [`Dynamics::step_vjp`] and
//! [`Dynamics::actuate_vjp`]. The paper's kinematic bicycle is [`Bicycle`].

mod bicycle;

pub use bicycle::Bicycle;

use core::fmt;

/// A discrete-time plant with state dimension `NX` and control dimension `NU`.
///
/// Every method is total: finite inputs give finite outputs for valid parameters, nothing
/// panics, and NaN inputs propagate as NaN (use [`Dynamics::check_state`] to reject them).
pub trait Dynamics<const NX: usize, const NU: usize> {
    /// Sampling period Δt in seconds.
    fn dt(&self) -> f32;

    /// Control box `(lo, hi)`, componentwise `lo ≤ hi`.
    fn control_bounds(&self) -> ([f32; NU], [f32; NU]);

    /// Standard deviation of the additive Gaussian disturbance on each control.
    fn disturbance_std(&self) -> [f32; NU];

    /// The control the plant sees when `u` is commanded under disturbance `w`: `w` is added to
    /// `u` *before* clamping to [`Dynamics::control_bounds`].
    fn actuate(&self, u: &[f32; NU], w: &[f32; NU]) -> [f32; NU] {
        let (lo, hi) = self.control_bounds();
        core::array::from_fn(|i| clamp(u[i] + w[i], lo[i], hi[i]))
    }

    /// VJP of [`Dynamics::actuate`] with respect to `u` (equal to the one with respect to `w`):
    /// `d_applied[i]` where `lo ≤ u + w ≤ hi` (bounds included, the one-sided derivative from
    /// inside the box), 0 strictly outside.
    fn actuate_vjp(&self, u: &[f32; NU], w: &[f32; NU], d_applied: &[f32; NU]) -> [f32; NU] {
        let (lo, hi) = self.control_bounds();
        core::array::from_fn(|i| {
            let v = u[i] + w[i];
            if v >= lo[i] && v <= hi[i] {
                d_applied[i]
            } else {
                0.0
            }
        })
    }

    /// One step `x' = f(x, u)` under the applied control `u` (see [`Dynamics::actuate`]).
    fn step(&self, x: &[f32; NX], u: &[f32; NU]) -> [f32; NX];

    /// VJP of [`Dynamics::step`] at `(x, u)`: given `dx_next = ∂L/∂x'`, returns
    /// `(∂L/∂x, ∂L/∂u)`. Recomputes the forward pass; no tape needed.
    fn step_vjp(&self, x: &[f32; NX], u: &[f32; NU], dx_next: &[f32; NX])
    -> ([f32; NX], [f32; NU]);

    /// Whether `x` is finite and inside the valid state set.
    fn check_state(&self, x: &[f32; NX]) -> Result<(), StateError>;
}

/// Clamp with comparisons only (no panics for any input; NaN `v` stays NaN).
#[inline]
pub(crate) fn clamp(v: f32, lo: f32, hi: f32) -> f32 {
    if v < lo {
        lo
    } else if v > hi {
        hi
    } else {
        v
    }
}

/// Why a state was rejected by [`Dynamics::check_state`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum StateError {
    /// Component `index` is NaN or infinite.
    NotFinite {
        /// State component.
        index: usize,
    },
    /// Component `index` is below the smallest valid value `min`.
    BelowMin {
        /// State component.
        index: usize,
        /// Its value.
        value: f32,
        /// The smallest accepted value (tolerance included).
        min: f32,
    },
    /// Component `index` is above the largest valid value `max`.
    AboveMax {
        /// State component.
        index: usize,
        /// Its value.
        value: f32,
        /// The largest accepted value (tolerance included).
        max: f32,
    },
}

impl fmt::Display for StateError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            StateError::NotFinite { index } => write!(f, "state[{index}] is not finite"),
            StateError::BelowMin { index, value, min } => {
                write!(f, "state[{index}] = {value} is below the minimum {min}")
            }
            StateError::AboveMax { index, value, max } => {
                write!(f, "state[{index}] = {value} is above the maximum {max}")
            }
        }
    }
}

impl core::error::Error for StateError {}

/// Why a set of dynamics parameters was rejected (e.g. by [`Bicycle::check`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum ParamError {
    /// The named parameter is NaN or infinite.
    NotFinite {
        /// Parameter name.
        field: &'static str,
    },
    /// The named length or period is not strictly positive.
    NotPositive {
        /// Parameter name.
        field: &'static str,
    },
    /// The named range has `lo > hi`.
    EmptyRange {
        /// Parameter name.
        field: &'static str,
    },
    /// The named value leaves the domain where the model is defined (or where its arithmetic
    /// stays finite: see [`Bicycle::LIMIT`]).
    OutOfDomain {
        /// Parameter name.
        field: &'static str,
    },
    /// The named standard deviation is negative.
    NegativeStd {
        /// Parameter name.
        field: &'static str,
    },
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            ParamError::NotFinite { field } => write!(f, "{field} is not finite"),
            ParamError::NotPositive { field } => write!(f, "{field} must be > 0"),
            ParamError::EmptyRange { field } => write!(f, "{field}: lower bound above upper"),
            ParamError::OutOfDomain { field } => write!(f, "{field} outside the model's domain"),
            ParamError::NegativeStd { field } => write!(f, "{field} must be >= 0"),
        }
    }
}

impl core::error::Error for ParamError {}
