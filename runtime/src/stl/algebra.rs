//! The two min/max algebras the evaluator is generic over: exact, and log-sum-exp at temperature
//! β. Every aggregation in the engine is a chain of binary `join`s, so one code path serves both.

use super::{lse, until, window};

/// An associative, commutative binary aggregation with an identity element.
pub(crate) trait Agg: Copy {
    /// The identity: `join(ID, x) = x` (−∞ for max, +∞ for min).
    const ID: f32;
    /// Combines two values.
    fn join(self, a: f32, b: f32) -> f32;

    /// `y[i] = join x[i ..= n − 1]`.
    fn suffix(self, x: &[f32], y: &mut [f32]) {
        window::vh_suffix(self, x, y);
    }

    /// `y[i] = join x[i ..= min(i + w − 1, n − 1)]`, `w ≥ 1`; `rows` holds
    /// [`window::WINDOW_ROWS`] rows of `n`.
    fn sliding(self, x: &[f32], y: &mut [f32], rows: &mut [f32], w: usize) {
        window::vh_sliding(self, x, y, rows, w);
    }
}

/// A pair of aggregations: the max and min of one algebra.
pub(crate) trait Algebra: Copy {
    /// Its max.
    type Max: Agg;
    /// Its min.
    type Min: Agg;
    /// Its max.
    fn max(self) -> Self::Max;
    /// Its min.
    fn min(self) -> Self::Min;

    /// The unbounded until from every `s`: `r[s] = min(φ[s], max(ψ[s], r[s + 1]))`, `r[n] = −∞`.
    fn unbounded_until(self, phi: &[f32], psi: &[f32], r: &mut [f32]) {
        until::unbounded(self, phi, psi, r);
    }
}

/// Exact max; ties return the left operand.
#[derive(Clone, Copy)]
pub(crate) struct Max;

/// Exact min; ties return the left operand.
#[derive(Clone, Copy)]
pub(crate) struct Min;

impl Agg for Max {
    const ID: f32 = f32::NEG_INFINITY;
    #[inline(always)]
    fn join(self, a: f32, b: f32) -> f32 {
        if a >= b { a } else { b }
    }
}

impl Agg for Min {
    const ID: f32 = f32::INFINITY;
    #[inline(always)]
    fn join(self, a: f32, b: f32) -> f32 {
        if a <= b { a } else { b }
    }
}

/// Exact mode.
#[derive(Clone, Copy)]
pub(crate) struct Exact;

impl Algebra for Exact {
    type Max = Max;
    type Min = Min;
    fn max(self) -> Max {
        Max
    }
    fn min(self) -> Min {
        Min
    }
}

/// `exp(x)`, with results below the smallest normal `f32` flushed to 0 (they are far below the
/// rounding of anything they are added to, and subnormal arithmetic is very slow on x86).
#[inline(always)]
pub(crate) fn exp_flush(x: f32) -> f32 {
    let e = libm::expf(if x > -87.0 { x } else { -87.0 });
    if x > -87.0 { e } else { 0.0 }
}

/// Temperature β and its inverse (both finite and positive).
#[derive(Clone, Copy)]
pub(crate) struct Smooth {
    beta: f32,
    inv: f32,
}

impl Smooth {
    /// β.
    #[inline(always)]
    pub(crate) fn beta(self) -> f32 {
        self.beta
    }

    /// 1/β.
    #[inline(always)]
    pub(crate) fn inv(self) -> f32 {
        self.inv
    }

    /// `None` unless `beta` and `1/beta` are finite and positive.
    pub(crate) fn new(beta: f32) -> Option<Self> {
        let inv = 1.0 / beta;
        (beta > 0.0 && beta.is_finite() && inv.is_finite()).then_some(Smooth { beta, inv })
    }

    /// `max_β(a, b) = hi + ln(1 + exp(−β (hi − lo))) / β`, shifted by the larger operand so it
    /// never overflows; an infinite larger operand is returned as is (no `∞ − ∞`).
    #[inline(always)]
    fn lae(self, a: f32, b: f32) -> f32 {
        let (hi, lo) = if a >= b { (a, b) } else { (b, a) };
        if hi.is_infinite() {
            return hi;
        }
        hi + libm::log1pf(exp_flush(self.beta * (lo - hi))) * self.inv
    }

    /// `(∂/∂a, ∂/∂b)` of `max_β(a, b)`: the softmax weights `1/(1+e)`, `e/(1+e)` with
    /// `e = exp(−β|a − b|)`, both zero when the value is infinite.
    #[inline(always)]
    fn lae_weights(self, a: f32, b: f32) -> (f32, f32) {
        let (hi, lo) = if a >= b { (a, b) } else { (b, a) };
        if hi.is_infinite() {
            return (0.0, 0.0);
        }
        let e = exp_flush(self.beta * (lo - hi));
        let p = 1.0 / (1.0 + e);
        let q = e * p;
        if a >= b { (p, q) } else { (q, p) }
    }
}

/// Smooth max at temperature β.
#[derive(Clone, Copy)]
pub(crate) struct SMax(pub(crate) Smooth);

/// Smooth min at temperature β: `min_β(a, b) = −max_β(−a, −b)`.
#[derive(Clone, Copy)]
pub(crate) struct SMin(pub(crate) Smooth);

impl Agg for SMax {
    const ID: f32 = f32::NEG_INFINITY;
    #[inline(always)]
    fn join(self, a: f32, b: f32) -> f32 {
        self.0.lae(a, b)
    }
    fn suffix(self, x: &[f32], y: &mut [f32]) {
        lse::suffix(self.0, 1.0, x, y);
    }
    fn sliding(self, x: &[f32], y: &mut [f32], rows: &mut [f32], w: usize) {
        lse::sliding(self.0, 1.0, x, y, rows, w);
    }
}

impl Agg for SMin {
    const ID: f32 = f32::INFINITY;
    #[inline(always)]
    fn join(self, a: f32, b: f32) -> f32 {
        -self.0.lae(-a, -b)
    }
    fn suffix(self, x: &[f32], y: &mut [f32]) {
        lse::suffix(self.0, -1.0, x, y);
    }
    fn sliding(self, x: &[f32], y: &mut [f32], rows: &mut [f32], w: usize) {
        lse::sliding(self.0, -1.0, x, y, rows, w);
    }
}

/// A smooth aggregation: also gives derivatives.
pub(crate) trait SmoothAgg: Agg {
    /// `(∂join/∂a, ∂join/∂b)`, each in `[0, 1]`; zero when `join(a, b)` is infinite.
    fn weights(self, a: f32, b: f32) -> (f32, f32);

    /// Adds to `xbar` the derivative of `Σ_t obar[t] · out[t]` for the forward trace
    /// `out = window(self, x, a, w)`; `rows` holds 4 rows of `n`.
    fn window_vjp(
        self,
        x: &[f32],
        out: &[f32],
        a: usize,
        w: Option<usize>,
        obar: &[f32],
        xbar: &mut [f32],
        rows: &mut [f32],
    );
}

impl SmoothAgg for SMax {
    #[inline(always)]
    fn weights(self, a: f32, b: f32) -> (f32, f32) {
        self.0.lae_weights(a, b)
    }
    fn window_vjp(
        self,
        x: &[f32],
        out: &[f32],
        a: usize,
        w: Option<usize>,
        obar: &[f32],
        xbar: &mut [f32],
        rows: &mut [f32],
    ) {
        lse::window_vjp(self.0, 1.0, x, out, a, w, obar, xbar, rows);
    }
}

impl SmoothAgg for SMin {
    #[inline(always)]
    fn weights(self, a: f32, b: f32) -> (f32, f32) {
        self.0.lae_weights(-a, -b)
    }
    fn window_vjp(
        self,
        x: &[f32],
        out: &[f32],
        a: usize,
        w: Option<usize>,
        obar: &[f32],
        xbar: &mut [f32],
        rows: &mut [f32],
    ) {
        lse::window_vjp(self.0, -1.0, x, out, a, w, obar, xbar, rows);
    }
}

impl Algebra for Smooth {
    type Max = SMax;
    type Min = SMin;
    fn max(self) -> SMax {
        SMax(self)
    }
    fn min(self) -> SMin {
        SMin(self)
    }
    fn unbounded_until(self, phi: &[f32], psi: &[f32], r: &mut [f32]) {
        until::smooth_unbounded(self, phi, psi, r, None);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smooth_join_is_stable_and_bounded() {
        let s = Smooth::new(1e4).unwrap();
        let m = SMax(s);
        // Huge β·range does not overflow.
        assert_eq!(m.join(100.0, -100.0), 100.0);
        let v = m.join(1.0, 1.0);
        assert!((v - (1.0 + core::f32::consts::LN_2 / 1e4)).abs() < 1e-6);
        assert_eq!(m.join(f32::NEG_INFINITY, 3.0), 3.0);
        assert_eq!(
            m.join(f32::NEG_INFINITY, f32::NEG_INFINITY),
            f32::NEG_INFINITY
        );
        assert_eq!(m.join(f32::INFINITY, f32::INFINITY), f32::INFINITY);
        assert_eq!(
            SMin(s).join(f32::INFINITY, f32::NEG_INFINITY),
            f32::NEG_INFINITY
        );
        assert_eq!(m.weights(f32::NEG_INFINITY, 3.0), (0.0, 1.0));
        assert_eq!(m.weights(f32::INFINITY, 3.0), (0.0, 0.0));
        assert_eq!(m.weights(2.0, 2.0), (0.5, 0.5));
        assert!(Smooth::new(0.0).is_none());
        assert!(Smooth::new(f32::NAN).is_none());
        assert!(Smooth::new(1e-40).is_none());
    }
}
