//! Sliding-window aggregation in O(n) for any window length (van Herk / Gil–Werman), and its
//! reverse-mode derivative for the smooth algebra.
//!
//! The signal is cut into blocks of `w` samples. Within each block a prefix scan `g` and a suffix
//! scan `h` are taken; the window `[i, i + w − 1]` is the suffix of `i`'s block joined with the
//! prefix of the next block up to `i + w − 1`: `y[i] = join(h[i], g[i + w − 1])` (or `h[i]` alone
//! at a block start, or when the clipped window ends in `i`'s own block). Three joins per sample,
//! whatever `w`. Any associative, commutative join works, including log-sum-exp.

use super::algebra::{Agg, SmoothAgg};

/// `y[i] = join x[i ..= n − 1]`.
pub(crate) fn suffix<O: Agg>(o: O, x: &[f32], y: &mut [f32]) {
    let n = x.len();
    let mut acc = x[n - 1];
    y[n - 1] = acc;
    for i in (0..n - 1).rev() {
        acc = o.join(x[i], acc);
        y[i] = acc;
    }
}

/// Prefix scan `g` and suffix scan `h` inside every block of `w` samples.
fn block_scans<O: Agg>(o: O, x: &[f32], g: &mut [f32], h: &mut [f32], w: usize) {
    let n = x.len();
    let mut k0 = 0;
    while k0 < n {
        let k1 = (k0 + w).min(n);
        let mut acc = x[k0];
        g[k0] = acc;
        for j in k0 + 1..k1 {
            acc = o.join(acc, x[j]);
            g[j] = acc;
        }
        let mut acc = x[k1 - 1];
        h[k1 - 1] = acc;
        for j in (k0..k1 - 1).rev() {
            acc = o.join(x[j], acc);
            h[j] = acc;
        }
        k0 = k1;
    }
}

/// The pairs `(i, e)` for which `y[i] = join(h[i], g[e])`; every other `i` has `y[i] = h[i]`.
/// Full windows end at `e = i + w − 1`; clipped ones at `n − 1` when that lies in a later block.
fn for_each_pair(n: usize, w: usize, mut f: impl FnMut(usize, usize)) {
    let full = n - w + 1;
    let mut k0 = 0;
    while k0 < full {
        for i in k0 + 1..(k0 + w).min(full) {
            f(i, i + w - 1);
        }
        k0 += w;
    }
    let last = (n - 1) / w * w;
    for i in full..last {
        f(i, n - 1);
    }
}

/// `y[i] = join x[i ..= min(i + w − 1, n − 1)]` for `w ≥ 1`; `g` is scratch of length `n`.
pub(crate) fn sliding<O: Agg>(o: O, x: &[f32], y: &mut [f32], g: &mut [f32], w: usize) {
    let n = x.len();
    if w >= n {
        return suffix(o, x, y);
    }
    block_scans(o, x, g, y, w);
    let full = n - w + 1;
    let mut k0 = 0;
    // Written as slice zips (not through `for_each_pair`) so the exact case vectorises.
    while k0 < full {
        let k1 = (k0 + w).min(full);
        let ys = &mut y[k0 + 1..k1];
        let gs = &g[k0 + w..k1 + w - 1];
        for (yi, &ge) in ys.iter_mut().zip(gs) {
            *yi = o.join(*yi, ge);
        }
        k0 += w;
    }
    let last = (n - 1) / w * w;
    let ge = g[n - 1];
    for yi in &mut y[full.min(last)..last] {
        *yi = o.join(*yi, ge);
    }
}

/// `out[t] = join x[t + a ..= min(t + a + w − 1, n − 1)]` (`w = None`: up to `n − 1`), and
/// `O::ID` where the window is empty (`t + a > n − 1`). `g` is scratch of length `n`.
pub(crate) fn window<O: Agg>(
    o: O,
    x: &[f32],
    out: &mut [f32],
    a: usize,
    w: Option<usize>,
    g: &mut [f32],
) {
    let n = x.len();
    if a >= n {
        out.fill(O::ID);
        return;
    }
    match w {
        None => suffix(o, x, out),
        Some(w) => sliding(o, x, out, g, w),
    }
    if a > 0 {
        out.copy_within(a.., 0);
        out[n - a..].fill(O::ID);
    }
}

/// Adds to `xbar` the derivative of `Σ_t obar[t] · out[t]` for `out = window(o, x, a, w)`.
/// `rows` is scratch of length `4 n`.
pub(crate) fn window_vjp<O: SmoothAgg>(
    o: O,
    x: &[f32],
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
    // ybar[i] = obar[i − a]: the adjoint of the unshifted window starting at i.
    let ybar = |i: usize| if i >= a { obar[i - a] } else { 0.0 };
    let w = match w {
        Some(w) if w < n => w,
        _ => {
            // y[i] = join(x[i], y[i + 1]): carry the adjoint forward along the scan.
            let y = &mut rows[..n];
            suffix(o, x, y);
            let mut carry = 0.0;
            for i in 0..n - 1 {
                let tot = ybar(i) + carry;
                let (wx, wy) = o.weights(x[i], y[i + 1]);
                xbar[i] += tot * wx;
                carry = tot * wy;
            }
            xbar[n - 1] += ybar(n - 1) + carry;
            return;
        }
    };
    let (g, rest) = rows.split_at_mut(n);
    let (h, rest) = rest.split_at_mut(n);
    let (gbar, rest) = rest.split_at_mut(n);
    let hbar = &mut rest[..n];
    block_scans(o, x, g, h, w);
    for i in 0..n {
        hbar[i] = ybar(i);
    }
    gbar.fill(0.0);
    for_each_pair(n, w, |i, e| {
        let (wh, wg) = o.weights(h[i], g[e]);
        let yb = hbar[i];
        hbar[i] = yb * wh;
        gbar[e] += yb * wg;
    });
    let mut k0 = 0;
    while k0 < n {
        let k1 = (k0 + w).min(n);
        // h[j] = join(x[j], h[j + 1]): adjoints flow from j to j + 1.
        let mut carry = 0.0;
        for j in k0..k1 - 1 {
            let tot = hbar[j] + carry;
            let (wx, wh) = o.weights(x[j], h[j + 1]);
            xbar[j] += tot * wx;
            carry = tot * wh;
        }
        xbar[k1 - 1] += hbar[k1 - 1] + carry;
        // g[j] = join(g[j − 1], x[j]): adjoints flow from j to j − 1.
        let mut carry = 0.0;
        for j in (k0 + 1..k1).rev() {
            let tot = gbar[j] + carry;
            let (wg, wx) = o.weights(g[j - 1], x[j]);
            xbar[j] += tot * wx;
            carry = tot * wg;
        }
        xbar[k0] += gbar[k0] + carry;
        k0 = k1;
    }
}

#[cfg(test)]
mod tests {
    use super::super::algebra::{Max, Min};
    use super::*;

    fn brute<O: Agg>(o: O, x: &[f32], a: usize, w: Option<usize>) -> [f32; 40] {
        let n = x.len();
        let mut out = [0.0; 40];
        for t in 0..n {
            let lo = t + a;
            let hi = match w {
                Some(w) => (lo + w - 1).min(n - 1),
                None => n - 1,
            };
            out[t] = (lo..=hi)
                .filter(|&i| i < n)
                .fold(O::ID, |m, i| o.join(m, x[i]));
        }
        out
    }

    #[test]
    fn matches_brute_force_for_every_length_and_width() {
        let mut x = [0.0f32; 40];
        let mut s = 12345u32;
        for v in x.iter_mut() {
            s = s.wrapping_mul(1_103_515_245).wrapping_add(12345);
            *v = ((s >> 16) % 7) as f32 - 3.0;
        }
        let mut out = [0.0; 40];
        let mut g = [0.0; 40];
        for n in 1..=40 {
            for a in 0..n + 2 {
                for w in (1..n + 3).map(Some).chain([None]) {
                    window(Max, &x[..n], &mut out[..n], a, w, &mut g[..n]);
                    assert_eq!(out[..n], brute(Max, &x[..n], a, w)[..n], "{n} {a} {w:?}");
                    window(Min, &x[..n], &mut out[..n], a, w, &mut g[..n]);
                    assert_eq!(out[..n], brute(Min, &x[..n], a, w)[..n], "{n} {a} {w:?}");
                }
            }
        }
    }
}
