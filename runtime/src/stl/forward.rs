//! Forward pass: every node's trace ρ(0..n), children first (postfix order).

use super::algebra::{Agg, Algebra};
use super::eval::{Signals, StlError};
use super::formula::{Cmp, Interval, Node, NodeId};
use super::until::until;
use super::window::window;

/// Row `k` (of `n` floats) of `buf`, or `BadChild` if it is not there.
pub(crate) fn row(buf: &[f32], k: NodeId, n: usize) -> Result<&[f32], StlError> {
    let k = k as usize;
    buf.get(k * n..(k + 1) * n)
        .ok_or(StlError::Formula(super::FormulaError::BadChild))
}

/// `(a, window length)` of an interval on `n` samples: `[t + a, t + a + len − 1]`, where
/// `len = None` runs to the end of the signal. Lengths are clamped to `n + 1` (no overflow).
pub(crate) fn span(iv: Interval, n: usize) -> (usize, Option<usize>) {
    let a = iv.a as usize;
    (
        a,
        iv.b.map(|b| (b.saturating_sub(iv.a) as usize).min(n) + 1),
    )
}

/// Fills `traces` (`nodes × n`, row `k` = node `k`) with every node's robustness trace.
/// `scratch` holds [`super::eval::SCRATCH_ROWS`] rows of `n`.
pub(crate) fn forward<A: Algebra>(
    nodes: &[Node],
    alg: A,
    s: Signals<'_>,
    traces: &mut [f32],
    scratch: &mut [f32],
) -> Result<(), StlError> {
    let n = s.len();
    let (max, min) = (alg.max(), alg.min());
    for (k, node) in nodes.iter().enumerate() {
        let (done, rest) = traces.split_at_mut(k * n);
        let out = &mut rest[..n];
        match *node {
            Node::Pred { signal, cmp, c } => {
                let x = s
                    .signal(signal as usize)
                    .ok_or(StlError::SignalOutOfRange)?;
                let mut nan = false;
                match cmp {
                    Cmp::Gt | Cmp::Ge => {
                        for (o, &v) in out.iter_mut().zip(x) {
                            nan |= v.is_nan();
                            *o = v - c;
                        }
                    }
                    Cmp::Lt | Cmp::Le => {
                        for (o, &v) in out.iter_mut().zip(x) {
                            nan |= v.is_nan();
                            *o = c - v;
                        }
                    }
                }
                if nan {
                    return Err(StlError::NanSignal);
                }
            }
            Node::Not(a) => {
                for (o, &v) in out.iter_mut().zip(row(done, a, n)?) {
                    *o = -v;
                }
            }
            Node::And(a, b) => binary(out, row(done, a, n)?, row(done, b, n)?, |x, y| {
                min.join(x, y)
            }),
            Node::Or(a, b) => binary(out, row(done, a, n)?, row(done, b, n)?, |x, y| {
                max.join(x, y)
            }),
            Node::Implies(a, b) => binary(out, row(done, a, n)?, row(done, b, n)?, |x, y| {
                max.join(-x, y)
            }),
            Node::Eventually(iv, a) => {
                let (off, len) = span(iv, n);
                window(max, row(done, a, n)?, out, off, len, scratch);
            }
            Node::Always(iv, a) => {
                let (off, len) = span(iv, n);
                window(min, row(done, a, n)?, out, off, len, scratch);
            }
            Node::Until(iv, a, b) => {
                let (off, len) = span(iv, n);
                let (phi, psi) = (row(done, a, n)?, row(done, b, n)?);
                until(alg, phi, psi, out, off, len.map(|l| l - 1), scratch);
            }
        }
    }
    Ok(())
}

#[inline(always)]
fn binary(out: &mut [f32], x: &[f32], y: &[f32], f: impl Fn(f32, f32) -> f32) {
    for ((o, &a), &b) in out.iter_mut().zip(x).zip(y) {
        *o = f(a, b);
    }
}
