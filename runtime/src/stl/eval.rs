//! Robustness evaluation and its gradient: the public entry points, argument checks and the
//! caller-owned workspace. The algorithms live in `forward`, `window`, `until`, `chain` and
//! `backward`; the semantics are documented on [`crate::stl`].

use super::algebra::{Exact, Smooth};
use super::backward::backward;
use super::chain::walk;
use super::formula::{Formula, FormulaError, NodeId};
use super::forward::forward;
use super::until::{BACKWARD_ROWS, FORWARD_ROWS};
use core::fmt;

/// How min and max are computed.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Mode {
    /// True min/max; the gradient is the subgradient with "first wins" ties.
    Exact,
    /// Log-sum-exp at temperature `beta > 0`: `max_β(x) = log Σ exp(β x) / β`.
    Smooth {
        /// Temperature; larger is closer to exact.
        beta: f32,
    },
}

impl Mode {
    /// Smallest smooth temperature a configuration may carry: `max_β` of `k` values exceeds
    /// their max by up to `ln(k)/β`, so values stay within about `1e7` of the exact ones.
    pub const MIN_BETA: f32 = 1e-6;
    /// Largest smooth temperature a configuration may carry (above it the smooth semantics are
    /// the exact ones in `f32` for any two values more than `1e-4` apart).
    pub const MAX_BETA: f32 = 1e6;

    /// Whether a configuration may carry this mode: exact, or smooth with `β` in
    /// [`Mode::MIN_BETA`]`..=`[`Mode::MAX_BETA`].
    pub fn supported(&self) -> bool {
        match *self {
            Mode::Exact => true,
            Mode::Smooth { beta } => (Self::MIN_BETA..=Self::MAX_BETA).contains(&beta),
        }
    }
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
        if n == 0 || !data.len().is_multiple_of(n) {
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
    /// The output buffer of [`Formula::explain`] is shorter than the chain.
    OutputTooSmall,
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
            StlError::OutputTooSmall => f.write_str("explain output buffer too short"),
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

/// Rows of `n` floats of algorithm scratch that every evaluation needs beside the traces.
const SCRATCH_ROWS: usize = BACKWARD_ROWS;
// The sizes stated in the docs of `workspace_floats`.
const _: () = assert!(SCRATCH_ROWS == 12 && FORWARD_ROWS == 5);

/// `f32` workspace elements that suffice for every evaluation of a formula of `nodes` nodes on
/// `n` samples: `(2 · nodes + 12) · n` (node traces, their adjoints, algorithm scratch).
/// [`Formula::robustness`], [`Formula::trace`], [`Formula::explain`] and the exact-mode
/// [`Formula::gradient`] need only `(nodes + 5) · n`.
pub const fn workspace_floats(nodes: usize, n: usize) -> usize {
    nodes
        .saturating_mul(2)
        .saturating_add(SCRATCH_ROWS)
        .saturating_mul(n)
}

/// `u32` workspace elements needed for a formula of `nodes` nodes on `n` samples. The current
/// algorithms need none (this returns 0, so an empty slice will do); size with this function so
/// callers keep working if a future algorithm needs some.
pub const fn workspace_indices(nodes: usize, n: usize) -> usize {
    let _ = (nodes, n);
    0
}

/// Caller-owned scratch for one evaluation (sizes from [`workspace_floats`],
/// [`workspace_indices`]); see also [`StlScratch`] for a fixed-size owned one.
pub struct Workspace<'a> {
    main: &'a mut [f32],
    // Scratch rows kept apart from the traces (only for `StlScratch`); empty otherwise.
    extra: &'a mut [f32],
    // Reserved: no algorithm needs indices yet.
    #[allow(dead_code)]
    indices: &'a mut [u32],
}

/// The workspace split for one evaluation.
struct Parts<'w> {
    traces: &'w mut [f32],
    adj: &'w mut [f32],
    scratch: &'w mut [f32],
}

impl<'a> Workspace<'a> {
    /// Wraps caller-owned buffers (sizes from [`workspace_floats`], [`workspace_indices`]).
    pub fn new(floats: &'a mut [f32], indices: &'a mut [u32]) -> Self {
        Workspace {
            main: floats,
            extra: Default::default(),
            indices,
        }
    }

    /// Traces (`nodes · n`), adjoints (`nodes · n` when `adjoints`, else empty) and scratch.
    fn parts(&mut self, nodes: usize, n: usize, adjoints: bool) -> Result<Parts<'_>, StlError> {
        let too_small = StlError::WorkspaceTooSmall;
        let t = nodes.checked_mul(n).ok_or(too_small)?;
        let a = if adjoints { t } else { 0 };
        let rows = if adjoints {
            BACKWARD_ROWS
        } else {
            FORWARD_ROWS
        };
        let s = rows.checked_mul(n).ok_or(too_small)?;
        let ta = t.checked_add(a).ok_or(too_small)?;
        let all = ta.checked_add(s).ok_or(too_small)?;
        let (head, scratch) = if self.main.len() >= all {
            self.main.split_at_mut(ta)
        } else if self.main.len() >= ta && self.extra.len() >= s {
            (&mut self.main[..], &mut self.extra[..])
        } else {
            return Err(too_small);
        };
        let (traces, rest) = head.split_at_mut(t);
        Ok(Parts {
            traces,
            adj: &mut rest[..a],
            scratch: &mut scratch[..s],
        })
    }
}

/// An owned workspace for any formula of at most `CAP` nodes on at most `N` samples, with a
/// `const` constructor so firmware can place it in a `static`.
///
/// ```
/// use tfstl::stl::{Cmp, Formula, Interval, Mode, Signals, StlScratch};
/// static mut _SCRATCH: StlScratch<8, 64> = StlScratch::new(); // placeable in a static
/// let mut f = Formula::<8>::new();
/// let p = f.pred(0, Cmp::Gt, 0.5)?;
/// f.eventually(Interval::ALL, p)?;
/// let mut scratch = StlScratch::<8, 64>::new();
/// let x = [0.0, 1.0, 0.25];
/// let rho = f.robustness(Signals::new(&x, 3)?, Mode::Exact, &mut scratch.workspace())?;
/// assert_eq!(rho, 0.5);
/// # Ok::<(), Box<dyn core::error::Error>>(())
/// ```
#[derive(Clone)]
pub struct StlScratch<const CAP: usize, const N: usize> {
    traces: [[[f32; N]; CAP]; 2],
    rows: [[f32; N]; SCRATCH_ROWS],
}

impl<const CAP: usize, const N: usize> StlScratch<CAP, N> {
    /// A zeroed scratch.
    pub const fn new() -> Self {
        StlScratch {
            traces: [[[0.0; N]; CAP]; 2],
            rows: [[0.0; N]; SCRATCH_ROWS],
        }
    }

    /// A workspace over this scratch.
    pub fn workspace(&mut self) -> Workspace<'_> {
        Workspace {
            main: self.traces.as_flattened_mut().as_flattened_mut(),
            extra: self.rows.as_flattened_mut(),
            indices: Default::default(),
        }
    }
}

/// `size_of::<StlScratch<cap, n>>()`: `(2 · cap + 12) · n` floats.
pub const fn stl_scratch_bytes(cap: usize, n: usize) -> usize {
    use crate::footprint::{floats, mul};
    floats(mul(mul(2, cap).saturating_add(SCRATCH_ROWS), n))
}

impl<const CAP: usize, const N: usize> Default for StlScratch<CAP, N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const CAP: usize> Formula<CAP> {
    /// Checks the formula, the signals and the mode; returns `(nodes, n)`.
    fn prepare(&self, s: &Signals<'_>, mode: Mode) -> Result<(usize, usize), StlError> {
        self.check()?;
        if self.max_signal().is_some_and(|m| m as usize >= s.count()) {
            return Err(StlError::SignalOutOfRange);
        }
        if let Mode::Smooth { beta } = mode {
            Smooth::new(beta).ok_or(StlError::BadTemperature)?;
        }
        if u32::try_from(s.len()).is_err() {
            return Err(StlError::LengthMismatch);
        }
        Ok((self.len(), s.len()))
    }

    /// Runs the forward pass into `traces`.
    fn run(
        &self,
        s: Signals<'_>,
        mode: Mode,
        traces: &mut [f32],
        scratch: &mut [f32],
    ) -> Result<(), StlError> {
        match mode {
            Mode::Exact => forward(self.nodes(), Exact, s, traces, scratch),
            Mode::Smooth { beta } => {
                let sm = Smooth::new(beta).ok_or(StlError::BadTemperature)?;
                forward(self.nodes(), sm, s, traces, scratch)
            }
        }
    }

    /// ρ(0).
    pub fn robustness(
        &self,
        s: Signals<'_>,
        mode: Mode,
        ws: &mut Workspace<'_>,
    ) -> Result<f32, StlError> {
        let (nodes, n) = self.prepare(&s, mode)?;
        let p = ws.parts(nodes, n, false)?;
        self.run(s, mode, p.traces, p.scratch)?;
        Ok(p.traces[(nodes - 1) * n])
    }

    /// ρ(t) for t = 0..n−1 into `out` (length n).
    pub fn trace(
        &self,
        s: Signals<'_>,
        mode: Mode,
        ws: &mut Workspace<'_>,
        out: &mut [f32],
    ) -> Result<(), StlError> {
        let (nodes, n) = self.prepare(&s, mode)?;
        if out.len() != n {
            return Err(StlError::LengthMismatch);
        }
        let p = ws.parts(nodes, n, false)?;
        self.run(s, mode, p.traces, p.scratch)?;
        out.copy_from_slice(&p.traces[(nodes - 1) * n..]);
        Ok(())
    }

    /// ρ(0), and ∂ρ(0)/∂(every sample) into `grad` (same layout and length as the signals;
    /// overwritten). Exact mode gives the "first wins" subgradient (`±1` at the one sample that
    /// decides ρ(0), or all zeros when an empty window does); smooth mode the analytic gradient.
    pub fn gradient(
        &self,
        s: Signals<'_>,
        mode: Mode,
        ws: &mut Workspace<'_>,
        grad: &mut [f32],
    ) -> Result<f32, StlError> {
        let (nodes, n) = self.prepare(&s, mode)?;
        if grad.len() != s.data().len() {
            return Err(StlError::LengthMismatch);
        }
        let smooth = match mode {
            Mode::Exact => None,
            Mode::Smooth { beta } => Some(Smooth::new(beta).ok_or(StlError::BadTemperature)?),
        };
        let p = ws.parts(nodes, n, smooth.is_some())?;
        self.run(s, mode, p.traces, p.scratch)?;
        let rho = p.traces[(nodes - 1) * n];
        match smooth {
            Some(sm) => backward(self.nodes(), sm, n, p.traces, p.adj, grad, p.scratch)?,
            None => {
                grad.fill(0.0);
                if let Some((i, sign)) = walk(self.nodes(), p.traces, n, |_| Ok(()))? {
                    grad[i] = sign;
                }
            }
        }
        Ok(rho)
    }

    /// The exact-mode chain deciding ρ(0), root first, into `out`; returns its length (at most
    /// [`Formula::depth`]). The last step is a predicate at a sample, unless an empty window
    /// decided ρ(0); then it is that temporal node.
    pub fn explain(
        &self,
        s: Signals<'_>,
        ws: &mut Workspace<'_>,
        out: &mut [Step],
    ) -> Result<usize, StlError> {
        let (nodes, n) = self.prepare(&s, Mode::Exact)?;
        let p = ws.parts(nodes, n, false)?;
        self.run(s, Mode::Exact, p.traces, p.scratch)?;
        let mut len = 0;
        walk(self.nodes(), p.traces, n, |step| {
            *out.get_mut(len).ok_or(StlError::OutputTooSmall)? = step;
            len += 1;
            Ok(())
        })?;
        Ok(len)
    }
}
