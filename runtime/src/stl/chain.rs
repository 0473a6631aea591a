//! The exact-mode chain: which child, at which sample, decides each node's value at the sample
//! its parent asked for. Ties go "first wins": the left operand of `&`, `|`, `->`; the smallest
//! `t'` in a window; inside `U`, `ψ(t')` before the φ-minimum, whose own ties go to the smallest
//! `t''`. ∂ρ(0) in exact mode is `±1` at the sample where the chain ends (or zero when an empty
//! window ends it), and `explain` reports the chain itself.

use super::eval::{Step, StlError};
use super::formula::{Node, NodeId};
use super::forward::{row, span};

/// Where a chain ends: a predicate on sample `index` of the signal matrix with derivative
/// `sign`, or `None` when an empty window (a constant ±∞) ends it.
pub(crate) type End = Option<(usize, f32)>;

/// Walks from the root (the last node) at `t = 0`, calling `visit` on each step; `traces` holds
/// every node's exact trace.
pub(crate) fn walk(
    nodes: &[Node],
    traces: &[f32],
    n: usize,
    mut visit: impl FnMut(Step) -> Result<(), StlError>,
) -> Result<End, StlError> {
    let mut k = nodes
        .len()
        .checked_sub(1)
        .ok_or(StlError::Formula(super::FormulaError::Empty))?;
    let mut t = 0usize;
    let mut sign = 1.0f32;
    loop {
        visit(Step {
            node: k as NodeId,
            t: t as u32,
        })?;
        let rho = |c: NodeId| row(traces, c, n);
        let next: NodeId = match nodes[k] {
            Node::Pred { signal, cmp, .. } => {
                return Ok(Some((signal as usize * n + t, sign * cmp.sign())));
            }
            Node::Not(a) => {
                sign = -sign;
                a
            }
            Node::And(a, b) => {
                if rho(a)?[t] <= rho(b)?[t] {
                    a
                } else {
                    b
                }
            }
            Node::Or(a, b) => {
                if rho(a)?[t] >= rho(b)?[t] {
                    a
                } else {
                    b
                }
            }
            Node::Implies(a, b) => {
                if -rho(a)?[t] >= rho(b)?[t] {
                    sign = -sign;
                    a
                } else {
                    b
                }
            }
            Node::Eventually(iv, a) | Node::Always(iv, a) => {
                let Some((lo, hi)) = bounds(span(iv, n), t, n) else {
                    return Ok(None);
                };
                let x = &rho(a)?[lo..=hi];
                let better = |v: f32, best: f32| match nodes[k] {
                    Node::Eventually(..) => v > best,
                    _ => v < best,
                };
                let mut best = 0;
                for (i, &v) in x.iter().enumerate() {
                    if better(v, x[best]) {
                        best = i;
                    }
                }
                t = lo + best;
                a
            }
            Node::Until(iv, a, b) => {
                let Some((lo, hi)) = bounds(span(iv, n), t, n) else {
                    return Ok(None);
                };
                let (phi, psi) = (rho(a)?, rho(b)?);
                // Running φ-minimum over [t, t'] and its first argmin.
                let (mut m, mut arg) = (f32::INFINITY, t);
                let mut best: Option<(f32, NodeId, usize)> = None;
                for tp in t..=hi {
                    if phi[tp] < m || tp == t {
                        (m, arg) = (phi[tp], tp);
                    }
                    if tp < lo {
                        continue;
                    }
                    let (v, pick) = if psi[tp] <= m {
                        (psi[tp], (b, tp))
                    } else {
                        (m, (a, arg))
                    };
                    if best.is_none_or(|(bv, _, _)| v > bv) {
                        best = Some((v, pick.0, pick.1));
                    }
                }
                let Some((_, c, tc)) = best else {
                    return Ok(None);
                };
                t = tc;
                c
            }
        };
        k = next as usize;
    }
}

/// The window `[t + a, min(t + a + len − 1, n − 1)]`, or `None` when it is empty.
fn bounds((a, len): (usize, Option<usize>), t: usize, n: usize) -> Option<(usize, usize)> {
    let lo = t.checked_add(a).filter(|&lo| lo < n)?;
    let hi = match len {
        Some(len) => (lo + len - 1).min(n - 1),
        None => n - 1,
    };
    Some((lo, hi))
}
