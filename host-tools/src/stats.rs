//! Order statistics of samples, by one rule everywhere (tables, figures, training reports,
//! latency): the `p`-quantile of `n` sorted values is linear interpolation between the order
//! statistics around rank `p · (n − 1)` (NumPy's default, Hyndman and Fan's type 7). The
//! median is its `p = 0.5` (the mean of the two middle values of an even count), the minimum
//! its `p = 0`, the maximum its `p = 1`.

use serde::{Deserialize, Serialize};

/// `values` sorted ascending (NaN last, by [`f64::total_cmp`]).
pub fn sorted(values: impl IntoIterator<Item = f64>) -> Vec<f64> {
    let mut v: Vec<f64> = values.into_iter().collect();
    v.sort_by(f64::total_cmp);
    v
}

/// The `p`-quantile (`p ∈ [0, 1]`) of `sorted` values; `None` for none.
pub fn quantile(sorted: &[f64], p: f64) -> Option<f64> {
    let last = sorted.len().checked_sub(1)?;
    let r = p.clamp(0.0, 1.0) * last as f64;
    let i = (r.floor() as usize).min(last);
    let f = r - i as f64;
    Some(match sorted.get(i + 1) {
        Some(&b) => sorted[i] + f * (b - sorted[i]),
        None => sorted[i],
    })
}

/// The median of `sorted` values ([`quantile`] at 0.5); `None` for none.
pub fn median(sorted: &[f64]) -> Option<f64> {
    quantile(sorted, 0.5)
}

/// The mean; `None` for no values.
pub fn mean(values: &[f64]) -> Option<f64> {
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

/// Step-time percentiles of a sample.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Percentiles {
    /// Sample size.
    pub n: usize,
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Largest.
    pub max: f64,
}

impl Percentiles {
    /// Percentiles of `v` (sorted in place); `None` when empty.
    pub fn of(v: &mut [f64]) -> Option<Self> {
        v.sort_by(f64::total_cmp);
        let at = |p: f64| quantile(v, p);
        Some(Percentiles {
            n: v.len(),
            p50: at(0.5)?,
            p99: at(0.99)?,
            p999: at(0.999)?,
            max: at(1.0)?,
        })
    }
}

/// Probabilities of [`Quantiles`].
pub const PROBS: [f64; 9] = [0.0, 0.05, 0.1, 0.25, 0.5, 0.75, 0.9, 0.95, 1.0];

/// A distribution summary: count, mean, fraction > 0 and the [`quantile`]s at [`PROBS`].
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Quantiles {
    /// Number of values.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Fraction of values > 0.
    pub positive: f64,
    /// `[min, q05, q10, q25, median, q75, q90, q95, max]`.
    pub q: Vec<f64>,
}

impl Quantiles {
    /// Of `values` (NaN sorts last).
    pub fn of(values: &[f32]) -> Quantiles {
        let v = sorted(values.iter().map(|&x| f64::from(x)));
        let n = v.len();
        let Some(mean) = mean(&v) else {
            return Quantiles::default();
        };
        Quantiles {
            n,
            mean,
            positive: v.iter().filter(|&&x| x > 0.0).count() as f64 / n as f64,
            q: PROBS.iter().filter_map(|&p| quantile(&v, p)).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_interpolation_between_order_statistics() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(quantile(&v, 0.0), Some(1.0));
        assert_eq!(quantile(&v, 1.0), Some(100.0));
        // Rank 0.99 · 99 = 98.01: between 99 and 100.
        assert!((quantile(&v, 0.99).unwrap() - 99.01).abs() < 1e-9);
        // Rank 0.1 · 99 = 9.9: between 10 and 11 (NumPy: 10.9).
        assert!((quantile(&v, 0.1).unwrap() - 10.9).abs() < 1e-9);
        assert_eq!(quantile(&[], 0.5), None);
        assert_eq!(quantile(&[3.0], 0.7), Some(3.0));
        assert_eq!(median(&[1.0, 2.0, 10.0]), Some(2.0));
        assert_eq!(median(&[1.0, 2.0, 3.0, 10.0]), Some(2.5));
    }

    #[test]
    fn percentiles_and_quantiles_use_the_rule() {
        let mut v: Vec<f64> = (1..=1000).rev().map(f64::from).collect();
        let p = Percentiles::of(&mut v).unwrap();
        assert_eq!((p.n, p.p50, p.max), (1000, 500.5, 1000.0));
        assert!((p.p99 - 990.01).abs() < 1e-9 && (p.p999 - 999.001).abs() < 1e-9);
        assert_eq!(Percentiles::of(&mut []), None);
        let q = Quantiles::of(&[4.0, -1.0, 2.0, 3.0, 1.0]);
        assert_eq!((q.n, q.mean, q.positive), (5, 1.8, 0.8));
        assert_eq!(q.q[0], -1.0);
        assert_eq!(q.q[4], 2.0);
        assert_eq!(q.q[8], 4.0);
        assert!((q.q[3] - 1.0).abs() < 1e-12);
        assert_eq!(Quantiles::of(&[]), Quantiles::default());
    }
}
