//! Robustness of a whole trajectory: states → signals (through the signal maps) → ρ(0), and the
//! reverse path ∂ρ(0)/∂(every state).
//!
//! The trajectory the spec judges is the observed history `x_0 ..= x_t` followed by the
//! predicted states `x̂_1 ..= x̂_K` of a rollout from `x_t`.

use crate::footprint::{Shape, floats, mul, record};
use crate::stl::{
    Formula, Mode, SignalError, SignalSet, Signals, StlError, StlScratch, stl_scratch_bytes,
};
use core::fmt;

/// Why a trajectory could not be judged.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum RobustnessError {
    /// History plus prediction is empty or longer than the buffers (`N` states).
    BadLength,
    /// A signal map failed (component out of range).
    Signal(SignalError),
    /// The STL evaluation failed.
    Stl(StlError),
}

impl fmt::Display for RobustnessError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RobustnessError::BadLength => f.write_str("trajectory is empty or too long"),
            RobustnessError::Signal(e) => write!(f, "signal map: {e}"),
            RobustnessError::Stl(e) => write!(f, "STL: {e}"),
        }
    }
}

impl core::error::Error for RobustnessError {}

impl From<SignalError> for RobustnessError {
    fn from(e: SignalError) -> Self {
        RobustnessError::Signal(e)
    }
}

impl From<StlError> for RobustnessError {
    fn from(e: StlError) -> Self {
        RobustnessError::Stl(e)
    }
}

/// Caller-owned buffers for judging trajectories of up to `N` states with `NS` signals and a
/// formula of up to `CAP` nodes.
///
/// The trajectory itself is not copied: the signals are evaluated on the history and the
/// prediction where they lie (`NX` only types the states).
#[derive(Clone)]
pub struct TrajectoryBuffers<const NX: usize, const N: usize, const NS: usize, const CAP: usize> {
    sig: [[f32; N]; NS],
    dsig: [[f32; N]; NS],
    stl: StlScratch<CAP, N>,
    _states: core::marker::PhantomData<[f32; NX]>,
}

impl<const NX: usize, const N: usize, const NS: usize, const CAP: usize>
    TrajectoryBuffers<NX, N, NS, CAP>
{
    /// Zeroed buffers (usable in a `static`).
    pub const fn new() -> Self {
        TrajectoryBuffers {
            sig: [[0.0; N]; NS],
            dsig: [[0.0; N]; NS],
            stl: StlScratch::new(),
            _states: core::marker::PhantomData,
        }
    }

    /// Evaluates the signals on `history ⧺ predicted`; returns the length `n`.
    fn load(
        &mut self,
        signals: &SignalSet<NS>,
        history: &[[f32; NX]],
        predicted: &[[f32; NX]],
    ) -> Result<usize, RobustnessError> {
        let n = history.len() + predicted.len();
        if n == 0 || n > N || signals.len() > NS {
            return Err(RobustnessError::BadLength);
        }
        let sig = &mut self.sig.as_flattened_mut()[..signals.len() * n];
        for (t, x) in history.iter().chain(predicted).enumerate() {
            signals.eval_at(x, t, n, sig)?;
        }
        Ok(n)
    }
}

/// `size_of::<TrajectoryBuffers<NX, N, NS, CAP>>()` for `shape`'s `n, ns, cap`.
pub const fn trajectory_buffers_bytes(shape: &Shape) -> usize {
    record(
        &[
            floats(mul(mul(2, shape.n), shape.ns)),
            stl_scratch_bytes(shape.cap, shape.n),
        ],
        4,
    )
}

impl<const NX: usize, const N: usize, const NS: usize, const CAP: usize> Default
    for TrajectoryBuffers<NX, N, NS, CAP>
{
    fn default() -> Self {
        Self::new()
    }
}

/// ρ(0) of `history ⧺ predicted`.
pub fn robustness<const NX: usize, const N: usize, const NS: usize, const CAP: usize>(
    formula: &Formula<CAP>,
    signals: &SignalSet<NS>,
    history: &[[f32; NX]],
    predicted: &[[f32; NX]],
    mode: Mode,
    buf: &mut TrajectoryBuffers<NX, N, NS, CAP>,
) -> Result<f32, RobustnessError> {
    let n = buf.load(signals, history, predicted)?;
    let ns = signals.len();
    let s = Signals::new(&buf.sig.as_flattened()[..ns * n], n)?;
    Ok(formula.robustness(s, mode, &mut buf.stl.workspace())?)
}

/// ρ(0) of `history ⧺ predicted`, adding `scale · ∂ρ(0)/∂x̂_k` into `gx[k]` for the predicted
/// states (`gx.len() == predicted.len() + 1`; `gx[0]`, the last history state, is left alone).
pub fn robustness_grad<const NX: usize, const N: usize, const NS: usize, const CAP: usize>(
    formula: &Formula<CAP>,
    signals: &SignalSet<NS>,
    history: &[[f32; NX]],
    predicted: &[[f32; NX]],
    mode: Mode,
    scale: f32,
    buf: &mut TrajectoryBuffers<NX, N, NS, CAP>,
    gx: &mut [[f32; NX]],
) -> Result<f32, RobustnessError> {
    if gx.len() != predicted.len() + 1 {
        return Err(RobustnessError::BadLength);
    }
    let n = buf.load(signals, history, predicted)?;
    let ns = signals.len();
    let s = Signals::new(&buf.sig.as_flattened()[..ns * n], n)?;
    let dsig = &mut buf.dsig.as_flattened_mut()[..ns * n];
    let rho = formula.gradient(s, mode, &mut buf.stl.workspace(), dsig)?;
    let h = history.len();
    for (k, (x, g)) in predicted.iter().zip(&mut gx[1..]).enumerate() {
        let mut d = [0.0; NX];
        signals.vjp_at(x, dsig, h + k, n, &mut d)?;
        for i in 0..NX {
            g[i] += scale * d[i];
        }
    }
    Ok(rho)
}
