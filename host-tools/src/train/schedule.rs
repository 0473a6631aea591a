//! Logistic annealing of a hyper-parameter over a training phase.
//!
//! At epoch `i` (0-based) of a phase of `n` epochs, with progress `p = i / n`:
//!
//! ```text
//! v(i) = start + (end − start) · σ((p − centre) / width),   σ(z) = 1 / (1 + e^(−z))
//! ```
//!
//! The defaults `centre = 0.048`, `width = 0.008` are the authors' schedule
//! `σ_anneal(i, l, u, b, c)` with `b = 8n/1000`, `c = 6` (midpoint at epoch `b·c = 0.048 n`,
//! scale `b`): the value moves from `start` to `end` within the first ≈ 10 % of the phase
//! (`v(0) = start + 0.0025 (end − start)`). `centre = 0.5, width = 0.1` spreads the change
//! over the whole phase; `start == end` is a constant.

use super::TrainError;
use serde::{Deserialize, Serialize};

/// One annealed hyper-parameter (see the module docs for the formula).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Schedule {
    /// Value at the start of the phase.
    pub start: f32,
    /// Value at the end of the phase.
    pub end: f32,
    /// Midpoint, as a fraction of the phase.
    #[serde(default = "default_centre")]
    pub centre: f32,
    /// Scale of the logistic, as a fraction of the phase (> 0).
    #[serde(default = "default_width")]
    pub width: f32,
}

fn default_centre() -> f32 {
    0.048
}
fn default_width() -> f32 {
    0.008
}

impl Schedule {
    /// From `start` to `end` with the default shape.
    pub fn new(start: f32, end: f32) -> Schedule {
        Schedule {
            start,
            end,
            centre: default_centre(),
            width: default_width(),
        }
    }

    /// The value at epoch `i` of a phase of `n` epochs (in f64, then rounded once).
    pub fn value(&self, i: usize, n: usize) -> f32 {
        if self.start == self.end {
            return self.start;
        }
        let p = i as f64 / n.max(1) as f64;
        let z = (p - self.centre as f64) / self.width as f64;
        // libm, not the platform's exp: the same bits on every host.
        let s = 1.0 / (1.0 + libm::exp(-z));
        (self.start as f64 + (self.end as f64 - self.start as f64) * s) as f32
    }

    /// Checks that every number is finite, the width positive and both ends satisfy `ok`.
    pub(crate) fn check(
        &self,
        key: &str,
        source: &str,
        ok: impl Fn(f32) -> bool,
        what: &str,
    ) -> Result<(), TrainError> {
        let finite = [self.start, self.end, self.centre, self.width]
            .iter()
            .all(|v| v.is_finite());
        if !finite || self.width <= 0.0 || !ok(self.start) || !ok(self.end) {
            return Err(TrainError::config(
                source,
                None,
                format!("{key}: start and end must be {what}, centre finite, width > 0"),
            ));
        }
        Ok(())
    }
}
