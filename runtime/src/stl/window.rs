//! Sliding-window aggregation in O(n) for any window length: van Herk / Gil–Werman for the
//! exact min/max (the smooth algebra overrides it with [`super::lse`]), and the offset window of
//! the temporal operators on top.
//!
//! The signal is cut into blocks of `w` samples. Within each block a prefix scan `g` and a suffix
//! scan `h` are taken; the window `[i, i + w − 1]` is the suffix of `i`'s block joined with the
//! prefix of the next block up to `i + w − 1`: `y[i] = join(h[i], g[i + w − 1])` (or `h[i]` alone
//! at a block start, or when the clipped window ends in `i`'s own block). Three joins per sample,
//! whatever `w`.

use super::algebra::Agg;

/// Rows of `n` floats that [`Agg::sliding`] and [`window`] may use as scratch.
pub(crate) const WINDOW_ROWS: usize = 3;

/// `y[i] = join x[i ..= n − 1]`.
pub(crate) fn vh_suffix<O: Agg>(o: O, x: &[f32], y: &mut [f32]) {
    let n = x.len();
    let mut acc = x[n - 1];
    y[n - 1] = acc;
    for i in (0..n - 1).rev() {
        acc = o.join(x[i], acc);
        y[i] = acc;
    }
}

/// `y[i] = join x[i ..= min(i + w − 1, n − 1)]` for `w ≥ 1`; uses `rows[..n]` as scratch.
pub(crate) fn vh_sliding<O: Agg>(o: O, x: &[f32], y: &mut [f32], rows: &mut [f32], w: usize) {
    // A width of 0 would never advance the block loops below.
    debug_assert!(w >= 1, "window width 0");
    let n = x.len();
    if w >= n {
        return vh_suffix(o, x, y);
    }
    let g = &mut rows[..n];
    // Block prefix scans into g, suffix scans into y.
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
        y[k1 - 1] = acc;
        for j in (k0..k1 - 1).rev() {
            acc = o.join(x[j], acc);
            y[j] = acc;
        }
        debug_assert!(k1 > k0, "the block loop advances");
        k0 = k1;
    }
    // Full windows [i, i + w − 1], i not a block start: slice zips so the host vectorises.
    let full = n - w + 1;
    let mut k0 = 0;
    while k0 < full {
        let k1 = (k0 + w).min(full);
        let ys = &mut y[k0 + 1..k1];
        let gs = &g[k0 + w..k1 + w - 1];
        for (yi, &ge) in ys.iter_mut().zip(gs) {
            *yi = o.join(*yi, ge);
        }
        let next = k0 + w;
        debug_assert!(next > k0, "the window loop advances");
        k0 = next;
    }
    // Clipped windows [i, n − 1] that end in a later block than i's.
    let last = (n - 1) / w * w;
    let ge = g[n - 1];
    for yi in &mut y[full.min(last)..last] {
        *yi = o.join(*yi, ge);
    }
}

/// `out[t] = join x[t + a ..= min(t + a + w − 1, n − 1)]` (`w = None`: up to `n − 1`), and
/// `O::ID` where the window is empty (`t + a > n − 1`). `rows` holds [`WINDOW_ROWS`] rows of `n`.
pub(crate) fn window<O: Agg>(
    o: O,
    x: &[f32],
    out: &mut [f32],
    a: usize,
    w: Option<usize>,
    rows: &mut [f32],
) {
    let n = x.len();
    if a >= n {
        out.fill(O::ID);
        return;
    }
    match w {
        None => o.suffix(x, out),
        Some(w) => o.sliding(x, out, rows, w),
    }
    if a > 0 {
        out.copy_within(a.., 0);
        out[n - a..].fill(O::ID);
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
        let mut g = [0.0; 120];
        for n in 1..=40 {
            for a in 0..n + 2 {
                for w in (1..n + 3).map(Some).chain([None]) {
                    window(Max, &x[..n], &mut out[..n], a, w, &mut g[..3 * n]);
                    assert_eq!(out[..n], brute(Max, &x[..n], a, w)[..n], "{n} {a} {w:?}");
                    window(Min, &x[..n], &mut out[..n], a, w, &mut g[..3 * n]);
                    assert_eq!(out[..n], brute(Min, &x[..n], a, w)[..n], "{n} {a} {w:?}");
                }
            }
        }
    }
}
