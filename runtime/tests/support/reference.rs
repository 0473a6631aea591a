//! Brute-force f64 STL reference: direct enumeration of the definitions and of the smooth
//! expressions documented in `tfstl::stl` (summarised in `docs/DESIGN.md#stl-semantics`).
//! Obviously correct, O(N²) and slow on purpose.
#![allow(dead_code)]

use tfstl::stl::{Cmp, Interval, Node};

/// Which semantics to enumerate.
#[derive(Clone, Copy, Debug)]
pub enum RMode {
    Exact,
    Smooth(f64),
}

/// `[t + a, min(t + b, n − 1)]`, or `None` when empty.
pub fn window(iv: Interval, t: usize, n: usize) -> Option<(usize, usize)> {
    let lo = t as u64 + iv.a as u64;
    if lo > n as u64 - 1 {
        return None;
    }
    let hi = match iv.b {
        Some(b) => (t as u64 + b as u64).min(n as u64 - 1),
        None => n as u64 - 1,
    };
    Some((lo as usize, hi as usize))
}

/// max of a set (−∞ when empty); smooth: `M + ln Σ exp(β(x − M))/β`, `M` itself when ±∞.
pub fn max_of(mode: RMode, xs: &[f64]) -> f64 {
    let m = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    match mode {
        RMode::Exact => m,
        RMode::Smooth(beta) => {
            if m.is_infinite() {
                return m;
            }
            let s: f64 = xs.iter().map(|&x| (beta * (x - m)).exp()).sum();
            m + s.ln() / beta
        }
    }
}

/// min of a set (+∞ when empty): `−max(−X)`.
pub fn min_of(mode: RMode, xs: &[f64]) -> f64 {
    let neg: Vec<f64> = xs.iter().map(|x| -x).collect();
    -max_of(mode, &neg)
}

/// Predicate value; `f32_preds` computes `s − c` / `c − s` in f32 like the engine does.
fn pred(v: f64, cmp: Cmp, c: f32, f32_preds: bool) -> f64 {
    match (cmp, f32_preds) {
        (Cmp::Gt | Cmp::Ge, true) => (v as f32 - c) as f64,
        (Cmp::Lt | Cmp::Le, true) => (c - v as f32) as f64,
        (Cmp::Gt | Cmp::Ge, false) => v - c as f64,
        (Cmp::Lt | Cmp::Le, false) => c as f64 - v,
    }
}

/// Every node's trace, by direct enumeration. `sig[i * n + t]` is signal `i` at `t`.
pub fn traces(
    nodes: &[Node],
    sig: &[f64],
    n: usize,
    mode: RMode,
    f32_preds: bool,
) -> Vec<Vec<f64>> {
    let mut tr: Vec<Vec<f64>> = Vec::new();
    for node in nodes {
        let row: Vec<f64> = match *node {
            Node::Pred { signal, cmp, c } => (0..n)
                .map(|t| pred(sig[signal as usize * n + t], cmp, c, f32_preds))
                .collect(),
            Node::Not(a) => tr[a as usize].iter().map(|x| -x).collect(),
            Node::And(a, b) => pointwise(&tr, a, b, |x, y| min_of(mode, &[x, y])),
            Node::Or(a, b) => pointwise(&tr, a, b, |x, y| max_of(mode, &[x, y])),
            Node::Implies(a, b) => pointwise(&tr, a, b, |x, y| max_of(mode, &[-x, y])),
            Node::Eventually(iv, a) => (0..n)
                .map(|t| match window(iv, t, n) {
                    None => f64::NEG_INFINITY,
                    Some((lo, hi)) => max_of(mode, &tr[a as usize][lo..=hi]),
                })
                .collect(),
            Node::Always(iv, a) => (0..n)
                .map(|t| match window(iv, t, n) {
                    None => f64::INFINITY,
                    Some((lo, hi)) => min_of(mode, &tr[a as usize][lo..=hi]),
                })
                .collect(),
            Node::Until(iv, a, b) => {
                let (phi, psi) = (&tr[a as usize], &tr[b as usize]);
                match mode {
                    RMode::Exact => until_exact(iv, phi, psi),
                    RMode::Smooth(_) => until_smooth(mode, iv, phi, psi),
                }
            }
        };
        tr.push(row);
    }
    tr
}

fn pointwise(tr: &[Vec<f64>], a: u16, b: u16, f: impl Fn(f64, f64) -> f64) -> Vec<f64> {
    let (x, y) = (&tr[a as usize], &tr[b as usize]);
    x.iter().zip(y).map(|(&x, &y)| f(x, y)).collect()
}

/// The definition: max over t' ∈ W(t) of min(ψ(t'), min φ[t ..= t']), with the φ-minimum kept
/// as a running minimum while t' walks from t.
fn until_exact(iv: Interval, phi: &[f64], psi: &[f64]) -> Vec<f64> {
    let n = phi.len();
    (0..n)
        .map(|t| match window(iv, t, n) {
            None => f64::NEG_INFINITY,
            Some((lo, hi)) => {
                let (mut m, mut best) = (f64::INFINITY, f64::NEG_INFINITY);
                for tp in t..=hi {
                    m = m.min(phi[tp]);
                    if tp >= lo {
                        best = best.max(psi[tp].min(m));
                    }
                }
                best
            }
        })
        .collect()
}

/// The documented smooth expressions: R by its recursion, then one min_β per t of
/// {φ[t ..= t+a−1]} ∪ {Fψ(t+a) (bounded b only), R(t+a)}.
fn until_smooth(mode: RMode, iv: Interval, phi: &[f64], psi: &[f64]) -> Vec<f64> {
    let n = phi.len();
    let mut r = vec![f64::NEG_INFINITY; n + 1];
    for s in (0..n).rev() {
        r[s] = min_of(mode, &[phi[s], max_of(mode, &[psi[s], r[s + 1]])]);
    }
    (0..n)
        .map(|t| match window(iv, t, n) {
            None => f64::NEG_INFINITY,
            Some((s, hi)) => {
                let mut set: Vec<f64> = phi[t..s].to_vec();
                if iv.b.is_some() {
                    set.push(max_of(mode, &psi[s..=hi]));
                }
                set.push(r[s]);
                min_of(mode, &set)
            }
        })
        .collect()
}

/// ρ(0).
pub fn rho0(nodes: &[Node], sig: &[f64], n: usize, mode: RMode, f32_preds: bool) -> f64 {
    traces(nodes, sig, n, mode, f32_preds).last().unwrap()[0]
}

/// Exact traces of f32 signals with f32 predicates, cast to f32 (min/max only select, so this
/// is what an f32 engine must return bit for bit, up to the sign of zero).
pub fn exact_f32(nodes: &[Node], sig: &[f32], n: usize) -> Vec<Vec<f32>> {
    let s: Vec<f64> = sig.iter().map(|&v| v as f64).collect();
    traces(nodes, &s, n, RMode::Exact, true)
        .into_iter()
        .map(|r| r.into_iter().map(|v| v as f32).collect())
        .collect()
}

/// The exact-mode first-wins chain and subgradient of ρ(0), straight from the definitions:
/// `(gradient, [(node, t)])`.
pub fn subgradient(nodes: &[Node], sig: &[f32], n: usize) -> (Vec<f64>, Vec<(usize, usize)>) {
    let s: Vec<f64> = sig.iter().map(|&v| v as f64).collect();
    let tr = traces(nodes, &s, n, RMode::Exact, true);
    let mut grad = vec![0.0; sig.len()];
    let mut chain = Vec::new();
    let (mut k, mut t, mut sign) = (nodes.len() - 1, 0usize, 1.0f64);
    loop {
        chain.push((k, t));
        let v = |c: u16, t: usize| tr[c as usize][t];
        match nodes[k] {
            Node::Pred { signal, cmp, .. } => {
                grad[signal as usize * n + t] = sign * cmp.sign() as f64;
                break;
            }
            Node::Not(a) => (k, sign) = (a as usize, -sign),
            Node::And(a, b) => k = (if v(a, t) <= v(b, t) { a } else { b }) as usize,
            Node::Or(a, b) => k = (if v(a, t) >= v(b, t) { a } else { b }) as usize,
            Node::Implies(a, b) => {
                if -v(a, t) >= v(b, t) {
                    (k, sign) = (a as usize, -sign);
                } else {
                    k = b as usize;
                }
            }
            Node::Eventually(iv, a) | Node::Always(iv, a) => {
                let Some((lo, hi)) = window(iv, t, n) else {
                    break;
                };
                let is_f = matches!(nodes[k], Node::Eventually(..));
                // First t' whose value equals the max (F) / min (G) of the window.
                let vals = &tr[a as usize][lo..=hi];
                let target = if is_f {
                    vals.iter().copied().fold(f64::NEG_INFINITY, f64::max)
                } else {
                    vals.iter().copied().fold(f64::INFINITY, f64::min)
                };
                t = lo + vals.iter().position(|&x| x == target).unwrap();
                k = a as usize;
            }
            Node::Until(iv, a, b) => {
                let Some((lo, hi)) = window(iv, t, n) else {
                    break;
                };
                let (phi, psi) = (&tr[a as usize], &tr[b as usize]);
                let term = |tp: usize| {
                    let m = phi[t..=tp].iter().copied().fold(f64::INFINITY, f64::min);
                    psi[tp].min(m)
                };
                let best = (lo..=hi).map(term).fold(f64::NEG_INFINITY, f64::max);
                let tp = (lo..=hi).find(|&tp| term(tp) == best).unwrap();
                let m = phi[t..=tp].iter().copied().fold(f64::INFINITY, f64::min);
                if psi[tp] <= m {
                    (k, t) = (b as usize, tp);
                } else {
                    let arg = (t..=tp).find(|&i| phi[i] == m).unwrap();
                    (k, t) = (a as usize, arg);
                }
            }
        }
    }
    (grad, chain)
}
