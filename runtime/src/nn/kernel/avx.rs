//! [`super::gemv_t_many`]'s products with AVX registers written out (x86-64 builds with AVX).
//!
//! Each `m256` holds one row's partial sums against one adjoint, the eight [`LANES`] of
//! [`super::dot`]: `s[l] += x[l] · y[l]` over the chunks in order, a multiply then an add,
//! never fused, so every result is [`super::dot`]'s bit for bit. Written with `safe_arch`'s
//! safe wrappers: from plain arrays, LLVM spread the partial sums of several rows and
//! adjoints over 2-float halves of registers. Each pass's eight sums are then combined in
//! registers ([`lane_sums`]), the same additions as [`super::dot`]'s.
//!
//! The loop is bound by its loads (two rows and four adjoints per eight products): in a
//! scratch loop of its shape on Zen 3, 45.5 G multiply-adds/s with the data 64-byte aligned
//! against 37.1 G/s where the loads straddle cache lines, so the interleaved adjoints sit in
//! a [`Lines`] buffer (host weights are aligned too: `LstmParams`).

use super::{LANES, Lines, add_tail, cut_chunks, dot, finish};
use safe_arch::{add_m256, m256, mul_m256, permute2z_m256, shuffle_m256, zeroed_m256};

/// Adjoints per pass: two rows against four adjoints keep 8 partial-sum registers, 4 adjoint
/// and 1 row register live (of 16). On Zen 3 an NH = 128 recurrent product (128 × 512) for
/// four adjoints took 2.0 µs per adjoint, against 2.4 µs with six rows by two adjoints
/// (12 + 2 + 1 registers) and 2.9 µs with three rows by four (17: spills).
const GROUP: usize = 4;

/// Chunks of an adjoint interleaved on the stack: 512 outputs (NH = 128's four gates).
const MAX_CHUNKS: usize = 64;

/// [`super::gemv_t_many`] for `B` adjoints as long as each row of every `w` (`n`), for each
/// `(dx, w)` of `targets` (the `dx` of one target of equal length): the adjoints in groups of
/// [`GROUP`], each group's chunks interleaved on the stack once for every target, then two
/// rows at a time against the whole group; adjoints left over one at a time, the last odd row
/// through [`dot`]. Returns `false`, doing nothing, where `n` is above 512.
#[inline]
pub(super) fn gemv_t_many<const B: usize, const K: usize>(
    mut targets: [(&mut [&mut [f32]; B], &[f32]); K],
    dy: &[&[f32]; B],
) -> bool {
    let n = dy.first().map_or(0, |d| d.len());
    let nc = n / LANES;
    let Some(ys) = cut_chunks(dy, nc).filter(|_| nc <= MAX_CHUNKS) else {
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
    let mut b = 0;
    while b + GROUP <= B {
        let mut inter = Lines([[[0.0f32; LANES]; GROUP]; CH]);
        let inter = &mut inter.0;
        for (k, ik) in inter.iter_mut().enumerate().take(nc) {
            for (g, v) in ik.iter_mut().enumerate() {
                if let Some(c) = ys.get(b + g).and_then(|y| y.get(k)) {
                    *v = *c;
                }
            }
        }
        let group: [usize; GROUP] = core::array::from_fn(|g| b + g);
        for (dx, w) in targets.iter_mut() {
            pairs(dx, w, dy, &inter[..nc], group, n);
        }
        b += GROUP;
    }
    while b < B {
        let mut inter = Lines([[[0.0f32; LANES]; 1]; CH]);
        let inter = &mut inter.0;
        for (ik, c) in inter.iter_mut().zip(ys[b]) {
            ik[0] = *c;
        }
        for (dx, w) in targets.iter_mut() {
            pairs(dx, w, dy, &inter[..nc], [b], n);
        }
        b += 1;
    }
}

/// Rows of `w` two at a time against the adjoints `group` of `dy`, whose full chunks are
/// `inter` (`inter[k][g]`); writes their `dx`.
#[inline(always)]
fn pairs<const B: usize, const G: usize>(
    dx: &mut [&mut [f32]; B],
    w: &[f32],
    dy: &[&[f32]; B],
    inter: &[[[f32; LANES]; G]],
    group: [usize; G],
    n: usize,
) {
    let nc = inter.len();
    let ni = dx.first().map_or(0, |d| d.len());
    let tails = group.map(|b| dy.get(b).map_or(&[][..], |y| y.as_chunks::<LANES>().1));
    let mut rows = w.chunks_exact(n);
    let mut i = 0;
    while i + 2 <= ni {
        let (Some(r0), Some(r1)) = (rows.next(), rows.next()) else {
            return;
        };
        let Some([x0, x1]) = cut_chunks(&[r0, r1], nc) else {
            return;
        };
        let z = zeroed_m256();
        let (mut s0, mut s1) = ([z; G], [z; G]);
        for ((a, c), y) in x0.iter().zip(x1).zip(inter) {
            let (a, c) = (m256::from_array(*a), m256::from_array(*c));
            for g in 0..G {
                let yv = m256::from_array(y[g]);
                s0[g] = add_m256(s0[g], mul_m256(a, yv));
                s1[g] = add_m256(s1[g], mul_m256(c, yv));
            }
        }
        if let (Ok(a), Ok(c)) = (
            <[m256; 4]>::try_from(&s0[..]),
            <[m256; 4]>::try_from(&s1[..]),
        ) {
            // The eight sums at once (vector `4 r + g`: row `r` against adjoint `g`).
            let v = [a[0], a[1], a[2], a[3], c[0], c[1], c[2], c[3]];
            for (&j, sum) in SUM_ORDER.iter().zip(lane_sums(v).to_array()) {
                let (r, g) = (j / 4, j % 4);
                let tail = if r == 0 { r0 } else { r1 }.as_chunks::<LANES>().1;
                let out = group
                    .get(g)
                    .and_then(|&b| dx.get_mut(b))
                    .and_then(|d| d.get_mut(i + r));
                if let (Some(v), Some(yt)) = (out, tails.get(g)) {
                    *v = add_tail(sum, tail, yt);
                }
            }
        } else {
            for (r, (s, row)) in [(s0, r0), (s1, r1)].into_iter().enumerate() {
                let tail = row.as_chunks::<LANES>().1;
                for ((&b, sg), yt) in group.iter().zip(s).zip(tails) {
                    if let Some(v) = dx.get_mut(b).and_then(|d| d.get_mut(i + r)) {
                        *v = finish(&sg.to_array(), tail, yt);
                    }
                }
            }
        }
        i += 2;
    }
    for (r, row) in rows.enumerate() {
        for &b in &group {
            if let (Some(v), Some(y)) = (dx.get_mut(b).and_then(|d| d.get_mut(i + r)), dy.get(b)) {
                *v = dot(row, y);
            }
        }
    }
}

/// Which of [`lane_sums`]' eight vectors each lane of its result sums.
const SUM_ORDER: [usize; 8] = [0, 2, 4, 6, 1, 3, 5, 7];

/// [`super::lane_sum`] of eight vectors at once: lane `l` of the result is the lane sum of
/// `v[SUM_ORDER[l]]`, by the same additions of the same operands, so with the same bits:
/// `t_l = s_l + s_{l+4}` (the two 128-bit halves), `u_0 = t_0 + t_2`, `u_1 = t_1 + t_3`,
/// then `u_0 + u_1`.
#[inline(always)]
fn lane_sums(v: [m256; 8]) -> m256 {
    // [a's t_0 .. t_3 | b's t_0 .. t_3].
    let halves = |a, b| add_m256(permute2z_m256::<0x20>(a, b), permute2z_m256::<0x31>(a, b));
    let (p01, p23) = (halves(v[0], v[1]), halves(v[2], v[3]));
    let (p45, p67) = (halves(v[4], v[5]), halves(v[6], v[7]));
    // In each 128-bit half: [a's u_0, u_1, b's u_0, u_1].
    let pairs = |a, b| {
        add_m256(
            shuffle_m256::<0b01_00_01_00>(a, b),
            shuffle_m256::<0b11_10_11_10>(a, b),
        )
    };
    let (q0, q1) = (pairs(p01, p23), pairs(p45, p67));
    add_m256(
        shuffle_m256::<0b10_00_10_00>(q0, q1),
        shuffle_m256::<0b11_01_11_01>(q0, q1),
    )
}
