//! Robustness evaluation and its gradient (API surface; the engine fills the bodies).

use super::formula::{Formula, FormulaError, NodeId};
use core::fmt;

/// How min and max are computed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Mode {
    /// True min/max; the gradient is the subgradient with "first wins" ties.
    Exact,
    /// Log-sum-exp at temperature `beta > 0`: `max_β(x) = log Σ exp(β x) / β`.
    Smooth {
        /// Temperature; larger is closer to exact.
        beta: f32,
    },
}

/// A signal matrix laid out `[signal][t]`: `data[i * n + t]` is signal `i` at sample `t`.
#[derive(Clone, Copy, Debug)]
pub struct Signals<'a> {
    data: &'a [f32],
    n: usize,
}

impl<'a> Signals<'a> {
    /// Wraps `data` holding `data.len() / n` signals of `n ≥ 1` samples each.
    pub fn new(data: &'a [f32], n: usize) -> Result<Self, StlError> {
        if n == 0 || data.len() % n != 0 {
            return Err(StlError::LengthMismatch);
        }
        Ok(Signals { data, n })
    }

    /// Samples per signal.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Always false: a signal matrix has at least one sample.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Number of signals.
    pub fn count(&self) -> usize {
        self.data.len() / self.n
    }

    /// Samples of signal `i`.
    pub fn signal(&self, i: usize) -> Option<&'a [f32]> {
        self.data.get(i * self.n..(i + 1) * self.n)
    }

    /// The whole matrix.
    pub fn data(&self) -> &'a [f32] {
        self.data
    }
}

/// Why an evaluation failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum StlError {
    /// The formula is malformed.
    Formula(FormulaError),
    /// A predicate reads a signal the matrix does not have.
    SignalOutOfRange,
    /// Buffer lengths do not match the signal matrix.
    LengthMismatch,
    /// The workspace is smaller than [`workspace_floats`] / [`workspace_indices`] require.
    WorkspaceTooSmall,
    /// A smooth-mode temperature that is not finite and positive.
    BadTemperature,
    /// A signal sample is NaN.
    NanSignal,
}

impl fmt::Display for StlError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StlError::Formula(e) => write!(f, "bad formula: {e}"),
            StlError::SignalOutOfRange => f.write_str("a predicate reads a missing signal"),
            StlError::LengthMismatch => f.write_str("buffer lengths do not match the signals"),
            StlError::WorkspaceTooSmall => f.write_str("STL workspace too small"),
            StlError::BadTemperature => f.write_str("smooth temperature must be finite and > 0"),
            StlError::NanSignal => f.write_str("a signal sample is NaN"),
        }
    }
}

impl core::error::Error for StlError {}

impl From<FormulaError> for StlError {
    fn from(e: FormulaError) -> Self {
        StlError::Formula(e)
    }
}

/// One link of the chain that decides ρ(0) in exact mode: node `node` evaluated at sample `t`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Step {
    /// The node.
    pub node: NodeId,
    /// The sample at which it is evaluated.
    pub t: u32,
}

/// `f32` workspace elements needed for a formula of `nodes` nodes on `n` samples.
pub const fn workspace_floats(nodes: usize, n: usize) -> usize {
    todo_len(nodes, n)
}

/// `u32` workspace elements needed for a formula of `nodes` nodes on `n` samples.
pub const fn workspace_indices(nodes: usize, n: usize) -> usize {
    todo_len(nodes, n)
}

const fn todo_len(nodes: usize, n: usize) -> usize {
    nodes * n
}

/// Caller-owned scratch for one evaluation.
pub struct Workspace<'a> {
    #[allow(dead_code)]
    floats: &'a mut [f32],
    #[allow(dead_code)]
    indices: &'a mut [u32],
}

impl<'a> Workspace<'a> {
    /// Wraps caller-owned buffers (sizes from [`workspace_floats`], [`workspace_indices`]).
    pub fn new(floats: &'a mut [f32], indices: &'a mut [u32]) -> Self {
        Workspace { floats, indices }
    }
}

impl<const CAP: usize> Formula<CAP> {
    /// ρ(0).
    pub fn robustness(
        &self,
        _s: Signals<'_>,
        _mode: Mode,
        _ws: &mut Workspace<'_>,
    ) -> Result<f32, StlError> {
        todo!()
    }

    /// ρ(t) for t = 0..n−1 into `out` (length n).
    pub fn trace(
        &self,
        _s: Signals<'_>,
        _mode: Mode,
        _ws: &mut Workspace<'_>,
        _out: &mut [f32],
    ) -> Result<(), StlError> {
        todo!()
    }

    /// ρ(0), and ∂ρ(0)/∂(every sample) into `grad` (same layout and length as the signals;
    /// overwritten).
    pub fn gradient(
        &self,
        _s: Signals<'_>,
        _mode: Mode,
        _ws: &mut Workspace<'_>,
        _grad: &mut [f32],
    ) -> Result<f32, StlError> {
        todo!()
    }

    /// The exact-mode chain deciding ρ(0), root first, into `out`; returns its length. The
    /// last step is a predicate at a sample, unless an empty window decided ρ(0).
    pub fn explain(
        &self,
        _s: Signals<'_>,
        _ws: &mut Workspace<'_>,
        _out: &mut [Step],
    ) -> Result<usize, StlError> {
        todo!()
    }
}
