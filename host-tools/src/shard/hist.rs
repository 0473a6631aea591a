//! Step-time histograms that add across shards.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Buckets per doubling: a quantile read from the histogram is within 2^(1/16) − 1 ≈ 4.4 % of
/// a value in its bucket.
const PER_OCTAVE: f64 = 8.0;

/// Nanosecond step times, bucketed on a log scale, with their exact count, sum and maximum.
/// Two histograms add exactly, so a merged run's timing does not need every step's time.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StepHistogram {
    /// Steps counted.
    pub steps: u64,
    /// Sum of the step times, nanoseconds.
    pub sum_ns: u128,
    /// Largest step time, nanoseconds.
    pub max_ns: u64,
    /// Bucket → count; bucket `b` holds times in [2^(b/8), 2^((b+1)/8)) ns, bucket 0 also 0 ns.
    pub buckets: BTreeMap<u32, u64>,
}

fn bucket(ns: u64) -> u32 {
    if ns <= 1 {
        0
    } else {
        ((ns as f64).log2() * PER_OCTAVE).floor() as u32
    }
}

impl StepHistogram {
    /// Counts the step times `ns`.
    pub fn add(&mut self, ns: &[u64]) {
        for &t in ns {
            self.steps += 1;
            self.sum_ns += u128::from(t);
            self.max_ns = self.max_ns.max(t);
            *self.buckets.entry(bucket(t)).or_insert(0) += 1;
        }
    }

    /// Adds another histogram's counts.
    pub fn merge(&mut self, other: &StepHistogram) {
        self.steps += other.steps;
        self.sum_ns += other.sum_ns;
        self.max_ns = self.max_ns.max(other.max_ns);
        for (&b, &n) in &other.buckets {
            *self.buckets.entry(b).or_insert(0) += n;
        }
    }

    /// The `p` quantile in nanoseconds: the bucket of the order statistic nearest rank
    /// `p · (n − 1)` (the rank `stats::quantile` interpolates at), read as the bucket's
    /// geometric centre and capped at the maximum; 0 when empty.
    pub fn quantile_ns(&self, p: f64) -> f64 {
        if self.steps == 0 {
            return 0.0;
        }
        let k = ((p.clamp(0.0, 1.0) * (self.steps - 1) as f64).round() as u64).min(self.steps - 1);
        let mut seen = 0;
        for (&b, &n) in &self.buckets {
            seen += n;
            if seen > k {
                let centre = f64::exp2((f64::from(b) + 0.5) / PER_OCTAVE);
                return centre.min(self.max_ns as f64);
            }
        }
        self.max_ns as f64
    }

    /// The mean step time in nanoseconds (exact); 0 when empty.
    pub fn mean_ns(&self) -> f64 {
        if self.steps == 0 {
            0.0
        } else {
            self.sum_ns as f64 / self.steps as f64
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats;

    #[test]
    fn quantiles_are_within_a_bucket_of_the_exact_ones() {
        let mut rng = tfstl::rng::Rng::new(3);
        let ns: Vec<u64> = (0..10_000)
            .map(|_| (1e3 * f64::exp(3.0 * f64::from(rng.uniform()))) as u64)
            .collect();
        let mut h = StepHistogram::default();
        h.add(&ns);
        let sorted = stats::sorted(ns.iter().map(|&t| t as f64));
        for p in [0.5, 0.9, 0.99, 0.999] {
            let exact = stats::quantile(&sorted, p).unwrap();
            let approx = h.quantile_ns(p);
            assert!(
                (approx / exact - 1.0).abs() < 0.045,
                "p {p}: {approx} against {exact}"
            );
        }
        assert_eq!(h.max_ns, *ns.iter().max().unwrap());
        assert_eq!(h.steps, 10_000);
    }

    #[test]
    fn histograms_add_like_the_concatenated_times() {
        let a = [5_u64, 900, 70_000, 0, 1];
        let b = [12_u64, 12, 3_000_000];
        let (mut ha, mut hb, mut hab) = Default::default();
        StepHistogram::add(&mut ha, &a);
        StepHistogram::add(&mut hb, &b);
        StepHistogram::add(&mut hab, &[&a[..], &b[..]].concat());
        ha.merge(&hb);
        assert_eq!(ha, hab);
        assert_eq!(StepHistogram::default().quantile_ns(0.99), 0.0);
    }
}
