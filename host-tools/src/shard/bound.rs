//! The one-sided Clopper–Pearson bound on a failure probability.

/// The exact (Clopper–Pearson) one-sided upper confidence bound on the probability of failure,
/// after `failures` failures in `trials` independent trials, at `confidence` (e.g. 0.95): the
/// largest `p` under which seeing at most `failures` failures still has probability at least
/// `1 − confidence`. `None` for zero trials, more failures than trials, or a confidence
/// outside (0, 1).
pub fn violation_upper_bound(failures: u64, trials: u64, confidence: f64) -> Option<f64> {
    if trials == 0 || failures > trials || !(confidence > 0.0 && confidence < 1.0) {
        return None;
    }
    if failures == trials {
        return Some(1.0);
    }
    if failures == 0 {
        // Closed form of the same bound: (1 − p)^n = 1 − confidence.
        return Some(-f64::exp_m1(f64::ln_1p(-confidence) / trials as f64));
    }
    // P(X ≤ f | p) = 1 − I_p(f + 1, n − f): the bound is the `confidence` quantile of
    // Beta(f + 1, n − f).
    let p = puruspe::invbetai(
        confidence,
        failures as f64 + 1.0,
        (trials - failures) as f64,
    );
    Some(p.clamp(0.0, 1.0))
}

/// The number of failure-free trials after which [`violation_upper_bound`] reaches `bound`.
pub fn trials_for_bound(bound: f64, confidence: f64) -> Option<u64> {
    if !(bound > 0.0 && bound < 1.0 && confidence > 0.0 && confidence < 1.0) {
        return None;
    }
    let n = (f64::ln_1p(-confidence) / f64::ln_1p(-bound)).ceil();
    (n.is_finite() && n >= 1.0 && n < u64::MAX as f64).then_some(n as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// P(X ≤ f) for X ~ Binomial(n, p), summed term by term in f64, each term from its
    /// logarithm (the obviously-correct reference; no term underflows for p near 0 or 1).
    fn binomial_cdf(f: u64, n: u64, p: f64) -> f64 {
        let ln_choose =
            |k: u64| -> f64 { (0..k).map(|i| ((n - i) as f64 / (i + 1) as f64).ln()).sum() };
        (0..=f)
            .map(|k| (ln_choose(k) + k as f64 * p.ln() + (n - k) as f64 * (-p).ln_1p()).exp())
            .sum()
    }

    #[test]
    fn the_bound_leaves_exactly_one_minus_confidence_below_it() {
        for &(f, n) in &[
            (0, 100),
            (1, 100),
            (3, 100),
            (10, 1000),
            (50, 200),
            (99, 100),
        ] {
            for &c in &[0.9, 0.95, 0.99] {
                let p = violation_upper_bound(f, n, c).unwrap();
                let tail = binomial_cdf(f, n, p);
                assert!(
                    (tail - (1.0 - c)).abs() < 1e-9,
                    "f {f} n {n} c {c}: P(X ≤ f | {p}) = {tail}"
                );
                // Any smaller p leaves more than 1 − c below: p is the largest such bound.
                assert!(binomial_cdf(f, n, p * (1.0 - 1e-6)) > 1.0 - c);
            }
        }
    }

    #[test]
    fn known_values() {
        // Zero failures in 100 trials: the "rule of three", 1 − 0.05^(1/100).
        let p = violation_upper_bound(0, 100, 0.95).unwrap();
        assert!((p - 0.029_513_049).abs() < 1e-8, "{p}");
        assert_eq!(violation_upper_bound(5, 5, 0.95), Some(1.0));
        assert_eq!(violation_upper_bound(0, 0, 0.95), None);
        assert_eq!(violation_upper_bound(3, 2, 0.95), None);
        assert_eq!(violation_upper_bound(0, 10, 1.0), None);
        assert_eq!(violation_upper_bound(0, 10, f64::NAN), None);
        // About 30 000 failure-free trials bound the rate below 0.01 %.
        assert_eq!(trials_for_bound(1e-4, 0.95), Some(29_956));
        let p = violation_upper_bound(0, 29_956, 0.95).unwrap();
        assert!(p <= 1e-4 && violation_upper_bound(0, 29_955, 0.95).unwrap() > 1e-4);
    }

    #[test]
    fn the_bound_grows_with_failures_and_confidence() {
        let mut last = 0.0;
        for f in 0..=20 {
            let p = violation_upper_bound(f, 500, 0.95).unwrap();
            assert!(p > last && p > f as f64 / 500.0);
            last = p;
        }
        assert!(violation_upper_bound(2, 100, 0.99) > violation_upper_bound(2, 100, 0.95));
    }
}
