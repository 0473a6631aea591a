//! Per-strategy statistics: success rate, robustness, per-step compute time.

use super::{StrategyKind, TrialResult};
use crate::stats::{median, quantile, sorted};
use crate::table::Table;

/// Step-time statistics in milliseconds.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct TimingSummary {
    /// Steps measured.
    pub steps: usize,
    /// Median.
    pub median_ms: f64,
    /// 99th percentile.
    pub p99_ms: f64,
    /// Maximum.
    pub max_ms: f64,
    /// Mean.
    pub mean_ms: f64,
}

/// Wall-clock and thread-CPU step times.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Timing {
    /// Wall-clock.
    pub wall: TimingSummary,
    /// CPU time of the stepping thread.
    pub cpu: TimingSummary,
}

/// Timing statistics of step durations in nanoseconds.
pub fn timing(ns: &[u64]) -> TimingSummary {
    let ms = sorted(ns.iter().map(|&n| n as f64 * 1e-6));
    TimingSummary {
        steps: ms.len(),
        median_ms: median(&ms).unwrap_or(0.0),
        p99_ms: quantile(&ms, 0.99).unwrap_or(0.0),
        max_ms: ms.last().copied().unwrap_or(0.0),
        mean_ms: if ms.is_empty() {
            0.0
        } else {
            ms.iter().sum::<f64>() / ms.len() as f64
        },
    }
}

/// One strategy's results over all trials.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct StrategySummary {
    /// Name (`tfstar3`).
    pub strategy: String,
    /// Trials.
    pub trials: usize,
    /// Trials with ρ > 0.
    pub successes: usize,
    /// `successes / trials`.
    pub success_rate: f64,
    /// Mean ρ.
    pub mean_rho: f64,
    /// Median ρ.
    pub median_rho: f64,
    /// Smallest ρ.
    pub min_rho: f64,
    /// Steps that adapted, over all trials.
    pub adapted_steps: usize,
    /// Steps run, over all trials.
    pub steps: usize,
    /// Step times.
    pub timing: Timing,
}

/// The robustness values of strategy `s`, in trial order.
pub fn rhos(results: &[TrialResult], s: StrategyKind) -> Vec<f32> {
    results
        .iter()
        .filter_map(|r| r.runs.iter().find(|run| run.strategy == s))
        .map(|run| run.rho)
        .collect()
}

/// Every step's wall-clock duration (ns) of strategy `s`.
pub fn step_ns(results: &[TrialResult], s: StrategyKind) -> Vec<u64> {
    results
        .iter()
        .filter_map(|r| r.runs.iter().find(|run| run.strategy == s))
        .flat_map(|run| run.step_ns.iter().copied())
        .collect()
}

/// Every step's thread CPU time (ns) of strategy `s`.
pub fn step_cpu_ns(results: &[TrialResult], s: StrategyKind) -> Vec<u64> {
    results
        .iter()
        .filter_map(|r| r.runs.iter().find(|run| run.strategy == s))
        .flat_map(|run| run.step_cpu_ns.iter().copied())
        .collect()
}

/// Summaries per strategy, in the given order.
pub fn summarise(strategies: &[StrategyKind], results: &[TrialResult]) -> Vec<StrategySummary> {
    strategies
        .iter()
        .map(|&s| {
            let runs: Vec<_> = results
                .iter()
                .filter_map(|r| r.runs.iter().find(|run| run.strategy == s))
                .collect();
            let rho = sorted(runs.iter().map(|r| f64::from(r.rho)));
            let n = runs.len();
            let successes = runs.iter().filter(|r| r.rho > 0.0).count();
            StrategySummary {
                strategy: s.name(),
                trials: n,
                successes,
                success_rate: if n == 0 {
                    0.0
                } else {
                    successes as f64 / n as f64
                },
                mean_rho: if n == 0 {
                    f64::NAN
                } else {
                    rho.iter().sum::<f64>() / n as f64
                },
                median_rho: median(&rho).unwrap_or(f64::NAN),
                min_rho: rho.first().copied().unwrap_or(f64::NAN),
                adapted_steps: runs.iter().map(|r| r.adapted_steps).sum(),
                steps: runs.iter().map(|r| r.step_ns.len()).sum(),
                timing: Timing {
                    wall: timing(&step_ns(results, s)),
                    cpu: timing(&step_cpu_ns(results, s)),
                },
            }
        })
        .collect()
}

/// Milliseconds with three significant decimals where it matters.
pub fn ms(v: f64) -> String {
    if v >= 100.0 {
        format!("{v:.0}")
    } else if v >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}

/// The simulate table: one row per strategy.
pub fn table(summary: &[StrategySummary]) -> Table {
    let mut t = Table::new([
        "strategy",
        "success",
        "mean ρ",
        "median ρ",
        "min ρ",
        "wall median ms",
        "wall p99 ms",
        "wall max ms",
        "CPU p99 ms",
        "adapted steps",
    ]);
    for s in summary {
        t.push([
            s.strategy.clone(),
            format!(
                "{}/{} ({:.0} %)",
                s.successes,
                s.trials,
                100.0 * s.success_rate
            ),
            format!("{:.3}", s.mean_rho),
            format!("{:.3}", s.median_rho),
            format!("{:.3}", s.min_rho),
            ms(s.timing.wall.median_ms),
            ms(s.timing.wall.p99_ms),
            ms(s.timing.wall.max_ms),
            ms(s.timing.cpu.p99_ms),
            format!("{}/{}", s.adapted_steps, s.steps),
        ]);
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timing_in_milliseconds() {
        let t = timing(&[1_000_000, 3_000_000, 2_000_000]);
        assert_eq!(
            (t.steps, t.median_ms, t.max_ms, t.mean_ms),
            (3, 2.0, 3.0, 2.0)
        );
        assert!((t.p99_ms - 2.98).abs() < 1e-9);
        assert_eq!(timing(&[]).steps, 0);
    }
}
