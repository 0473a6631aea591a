//! `φ U[a,b] ψ` in O(n): the backward recursion for the unbounded until and the decomposition
//! of the bounded one (see the module docs of [`crate::stl`] for the exact expressions).
//!
//! With `R(s) = min(φ(s), max(ψ(s), R(s + 1)))`, `R(n) = −∞`, `F(s) = max ψ[s ..= s + b − a]`:
//! `U[a,b](t) = min(φ[t ..= t + a − 1], F(t + a), R(t + a))` (the `F` term only when `b` is
//! finite, the `φ` run only when `a > 0`), and `−∞` when `t + a > n − 1`.

use super::algebra::{Agg, Algebra, Smooth, SmoothAgg};
use super::window::{sliding, window_vjp};

/// Rows of `n` floats that [`until`] needs.
pub(crate) const FORWARD_ROWS: usize = 3;
/// Rows of `n` floats that [`until_vjp`] needs.
pub(crate) const BACKWARD_ROWS: usize = 6;

/// `r[s] = min(φ[s], max(ψ[s], r[s + 1]))` for `s = n − 1 … 0`, with `r[n] = −∞`.
fn unbounded<A: Algebra>(alg: A, phi: &[f32], psi: &[f32], r: &mut [f32]) {
    let (max, min) = (alg.max(), alg.min());
    let mut next = f32::NEG_INFINITY;
    for s in (0..phi.len()).rev() {
        next = min.join(phi[s], max.join(psi[s], next));
        r[s] = next;
    }
}

/// `out[t] = (φ U[a, a + span] ψ)(t)` (`span = None`: `[a, inf]`); `rows` holds 3 `n`.
pub(crate) fn until<A: Algebra>(
    alg: A,
    phi: &[f32],
    psi: &[f32],
    out: &mut [f32],
    a: usize,
    span: Option<usize>,
    rows: &mut [f32],
) {
    let n = phi.len();
    if a >= n {
        out.fill(f32::NEG_INFINITY);
        return;
    }
    let min = alg.min();
    let (r, rest) = rows.split_at_mut(n);
    let (v, rest) = rest.split_at_mut(n);
    let g = &mut rest[..n];
    unbounded(alg, phi, psi, r);
    let v: &[f32] = match span {
        Some(w) => {
            sliding(alg.max(), psi, v, g, w + 1);
            for (vs, &rs) in v.iter_mut().zip(r.iter()) {
                *vs = min.join(*vs, rs);
            }
            v
        }
        None => r,
    };
    if a == 0 {
        out.copy_from_slice(v);
        return;
    }
    sliding(min, phi, out, g, a);
    for (o, &vs) in out[..n - a].iter_mut().zip(&v[a..]) {
        *o = min.join(*o, vs);
    }
    out[n - a..].fill(f32::NEG_INFINITY);
}

/// Adds to `phibar`, `psibar` the derivative of `Σ_t obar[t] · out[t]` for `out = until(..)` in
/// the smooth algebra; `rows` holds 6 `n`.
pub(crate) fn until_vjp(
    sm: Smooth,
    phi: &[f32],
    psi: &[f32],
    a: usize,
    span: Option<usize>,
    obar: &[f32],
    phibar: &mut [f32],
    psibar: &mut [f32],
    rows: &mut [f32],
) {
    let n = phi.len();
    if a >= n {
        return;
    }
    let (max, min) = (sm.max(), sm.min());
    // Rows: F (then F̄), P (then P̄), then R, R̄ and two spare rows; the last four are reused
    // as the window derivative's scratch once the recursion is done.
    let (f, rest) = rows.split_at_mut(n);
    let (p, tail) = rest.split_at_mut(n);
    {
        let (r, rest) = tail.split_at_mut(n);
        let (rbar, spare) = rest.split_at_mut(n);
        let g = &mut spare[..n];
        unbounded(sm, phi, psi, r);
        if let Some(w) = span {
            sliding(max, psi, f, g, w + 1);
        }
        if a > 0 {
            sliding(min, phi, p, g, a);
        }
        // out[t] = min(P[t], V[t + a]),  V[s] = min(F[s], R[s]).
        rbar[..a].fill(0.0);
        for t in 0..n - a {
            let s = t + a;
            let v = if span.is_some() {
                min.join(f[s], r[s])
            } else {
                r[s]
            };
            let vb = if a > 0 {
                let (wp, wv) = min.weights(p[t], v);
                p[t] = obar[t] * wp;
                obar[t] * wv
            } else {
                obar[t]
            };
            if span.is_some() {
                let (wf, wr) = min.weights(f[s], r[s]);
                f[s] = vb * wf;
                rbar[s] = vb * wr;
            } else {
                rbar[s] = vb;
            }
        }
        f[..a].fill(0.0);
        p[n - a..].fill(0.0);
        // R[s] = min(φ[s], M[s]),  M[s] = max(ψ[s], R[s + 1]): adjoints flow from s to s + 1.
        let mut carry = 0.0;
        for s in 0..n {
            let next = if s + 1 < n {
                r[s + 1]
            } else {
                f32::NEG_INFINITY
            };
            let m = max.join(psi[s], next);
            let tot = rbar[s] + carry;
            let (wphi, wm) = min.weights(phi[s], m);
            phibar[s] += tot * wphi;
            let mb = tot * wm;
            let (wpsi, wr) = max.weights(psi[s], next);
            psibar[s] += mb * wpsi;
            carry = mb * wr;
        }
    }
    // F̄ → ψ̄ and P̄ → φ̄ through the windows, reusing the last four rows as scratch.
    if let Some(w) = span {
        window_vjp(max, psi, 0, Some(w + 1), f, psibar, tail);
    }
    if a > 0 {
        window_vjp(min, phi, 0, Some(a), p, phibar, tail);
    }
}
