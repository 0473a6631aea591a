//! A minimal on-target test harness: named checks print `test NAME ... ok|FAILED`, [`Suite::
//! finish`] prints `N passed, N failed` and exits QEMU with status 1 if anything failed, so
//! `cargo test` (through the QEMU runner) fails.

use crate::board::{Active, Board};
use crate::outln;

/// A running suite.
pub struct Suite {
    name: &'static str,
    passed: u32,
    failed: u32,
    _board: Active,
}

impl Suite {
    /// Starts suite `name`: brings the board up (its console) and paints the stack, so
    /// [`Suite::finish`] can report its peak.
    pub fn new(name: &'static str) -> Self {
        crate::stack::paint();
        let Some(p) = cortex_m::Peripherals::take() else {
            crate::board::exit(false)
        };
        let board = Active::start(p);
        outln!(
            "suite {} (thumbv7em-none-eabihf, {})",
            name,
            board.describe().name
        );
        Suite {
            name,
            passed: 0,
            failed: 0,
            _board: board,
        }
    }

    /// Records check `name`.
    pub fn check(&mut self, name: &str, ok: bool) {
        if ok {
            self.passed += 1;
            outln!("test {}::{} ... ok", self.name, name);
        } else {
            self.failed += 1;
            outln!("test {}::{} ... FAILED", self.name, name);
        }
    }

    /// Checks `|got − want| ≤ tol` (both finite), printing the values on failure.
    pub fn close(&mut self, name: &str, got: f32, want: f32, tol: f32) {
        let ok = got.is_finite() && want.is_finite() && (got - want).abs() <= tol;
        if !ok {
            outln!(
                "  {}: got {:#010x} want {:#010x} (|diff| > tol {:#010x})",
                name,
                got.to_bits(),
                want.to_bits(),
                tol.to_bits()
            );
        }
        self.check(name, ok);
    }

    /// Checks `analytic[i]` against the central difference `(f(i, +h) − f(i, −h)) / 2h` for
    /// every `i`, where `f(i, δ)` is the loss with input `i` moved by `δ`; passes when every
    /// `|a − fd| ≤ abs + rel · max(|a|, |fd|)`.
    pub fn grad(
        &mut self,
        name: &str,
        analytic: &[f32],
        h: f32,
        (abs, rel): (f32, f32),
        mut f: impl FnMut(usize, f32) -> f32,
    ) {
        let mut worst = 0usize;
        let mut worst_excess = f32::NEG_INFINITY;
        let mut ok = !analytic.is_empty();
        for (i, &a) in analytic.iter().enumerate() {
            let fd = (f(i, h) - f(i, -h)) / (2.0 * h);
            let tol = abs + rel * a.abs().max(fd.abs());
            let excess = (a - fd).abs() - tol;
            // NaN (from either side) fails.
            if excess.is_nan() || excess > 0.0 {
                ok = false;
            }
            if excess.is_nan() || excess > worst_excess {
                worst_excess = excess;
                worst = i;
            }
        }
        if !ok {
            outln!("  {}: worst element {} of {}", name, worst, analytic.len());
        }
        self.check(name, ok);
    }

    /// Prints the totals and exits (status 0 only when nothing failed).
    pub fn finish(self) -> ! {
        outln!(
            "stack peak={} size={}",
            crate::stack::peak(),
            crate::stack::size()
        );
        outln!("{} passed, {} failed", self.passed, self.failed);
        crate::board::exit(self.failed == 0 && self.passed > 0)
    }
}
