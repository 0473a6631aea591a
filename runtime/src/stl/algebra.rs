//! The two min/max algebras the evaluator is generic over: exact, and log-sum-exp at temperature
//! β. Every aggregation in the engine is a chain of binary `join`s, so one code path serves both.

/// An associative, commutative binary aggregation with an identity element.
pub(crate) trait Agg: Copy {
    /// The identity: `join(ID, x) = x` (−∞ for max, +∞ for min).
    const ID: f32;
    /// Combines two values.
    fn join(self, a: f32, b: f32) -> f32;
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

/// Temperature β and its inverse (both finite and positive).
#[derive(Clone, Copy)]
pub(crate) struct Smooth {
    beta: f32,
    inv: f32,
}

impl Smooth {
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
        hi + libm::log1pf(libm::expf(self.beta * (lo - hi))) * self.inv
    }

    /// `(∂/∂a, ∂/∂b)` of `max_β(a, b)`: the softmax weights `1/(1+e)`, `e/(1+e)` with
    /// `e = exp(−β|a − b|)`, both zero when the value is infinite.
    #[inline(always)]
    fn lae_weights(self, a: f32, b: f32) -> (f32, f32) {
        let (hi, lo) = if a >= b { (a, b) } else { (b, a) };
        if hi.is_infinite() {
            return (0.0, 0.0);
        }
        let e = libm::expf(self.beta * (lo - hi));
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
}

impl Agg for SMin {
    const ID: f32 = f32::INFINITY;
    #[inline(always)]
    fn join(self, a: f32, b: f32) -> f32 {
        -self.0.lae(-a, -b)
    }
}

/// A smooth aggregation: also gives the partial derivatives of `join`.
pub(crate) trait SmoothAgg: Agg {
    /// `(∂join/∂a, ∂join/∂b)`, each in `[0, 1]`; zero when `join(a, b)` is infinite.
    fn weights(self, a: f32, b: f32) -> (f32, f32);
}

impl SmoothAgg for SMax {
    #[inline(always)]
    fn weights(self, a: f32, b: f32) -> (f32, f32) {
        self.0.lae_weights(a, b)
    }
}

impl SmoothAgg for SMin {
    #[inline(always)]
    fn weights(self, a: f32, b: f32) -> (f32, f32) {
        self.0.lae_weights(-a, -b)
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
