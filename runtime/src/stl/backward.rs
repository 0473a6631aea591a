//! Smooth-mode reverse pass: the adjoint of every node's trace, parents before children, then
//! the predicates scatter theirs into the gradient of the signal matrix. Every local weight is
//! a softmax weight in `[0, 1]`; each node is O(n).

use super::algebra::{Algebra, Smooth, SmoothAgg};
use super::eval::StlError;
use super::formula::{FormulaError, Node, NodeId};
use super::forward::{row, span};
use super::until::until_vjp;

/// Given the forward `traces`, fills `adj` (`nodes × n`) with ∂ρ_root(0)/∂ρ_k(t) and writes
/// ∂ρ_root(0)/∂(every sample) into `grad` (overwritten). `scratch` holds [`super::until::BACKWARD_ROWS`] rows of `n`.
pub(crate) fn backward(
    nodes: &[Node],
    sm: Smooth,
    n: usize,
    traces: &[f32],
    adj: &mut [f32],
    grad: &mut [f32],
    scratch: &mut [f32],
) -> Result<(), StlError> {
    let (max, min) = (sm.max(), sm.min());
    adj.fill(0.0);
    grad.fill(0.0);
    let root = nodes.len().checked_sub(1).ok_or(FormulaError::Empty)?;
    adj[root * n] = 1.0;
    for k in (0..nodes.len()).rev() {
        let (lower, upper) = adj.split_at_mut(k * n);
        let ob = &upper[..n];
        if ob.iter().all(|&v| v == 0.0) {
            continue;
        }
        let rho = |c: NodeId| row(traces, c, n);
        let own = &traces[k * n..(k + 1) * n];
        match nodes[k] {
            Node::Pred { signal, cmp, .. } => {
                let g = grad
                    .get_mut(signal as usize * n..(signal as usize + 1) * n)
                    .ok_or(StlError::SignalOutOfRange)?;
                let sg = cmp.sign();
                for (gi, &o) in g.iter_mut().zip(ob) {
                    *gi += sg * o;
                }
            }
            Node::Not(a) => {
                for (ai, &o) in child(lower, a, n)?.iter_mut().zip(ob) {
                    *ai -= o;
                }
            }
            Node::And(a, b) => pair(lower, a, b, n, ob, rho(a)?, rho(b)?, |x, y| {
                min.weights(x, y)
            })?,
            Node::Or(a, b) => pair(lower, a, b, n, ob, rho(a)?, rho(b)?, |x, y| {
                max.weights(x, y)
            })?,
            Node::Implies(a, b) => pair(lower, a, b, n, ob, rho(a)?, rho(b)?, |x, y| {
                let (wx, wy) = max.weights(-x, y);
                (-wx, wy)
            })?,
            Node::Eventually(iv, a) => {
                let (off, len) = span(iv, n);
                max.window_vjp(rho(a)?, own, off, len, ob, child(lower, a, n)?, scratch);
            }
            Node::Always(iv, a) => {
                let (off, len) = span(iv, n);
                min.window_vjp(rho(a)?, own, off, len, ob, child(lower, a, n)?, scratch);
            }
            Node::Until(iv, a, b) => {
                let (off, len) = span(iv, n);
                let (abar, bbar) = two(lower, a, b, n)?;
                let (phi, psi) = (rho(a)?, rho(b)?);
                until_vjp(
                    sm,
                    phi,
                    psi,
                    off,
                    len.map(|l| l - 1),
                    ob,
                    abar,
                    bbar,
                    scratch,
                );
            }
        }
    }
    Ok(())
}

/// The adjoint row of child `c`.
fn child(lower: &mut [f32], c: NodeId, n: usize) -> Result<&mut [f32], StlError> {
    let c = c as usize;
    lower
        .get_mut(c * n..(c + 1) * n)
        .ok_or(StlError::Formula(FormulaError::BadChild))
}

/// The adjoint rows of two distinct children, in operand order.
fn two(
    lower: &mut [f32],
    a: NodeId,
    b: NodeId,
    n: usize,
) -> Result<(&mut [f32], &mut [f32]), StlError> {
    let bad = StlError::Formula(FormulaError::BadChild);
    let (ia, ib) = (a as usize, b as usize);
    if ia == ib || ia.max(ib) * n + n > lower.len() {
        return Err(bad);
    }
    let (lo, hi) = lower.split_at_mut(ia.max(ib) * n);
    let first = &mut lo[ia.min(ib) * n..ia.min(ib) * n + n];
    let second = &mut hi[..n];
    Ok(if ia < ib {
        (first, second)
    } else {
        (second, first)
    })
}

/// Adjoints of a pointwise binary node with local weights `w(x, y)`.
fn pair(
    lower: &mut [f32],
    a: NodeId,
    b: NodeId,
    n: usize,
    ob: &[f32],
    x: &[f32],
    y: &[f32],
    w: impl Fn(f32, f32) -> (f32, f32),
) -> Result<(), StlError> {
    let (abar, bbar) = two(lower, a, b, n)?;
    for t in 0..n {
        let (wx, wy) = w(x[t], y[t]);
        abar[t] += ob[t] * wx;
        bbar[t] += ob[t] * wy;
    }
    Ok(())
}
