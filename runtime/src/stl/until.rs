//! `φ U[a,b] ψ` in O(n): the backward recursion for the unbounded until and the decomposition
//! of the bounded one (see the module docs of [`crate::stl`] for the exact expressions).
//!
//! With `R(s) = min(φ(s), max(ψ(s), R(s + 1)))`, `R(n) = −∞`, `F(s) = max ψ[s ..= s + b − a]`:
//! `U[a,b](t) = min(φ[t ..= t + a − 1], F(t + a), R(t + a))` (the `F` term only when `b` is
//! finite, the `φ` run only when `a > 0`), and `−∞` when `t + a > n − 1`.
//!
//! Why this is the definition in exact max–min algebra: for `t' ≥ t + a`,
//! `min φ[t ..= t'] = min(min φ[t ..= t + a − 1], min φ[t + a ..= t'])`, and
//! `max_t' min(A, B(t')) = min(A, max_t' B(t'))`, which splits off the `φ` run; then
//! `U[0,w](s) = min(F(s), R(s))`: every term of `U[0,w](s)` is at most `ψ(t') ≤ F(s)` and at most
//! `R(s)`; conversely, if `R(s)` is attained at some `t*` beyond the window, its value is at most
//! `min φ` over the window, so `min(F, R)` is at most the window's term at `F`'s argmax.

use super::algebra::{Agg, Algebra, Smooth, SmoothAgg, exp_flush};
use super::window::WINDOW_ROWS;

/// Rows of `n` floats that [`until`] needs.
pub(crate) const FORWARD_ROWS: usize = 2 + WINDOW_ROWS;
/// Rows of `n` floats that [`until_vjp`] needs.
pub(crate) const BACKWARD_ROWS: usize = 9 + WINDOW_ROWS;

/// `r[s] = min(φ[s], max(ψ[s], r[s + 1]))` for `s = n − 1 … 0`, with `r[n] = −∞`.
pub(crate) fn unbounded<A: Algebra>(alg: A, phi: &[f32], psi: &[f32], r: &mut [f32]) {
    let (max, min) = (alg.max(), alg.min());
    let mut next = f32::NEG_INFINITY;
    for s in (0..phi.len()).rev() {
        next = min.join(phi[s], max.join(psi[s], next));
        r[s] = next;
    }
}

/// Local weights of the smooth recursion at each `s`: `∂R/∂φ`, `∂R/∂M`, `∂M/∂ψ`, `∂M/∂R(s+1)`.
pub(crate) struct Weights<'a> {
    phi: &'a mut [f32],
    m: &'a mut [f32],
    psi: &'a mut [f32],
    next: &'a mut [f32],
}

/// Largest `|ln p̃|` before the centre moves.
const T_P: f32 = 20.0;
/// Largest `β (c − φ)`, `β (ψ − c)` the fast path takes (so `p̃ · B̃ < e^80` cannot overflow).
const T_A: f32 = 80.0;
const T_B: f32 = 60.0;

/// The smooth recursion `R(s) = min_β(φ(s), max_β(ψ(s), R(s + 1)))` without a transcendental in
/// the loop-carried chain. In the exp domain, with a centre `c` and `p̃ = exp(−β (R − c))`,
/// `Ã = exp(−β (φ − c))`, `B̃ = exp(β (ψ − c))`, it is the rational recursion
/// `p̃(s) = Ã + p̃(s+1) / (p̃(s+1) B̃ + 1)`, `R(s) = c − ln p̃(s) / β`: the `exp`s and the `ln`
/// depend on `c` only. The centre moves to `R(s)` when `|ln p̃| > 20`; a step whose `Ã`, `B̃`
/// could overflow (or that meets an infinity) is done with `logaddexp` and recentres.
/// With `w`, also stores the local weights (all in `[0, 1]`).
pub(crate) fn smooth_unbounded(
    sm: Smooth,
    phi: &[f32],
    psi: &[f32],
    r: &mut [f32],
    mut w: Option<Weights<'_>>,
) {
    let (max, min) = (sm.max(), sm.min());
    let (beta, inv) = (sm.beta(), sm.inv());
    let mut next = f32::NEG_INFINITY;
    // No centre yet (NaN fails the fast-path test).
    let mut c = f32::NAN;
    let mut pt = 1.0f32;
    for s in (0..phi.len()).rev() {
        let (f, y) = (phi[s], psi[s]);
        let (da, db) = (beta * (c - f), beta * (y - c));
        let rs;
        if da <= T_A && db <= T_B {
            let (ea, eb) = (exp_flush(da), exp_flush(db));
            let pb = pt * eb;
            let q = pt / (pb + 1.0);
            let p = ea + q;
            let lp = libm::logf(p);
            rs = c - lp * inv;
            if let Some(w) = w.as_mut() {
                (w.phi[s], w.m[s]) = (ea / p, q / p);
                (w.psi[s], w.next[s]) = (pb / (pb + 1.0), 1.0 / (pb + 1.0));
            }
            (c, pt) = if lp.abs() > T_P { (rs, 1.0) } else { (c, p) };
        } else {
            let m = max.join(y, next);
            rs = min.join(f, m);
            if let Some(w) = w.as_mut() {
                (w.phi[s], w.m[s]) = min.weights(f, m);
                (w.psi[s], w.next[s]) = max.weights(y, next);
            }
            (c, pt) = (if rs.is_finite() { rs } else { f32::NAN }, 1.0);
        }
        r[s] = rs;
        next = rs;
    }
}

/// `out[t] = (φ U[a, a + span] ψ)(t)` (`span = None`: `[a, inf]`); `rows` holds
/// [`FORWARD_ROWS`] rows of `n`.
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
    let (v, g) = rest.split_at_mut(n);
    alg.unbounded_until(phi, psi, r);
    let v: &[f32] = match span {
        Some(w) => {
            alg.max().sliding(psi, v, g, w + 1);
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
    min.sliding(phi, out, g, a);
    for (o, &vs) in out[..n - a].iter_mut().zip(&v[a..]) {
        *o = min.join(*o, vs);
    }
    out[n - a..].fill(f32::NEG_INFINITY);
}

/// Adds to `phibar`, `psibar` the derivative of `Σ_t obar[t] · out[t]` for `out = until(..)` in
/// the smooth algebra; `rows` holds [`BACKWARD_ROWS`] rows of `n`.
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
    // Rows: F, P (window values), F̄, P̄, then R, the four recursion weights and the window
    // scratch, whose first row holds R̄ once the windows are computed; the tail from R on is
    // reused by the window derivatives once the recursion is done.
    let (f, rest) = rows.split_at_mut(n);
    let (p, rest) = rest.split_at_mut(n);
    let (fbar, rest) = rest.split_at_mut(n);
    let (pbar, tail) = rest.split_at_mut(n);
    {
        let (r, rest) = tail.split_at_mut(n);
        let (w_phi, rest) = rest.split_at_mut(n);
        let (w_m, rest) = rest.split_at_mut(n);
        let (w_psi, rest) = rest.split_at_mut(n);
        let (w_next, g) = rest.split_at_mut(n);
        let weights = Weights {
            phi: w_phi,
            m: w_m,
            psi: w_psi,
            next: w_next,
        };
        smooth_unbounded(sm, phi, psi, r, Some(weights));
        if let Some(w) = span {
            max.sliding(psi, f, g, w + 1);
        }
        if a > 0 {
            min.sliding(phi, p, g, a);
        }
        // out[t] = min(P[t], V[t + a]),  V[s] = min(F[s], R[s]).
        let rbar = &mut g[..n];
        rbar[..a].fill(0.0);
        fbar[..a].fill(0.0);
        pbar[n - a..].fill(0.0);
        for t in 0..n - a {
            let s = t + a;
            if obar[t] == 0.0 {
                // Nothing flows back from here (the common case: only ρ(0) is seeded).
                (pbar[t], fbar[s], rbar[s]) = (0.0, 0.0, 0.0);
                continue;
            }
            let v = if span.is_some() {
                min.join(f[s], r[s])
            } else {
                r[s]
            };
            let vb = if a > 0 {
                let (wp, wv) = min.weights(p[t], v);
                pbar[t] = obar[t] * wp;
                obar[t] * wv
            } else {
                obar[t]
            };
            if span.is_some() {
                let (wf, wr) = min.weights(f[s], r[s]);
                fbar[s] = vb * wf;
                rbar[s] = vb * wr;
            } else {
                rbar[s] = vb;
            }
        }
        // Adjoints flow along the recursion from s to s + 1.
        let mut carry = 0.0;
        for s in 0..n {
            let tot = rbar[s] + carry;
            phibar[s] += tot * w_phi[s];
            let mb = tot * w_m[s];
            psibar[s] += mb * w_psi[s];
            carry = mb * w_next[s];
        }
    }
    // F̄ → ψ̄ and P̄ → φ̄ through the windows (values in F, P), reusing the tail as scratch.
    if let Some(w) = span {
        max.window_vjp(psi, f, 0, Some(w + 1), fbar, psibar, tail);
    }
    if a > 0 {
        min.window_vjp(phi, p, 0, Some(a), pbar, phibar, tail);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The exp-domain recursion agrees with the plain `logaddexp` chain on long signals (many
    /// recentrings), at every temperature, with infinities mixed in.
    #[test]
    fn smooth_recursion_matches_logaddexp_chain() {
        const N: usize = 3000;
        let mut s = 0x9e37_79b9u32;
        let mut rnd = move || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            (s >> 8) as f32 / (1u32 << 24) as f32
        };
        let mut phi = [0.0f32; N];
        let mut psi = [0.0f32; N];
        for i in 0..N {
            // A slow drift (forces recentring) plus noise.
            let drift = (i as f32 * 0.01).sin() * 30.0;
            phi[i] = drift + 4.0 * rnd() - 1.0;
            psi[i] = drift + 4.0 * rnd() - 3.0;
        }
        (phi[700], psi[1200], psi[1900]) = (f32::NEG_INFINITY, f32::INFINITY, f32::NEG_INFINITY);
        phi[2500] = f32::INFINITY;
        let (mut a, mut b) = ([0.0f32; N], [0.0f32; N]);
        for beta in [0.05f32, 0.5, 2.0, 10.0, 300.0] {
            let sm = Smooth::new(beta).unwrap();
            smooth_unbounded(sm, &phi, &psi, &mut a, None);
            unbounded(sm, &phi, &psi, &mut b);
            for i in 0..N {
                let ok = a[i] == b[i] || (a[i] - b[i]).abs() <= 1e-4 * (1.0 + b[i].abs());
                assert!(ok, "β={beta} s={i}: {} vs {}", a[i], b[i]);
            }
        }
    }
}
