//! The trajectory-feedback policy π_θ: LSTM over the standardised visited states, and a head
//! `u = mid + half · tanh(W h + b)` that maps the LSTM output into the control box.

use crate::nn::{Dense, DenseParams, Lstm};
use core::fmt;

/// Per-component standardisation `(x − mean) / std` of the LSTM input.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Standardise<const NX: usize> {
    /// Mean of each state component.
    pub mean: [f32; NX],
    /// Standard deviation of each state component (> 0).
    pub std: [f32; NX],
}

impl<const NX: usize> Standardise<NX> {
    /// Largest magnitude of a mean or std a model configuration may carry: every state within
    /// [`crate::dynamics::Bicycle::LIMIT`] then standardises to a finite input.
    pub const LIMIT: f32 = 1e6;
    /// Smallest std a model configuration may carry.
    pub const MIN_STD: f32 = 1e-6;

    /// The identity map.
    pub const IDENTITY: Self = Standardise {
        mean: [0.0; NX],
        std: [1.0; NX],
    };

    /// `(x − mean) / std`.
    #[inline]
    pub fn apply(&self, x: &[f32; NX]) -> [f32; NX] {
        core::array::from_fn(|i| (x[i] - self.mean[i]) / self.std[i])
    }

    /// Chain rule through [`Standardise::apply`]: `dx += dz / std`.
    #[inline]
    pub fn vjp_acc(&self, dz: &[f32; NX], dx: &mut [f32; NX]) {
        for i in 0..NX {
            dx[i] += dz[i] / self.std[i];
        }
    }

    /// Checks every mean is finite and every std finite and positive.
    pub fn check(&self) -> Result<(), PolicyError> {
        let ok = self.mean.iter().all(|m| m.is_finite())
            && self.std.iter().all(|s| s.is_finite() && *s > 0.0);
        if ok {
            Ok(())
        } else {
            Err(PolicyError::BadStandardisation)
        }
    }
}

/// Why a policy configuration was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum PolicyError {
    /// A standardisation mean is not finite or a std not finite and positive.
    BadStandardisation,
    /// A control bound is not finite, `lo > hi`, or the box's width or midpoint overflows.
    BadControlBox,
}

impl fmt::Display for PolicyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            PolicyError::BadStandardisation => "standardisation needs finite means and std > 0",
            PolicyError::BadControlBox => "control bounds must be finite with lo <= hi",
        })
    }
}

impl core::error::Error for PolicyError {}

/// The read-only policy: LSTM `NX → NH`, initial head `NH → NU`, input standardisation and the
/// control box the head's tanh is scaled into.
#[derive(Clone, Copy, Debug)]
pub struct Policy<'a, const NX: usize, const NU: usize, const NH: usize> {
    /// The LSTM cell.
    pub lstm: Lstm<'a, NX, NH>,
    /// The head as trained (adaptation works on a copy in RAM).
    pub head: Dense<'a, NH, NU>,
    /// Standardisation of the LSTM input.
    pub input: Standardise<NX>,
    /// Lower control bounds.
    pub u_lo: [f32; NU],
    /// Upper control bounds.
    pub u_hi: [f32; NU],
}

/// A head output: the control and the tanh values it came from (kept for the VJP).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeadOut<const NU: usize> {
    /// `mid + half · th`.
    pub u: [f32; NU],
    /// `tanh(W h + b)`.
    pub th: [f32; NU],
}

impl<const NX: usize, const NU: usize, const NH: usize> Policy<'_, NX, NU, NH> {
    /// Checks the standardisation and the control box (finite bounds, `lo ≤ hi`, and a
    /// finite width and midpoint, so that [`Policy::control`] is finite whenever the head's
    /// output is not NaN: `tanh` takes an infinite one to ±1).
    pub fn check(&self) -> Result<(), PolicyError> {
        self.input.check()?;
        let ok = (0..NU).all(|i| {
            let (lo, hi) = (self.u_lo[i], self.u_hi[i]);
            lo <= hi && (hi - lo).is_finite() && (hi + lo).is_finite()
        });
        if ok {
            Ok(())
        } else {
            Err(PolicyError::BadControlBox)
        }
    }

    /// The control for LSTM output `h` under head `head`.
    #[inline]
    pub fn control(&self, head: Dense<'_, NH, NU>, h: &[f32; NH]) -> HeadOut<NU> {
        let mut z = [0.0; NU];
        head.forward(h, &mut z);
        let th = z.map(crate::nn::act::tanh);
        let u = core::array::from_fn(|i| {
            let mid = 0.5 * (self.u_lo[i] + self.u_hi[i]);
            let half = 0.5 * (self.u_hi[i] - self.u_lo[i]);
            mid + half * th[i]
        });
        HeadOut { u, th }
    }

    /// Reverse mode through [`Policy::control`]: given the control adjoint `du`, adds the
    /// adjoint of `h` into `dh` and accumulates head gradients into `grad` (if given).
    #[inline]
    pub fn control_vjp(
        &self,
        head: Dense<'_, NH, NU>,
        h: &[f32; NH],
        out: &HeadOut<NU>,
        du: &[f32; NU],
        dh: &mut [f32; NH],
        grad: Option<&mut DenseParams<NH, NU>>,
    ) {
        let dz = self.head_adjoint(out, du);
        let mut dhh = [0.0; NH];
        head.vjp(h, &dz, Some(&mut dhh), grad);
        for j in 0..NH {
            dh[j] += dhh[j];
        }
    }

    /// The head-gradient part of [`Policy::control_vjp`] alone (the same bits in `grad`).
    #[inline]
    pub fn control_grad(
        &self,
        head: Dense<'_, NH, NU>,
        h: &[f32; NH],
        out: &HeadOut<NU>,
        du: &[f32; NU],
        grad: &mut DenseParams<NH, NU>,
    ) {
        head.vjp(h, &self.head_adjoint(out, du), None, Some(grad));
    }

    /// The adjoint of the head's output from that of the control.
    #[inline]
    fn head_adjoint(&self, out: &HeadOut<NU>, du: &[f32; NU]) -> [f32; NU] {
        core::array::from_fn(|i| {
            let half = 0.5 * (self.u_hi[i] - self.u_lo[i]);
            du[i] * half * (1.0 - out.th[i] * out.th[i])
        })
    }
}
