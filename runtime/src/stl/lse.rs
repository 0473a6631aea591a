//! Smooth sliding windows: log-sum-exp over every window in O(n), and its derivative in O(n),
//! with about four `exp`/`log` calls per sample and no transcendental in a loop-carried chain.
//!
//! Windows are cut into blocks as in [`super::window`]. The forward scans carry a running
//! log-sum-exp as `(m, s)` = (running max, `Σ exp(β (z − m))` ∈ [1, k]), so only the
//! `exp(β (z − m))` of each new sample is needed (the max changes rarely and is not in a
//! transcendental chain); values are read out as `m + ln(s)/β`.
//!
//! The derivative uses that the weight of sample `j` in the window `i` is the softmax weight
//! `exp(β (z_j − Y_i))`, `Y_i` the window's value (already in the forward trace), so
//! `x̄_j = Σ_{i covering j} ȳ_i exp(β (z_j − Y_i))`: a sliding sum over the windows that cover
//! `j` (`i ∈ [j − w + 1, j]`), carried as `(q, a)` = (least `Y_i`, `Σ ȳ_i exp(β (q − Y_i))`) so
//! that every factor is ≤ 1. A window whose value is `±∞` passes no gradient.
//!
//! Min is handled as `min_β(x) = −max_β(−x)`: everything runs on `z = σ x` with `σ = ±1`.

use super::algebra::{Smooth, exp_flush};

/// A running `max_β` as `m + ln(s)/β`.
#[derive(Clone, Copy)]
struct Acc {
    m: f32,
    s: f32,
}

const EMPTY: Acc = Acc {
    m: f32::NEG_INFINITY,
    s: 0.0,
};

/// `−|a − b|`, and 0 where `a = b` (also for equal infinities, which would give NaN).
#[inline(always)]
fn neg_gap(a: f32, b: f32) -> f32 {
    if a == b { 0.0 } else { -(a - b).abs() }
}

impl Smooth {
    #[inline(always)]
    fn exp(self, d: f32) -> f32 {
        exp_flush(self.beta() * d)
    }

    /// Adds sample `z` to a running `max_β`.
    #[inline(always)]
    fn push(self, acc: Acc, z: f32) -> Acc {
        let e = self.exp(neg_gap(z, acc.m));
        if z > acc.m {
            Acc {
                m: z,
                s: acc.s * e + 1.0,
            }
        } else {
            Acc {
                m: acc.m,
                s: acc.s + e,
            }
        }
    }

    /// The value `m + ln(s)/β` (`m` itself when `m = ±∞`).
    #[inline(always)]
    fn value(self, acc: Acc) -> f32 {
        if acc.m.is_infinite() {
            acc.m
        } else {
            acc.m + libm::logf(acc.s) * self.inv()
        }
    }

    /// `max_β` of two disjoint runs.
    #[inline(always)]
    fn merge(self, a: Acc, b: Acc) -> f32 {
        let e = self.exp(neg_gap(a.m, b.m));
        let acc = if a.m >= b.m {
            Acc {
                m: a.m,
                s: a.s + b.s * e,
            }
        } else {
            Acc {
                m: b.m,
                s: b.s + a.s * e,
            }
        };
        self.value(acc)
    }
}

/// `y[i] = σ max_β(σ x[i ..= n − 1])`.
pub(crate) fn suffix(sm: Smooth, sigma: f32, x: &[f32], y: &mut [f32]) {
    let mut acc = EMPTY;
    for i in (0..x.len()).rev() {
        acc = sm.push(acc, sigma * x[i]);
        y[i] = sigma * sm.value(acc);
    }
}

/// `y[i] = σ max_β(σ x[i ..= min(i + w − 1, n − 1)])`; `rows` is scratch of length `3 n`.
pub(crate) fn sliding(
    sm: Smooth,
    sigma: f32,
    x: &[f32],
    y: &mut [f32],
    rows: &mut [f32],
    w: usize,
) {
    // A width of 0 would never advance the block loop below.
    debug_assert!(w >= 1, "window width 0");
    let n = x.len();
    if w >= n {
        return suffix(sm, sigma, x, y);
    }
    let (gm, rest) = rows.split_at_mut(n);
    let (gs, rest) = rest.split_at_mut(n);
    let hs = &mut rest[..n];
    // Block prefix (gm, gs) and suffix (y, hs) scans.
    let mut k0 = 0;
    while k0 < n {
        let k1 = (k0 + w).min(n);
        let mut acc = EMPTY;
        for j in k0..k1 {
            acc = sm.push(acc, sigma * x[j]);
            (gm[j], gs[j]) = (acc.m, acc.s);
        }
        let mut acc = EMPTY;
        for j in (k0..k1).rev() {
            acc = sm.push(acc, sigma * x[j]);
            (y[j], hs[j]) = (acc.m, acc.s);
        }
        debug_assert!(k1 > k0, "the block loop advances");
        k0 = k1;
    }
    // Window i = suffix of i's block, merged with the next block's prefix up to its end.
    let (full, last) = (n - w + 1, (n - 1) / w * w);
    let mut pos = 0;
    for i in 0..n {
        let h = Acc { m: y[i], s: hs[i] };
        let end = if i < full {
            (pos != 0).then_some(i + w - 1)
        } else {
            (i < last).then_some(n - 1)
        };
        y[i] = sigma
            * match end {
                Some(e) => sm.merge(h, Acc { m: gm[e], s: gs[e] }),
                None => sm.value(h),
            };
        pos = if pos + 1 == w { 0 } else { pos + 1 };
    }
}

/// A running sum `Σ c_i exp(β (q − Y_i))` over windows, `q` their least value.
#[derive(Clone, Copy)]
struct Adj {
    q: f32,
    a: f32,
}

const NONE: Adj = Adj {
    q: f32::INFINITY,
    a: 0.0,
};

impl Smooth {
    /// Adds window value `yv` with adjoint `c`; infinite windows pass nothing.
    #[inline(always)]
    fn add(self, acc: Adj, yv: f32, c: f32) -> Adj {
        if c == 0.0 || yv.is_infinite() {
            return acc;
        }
        let e = self.exp(neg_gap(yv, acc.q));
        if yv < acc.q {
            Adj {
                q: yv,
                a: acc.a * e + c,
            }
        } else {
            Adj {
                q: acc.q,
                a: acc.a + c * e,
            }
        }
    }

    #[inline(always)]
    fn join_adj(self, p: Adj, s: Adj) -> Adj {
        if s.a == 0.0 {
            return p;
        }
        if p.a == 0.0 {
            return s;
        }
        let e = self.exp(neg_gap(p.q, s.q));
        if p.q <= s.q {
            Adj {
                q: p.q,
                a: p.a + s.a * e,
            }
        } else {
            Adj {
                q: s.q,
                a: s.a + p.a * e,
            }
        }
    }

    /// `Σ c_i exp(β (z − Y_i))`.
    #[inline(always)]
    fn apply(self, acc: Adj, z: f32) -> f32 {
        if acc.a == 0.0 {
            0.0
        } else {
            acc.a * self.exp(z - acc.q)
        }
    }
}

/// Adds to `xbar` the derivative of `Σ_t obar[t] · out[t]`, where `out[t] = σ max_β(σ x[W])`
/// over the window `W = [t + a, min(t + a + w − 1, n − 1)]` (`w = None`: to `n − 1`) is the
/// forward trace. `rows` is scratch of length `4 n`.
pub(crate) fn window_vjp(
    sm: Smooth,
    sigma: f32,
    x: &[f32],
    out: &[f32],
    a: usize,
    w: Option<usize>,
    obar: &[f32],
    xbar: &mut [f32],
    rows: &mut [f32],
) {
    let n = x.len();
    if a >= n {
        return;
    }
    // Window i (starting at sample i) has value Y_i = σ out[i − a] and adjoint c_i.
    let win = |i: usize| {
        if i >= a {
            (sigma * out[i - a], obar[i - a])
        } else {
            (0.0, 0.0)
        }
    };
    let w = match w {
        Some(w) if w < n => w,
        _ => {
            // Windows covering j are i ∈ [0, j]: one running sum.
            let mut acc = NONE;
            for j in 0..n {
                let (yv, c) = win(j);
                acc = sm.add(acc, yv, c);
                xbar[j] += sm.apply(acc, sigma * x[j]);
            }
            return;
        }
    };
    // A width of 0 would never advance the block loop below.
    debug_assert!(w >= 1, "window width 0");
    let (pq, rest) = rows.split_at_mut(n);
    let (pa, rest) = rest.split_at_mut(n);
    let (sq, rest) = rest.split_at_mut(n);
    let sa = &mut rest[..n];
    let mut k0 = 0;
    while k0 < n {
        let k1 = (k0 + w).min(n);
        let mut acc = NONE;
        for i in k0..k1 {
            let (yv, c) = win(i);
            acc = sm.add(acc, yv, c);
            (pq[i], pa[i]) = (acc.q, acc.a);
        }
        let mut acc = NONE;
        for i in (k0..k1).rev() {
            let (yv, c) = win(i);
            acc = sm.add(acc, yv, c);
            (sq[i], sa[i]) = (acc.q, acc.a);
        }
        debug_assert!(k1 > k0, "the block loop advances");
        k0 = k1;
    }
    // Windows covering j: [j + 1 − w, j] = prefix of j's block, plus the previous block's
    // suffix from j + 1 − w unless that is j's own block start.
    let mut k0 = 0;
    for j in 0..n {
        if j == k0 + w {
            k0 = j;
        }
        let mut acc = Adj { q: pq[j], a: pa[j] };
        if j + 1 > w && j + 1 - w < k0 {
            let i = j + 1 - w;
            acc = sm.join_adj(acc, Adj { q: sq[i], a: sa[i] });
        }
        xbar[j] += sm.apply(acc, sigma * x[j]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const N: usize = 24;

    fn sample(i: usize) -> f32 {
        ((i * 7) % 5) as f32 * 0.3 - (i % 3) as f32
    }

    /// Flat `σ max_β(σ x[i ..= min(i + w − 1, n − 1)])` in f64.
    fn brute(beta: f64, sigma: f64, x: &[f32], i: usize, w: usize) -> f64 {
        let win = &x[i..(i + w).min(x.len())];
        let m = win
            .iter()
            .fold(f64::NEG_INFINITY, |m, &v| m.max(sigma * v as f64));
        let s: f64 = win
            .iter()
            .map(|&v| (beta * (sigma * v as f64 - m)).exp())
            .sum();
        sigma * (m + s.ln() / beta)
    }

    #[test]
    fn sliding_and_its_derivative_match_flat_softmax() {
        let x: [f32; N] = core::array::from_fn(sample);
        let obar: [f32; N] = core::array::from_fn(|i| ((i * 5) % 7) as f32 - 3.0);
        let sm = Smooth::new(3.0).unwrap();
        let (mut y, mut out) = ([0.0; N], [0.0; N]);
        let mut rows = [0.0; 4 * N];
        for sigma in [1.0f32, -1.0] {
            for n in 1..=N {
                for w in 1..=n + 1 {
                    let x = &x[..n];
                    sliding(sm, sigma, x, &mut y[..n], &mut rows[..3 * n], w);
                    for i in 0..n {
                        let want = brute(3.0, sigma as f64, x, i, w);
                        assert!((y[i] as f64 - want).abs() < 1e-5, "{n} {w} {i}");
                    }
                    for a in 0..3 {
                        // out[t] = y[t + a]; x̄_j = Σ_t ō[t] · softmax weight of j in window t + a.
                        for t in 0..n {
                            out[t] = if t + a < n { y[t + a] } else { f32::NAN };
                        }
                        let mut xbar = [0.0f32; N];
                        window_vjp(
                            sm,
                            sigma,
                            x,
                            &out[..n],
                            a,
                            Some(w),
                            &obar,
                            &mut xbar,
                            &mut rows,
                        );
                        for j in 0..n {
                            let mut want = 0.0f64;
                            for t in 0..n.saturating_sub(a) {
                                let i = t + a;
                                if i <= j && j < i + w {
                                    let yi = brute(3.0, sigma as f64, x, i, w);
                                    let z = sigma as f64 * (x[j] as f64 - yi);
                                    want += obar[t] as f64 * (3.0 * z).exp();
                                }
                            }
                            assert!((xbar[j] as f64 - want).abs() < 1e-4, "{n} {w} {a} {j}");
                        }
                    }
                }
            }
        }
    }
}
