//! [`super::gemv_t_many`]'s products with AVX-512 registers written out (x86-64 builds with
//! AVX-512F; AVX builds have `avx`).
//!
//! Written with `safe_arch`'s safe wrappers rather than left to LLVM's vectoriser, for the
//! reasons of the forward kernel (`x86`). A multiply, then an add, never fused, and every
//! sum in [`dot`]'s order, so every result keeps its bits.

use super::{LANES, Lines, add_tail, cut_chunks, dot};
use safe_arch::{
    add_m512, cast_m256_to_m512, cast_to_m512_from_m512i, cast_to_m512i_from_m512,
    insert_m256_to_m512, load_m512, m256, m512, m512i, mul_m512, permute2_i32_m512i,
    set_splat_m512,
};

/// Chunks of an adjoint pair interleaved on the stack: 512 outputs (NH = 128's four gates).
const MAX_CHUNKS: usize = 64;

/// [`super::gemv_t_many`] for `B` adjoints as long as each row of every `w` (`n`), for each
/// `(dx, w)` of `targets`: `dx[b][i] = dot(w_i, dy[b])`, bit for bit.
///
/// A register holds one row's eight partial sums of [`dot`] against two adjoints, one in each
/// 256-bit half: the adjoints are interleaved in pairs on the stack once for every target
/// (`[dy_a chunk k | dy_b chunk k]`), each row chunk is loaded into both halves, and four
/// rows go against two pairs at once (or eight rows against one pair): eight accumulators,
/// enough independent add chains for both add pipes. An odd last adjoint is paired with
/// itself. Returns `false`, doing nothing, where `n` is above 512.
#[inline]
pub(super) fn gemv_t_many<const B: usize, const K: usize>(
    mut targets: [(&mut [&mut [f32]; B], &[f32]); K],
    dy: &[&[f32]; B],
) -> bool {
    let n = dy.first().map_or(0, |d| d.len());
    let nc = n / LANES;
    let Some(ys) = cut_chunks(dy, nc).filter(|_| nc <= MAX_CHUNKS && B > 0) else {
        return false;
    };
    if nc <= 16 {
        groups::<B, K, 16>(&mut targets, dy, &ys, n);
    } else {
        groups::<B, K, MAX_CHUNKS>(&mut targets, dy, &ys, n);
    }
    true
}

/// [`gemv_t_many`] with the interleaved adjoints in a buffer of `CH` chunks (at least `n / 8`):
/// sized to the shape, so that a short product does not clear a long buffer.
#[inline(always)]
fn groups<const B: usize, const K: usize, const CH: usize>(
    targets: &mut [(&mut [&mut [f32]; B], &[f32]); K],
    dy: &[&[f32]; B],
    ys: &[&[[f32; LANES]]; B],
    n: usize,
) {
    let nc = n / LANES;
    let last = B.saturating_sub(1);
    let mut b = 0;
    while b < B {
        let pairs = [
            [b, (b + 1).min(last)],
            [(b + 2).min(last), (b + 3).min(last)],
        ];
        let mut inter = Lines([[[0.0f32; 2 * LANES]; 2]; CH]);
        for (k, ik) in inter.0.iter_mut().enumerate().take(nc) {
            for (v, pair) in ik.iter_mut().zip(&pairs) {
                let (lo, hi) = v.split_at_mut(LANES);
                lo.copy_from_slice(&ys[pair[0]][k]);
                hi.copy_from_slice(&ys[pair[1]][k]);
            }
        }
        let inter = &inter.0[..nc];
        if b + 2 < B {
            let outs = outputs::<2>(pairs);
            for (dx, w) in targets.iter_mut() {
                rows_against::<B, 2, 4>(dx, w, dy, inter, &outs, n);
            }
        } else {
            let outs = outputs::<1>(pairs);
            for (dx, w) in targets.iter_mut() {
                rows_against::<B, 1, 8>(dx, w, dy, inter, &outs, n);
            }
        }
        b += 4;
    }
}

/// The outputs of a pass of [`rows_against`] over the first `P` of `pairs`, as (lane of
/// [`lane_sums`], row, adjoint): lane `j` is row `j / 2 / P`, pair `j / 2 % P`, half `j % 2`;
/// each adjoint once (an adjoint repeated to fill a pair is written from its first lane).
#[inline(always)]
fn outputs<const P: usize>(pairs: [[usize; 2]; 2]) -> heapless::Vec<(usize, usize, usize), 16> {
    let adjoint = |j: usize| pairs[j / 2 % P][j % 2];
    let mut outs = heapless::Vec::new();
    for j in 0..16 {
        let first = (0..j).all(|k| k / 2 / P != j / 2 / P || adjoint(k) != adjoint(j));
        if first {
            // 16 lanes, 16 places: never full.
            let _ = outs.push((j, j / 2 / P, adjoint(j)));
        }
    }
    outs
}

/// Rows of `w` `R` at a time against the first `P` adjoint pairs interleaved as `inter`,
/// `R · P` = 8 accumulators, then one row at a time; writes the `outs` ([`outputs`]) of
/// their `dx`.
#[inline(always)]
fn rows_against<const B: usize, const P: usize, const R: usize>(
    dx: &mut [&mut [f32]; B],
    w: &[f32],
    dy: &[&[f32]; B],
    inter: &[[[f32; 2 * LANES]; 2]],
    outs: &[(usize, usize, usize)],
    n: usize,
) {
    const { assert!(R * P == 8) };
    let nc = inter.len();
    let ni = dx.first().map_or(0, |d| d.len());
    let tails = dy.map(|y| y.as_chunks::<LANES>().1);
    let mut i = 0;
    let mut rows = w.chunks_exact(n);
    while i < ni {
        let group: [Option<&[f32]>; R] = core::array::from_fn(|_| rows.next());
        let k = group.iter().take_while(|r| r.is_some()).count();
        if k == R {
            let group = group.map(|r| r.unwrap_or(&[]));
            let Some(chunks) = cut_chunks(&group, nc) else {
                return;
            };
            let mut s = [[set_splat_m512(0.0); P]; R];
            for (c, y) in inter.iter().enumerate() {
                let yv: [m512; P] = core::array::from_fn(|p| load_m512(&y[p]));
                for (sr, rc) in s.iter_mut().zip(&chunks) {
                    let half = m256::from_array(rc[c]);
                    let wv = insert_m256_to_m512::<1>(cast_m256_to_m512(half), half);
                    for (sp, &yp) in sr.iter_mut().zip(&yv) {
                        *sp = add_m512(*sp, mul_m512(wv, yp));
                    }
                }
            }
            let v: [m512; 8] = core::array::from_fn(|j| s[j / P][j % P]);
            let sums = lane_sums(v).to_array();
            for &(j, r, b) in outs {
                let rt = group[r].as_chunks::<LANES>().1;
                if let Some(o) = dx.get_mut(b).and_then(|d| d.get_mut(i + r)) {
                    *o = if rt.is_empty() {
                        sums[j]
                    } else {
                        add_tail(sums[j], rt, tails[b])
                    };
                }
            }
            i += R;
            continue;
        }
        for (r, row) in group.iter().take(k).enumerate() {
            for &(_, _, b) in outs.iter().filter(|o| o.1 == 0) {
                if let (Some(v), Some(y), Some(row)) =
                    (dx.get_mut(b).and_then(|d| d.get_mut(i + r)), dy.get(b), row)
                {
                    *v = dot(row, y);
                }
            }
        }
        return;
    }
}

/// [`super::lane_sum`] of the sixteen 8-lane halves of `v` at once: lane `j` of the result is
/// the lane sum of half `j % 2` of `v[j / 2]`, by the same additions of the same operands
/// (`t_l = s_l + s_{l+4}`, `u_0 = t_0 + t_2`, `u_1 = t_1 + t_3`, then `u_0 + u_1`), so with
/// the same bits.
#[inline(always)]
fn lane_sums(v: [m512; 8]) -> m512 {
    // Lanes `idx` of the 32 of `a` then `b`, then their pairwise sums.
    fn pick(a: m512, b: m512, lo: [i32; 16], hi: [i32; 16]) -> m512 {
        let (a, b) = (cast_to_m512i_from_m512(a), cast_to_m512i_from_m512(b));
        let x = permute2_i32_m512i(a, m512i::from(lo), b);
        let y = permute2_i32_m512i(a, m512i::from(hi), b);
        add_m512(cast_to_m512_from_m512i(x), cast_to_m512_from_m512i(y))
    }
    // [a's half 0 t_0..t_3, half 1, b's half 0, half 1].
    const T_LO: [i32; 16] = [0, 1, 2, 3, 8, 9, 10, 11, 16, 17, 18, 19, 24, 25, 26, 27];
    const T_HI: [i32; 16] = [4, 5, 6, 7, 12, 13, 14, 15, 20, 21, 22, 23, 28, 29, 30, 31];
    // For each group of four t's: (u_0, u_1).
    const U_LO: [i32; 16] = [0, 1, 4, 5, 8, 9, 12, 13, 16, 17, 20, 21, 24, 25, 28, 29];
    const U_HI: [i32; 16] = [2, 3, 6, 7, 10, 11, 14, 15, 18, 19, 22, 23, 26, 27, 30, 31];
    // For each (u_0, u_1): u_0 + u_1.
    const E: [i32; 16] = [0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30];
    const O: [i32; 16] = [1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31];
    let t = [0, 1, 2, 3].map(|k| pick(v[2 * k], v[2 * k + 1], T_LO, T_HI));
    let u = [0, 1].map(|k| pick(t[2 * k], t[2 * k + 1], U_LO, U_HI));
    pick(u[0], u[1], E, O)
}
