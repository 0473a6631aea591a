//! [`super::gemv_t_many`]'s products with AVX registers written out (x86-64 builds with AVX).
//!
//! Each `__m256` holds one row's (or one adjoint's) eight [`LANES`] partial sums, so every
//! lane is [`super::dot`]'s: `s[l] += x[l] · y[l]` over the chunks in order, a multiply then
//! an add, never fused. Written with `safe_arch`'s safe wrappers: from plain arrays, LLVM
//! spread the partial sums of several rows and adjoints over 2-float halves of registers.

use super::{LANES, cut_chunks, dot, finish};
use safe_arch::{add_m256, m256, mul_m256, zeroed_m256};

/// Rows per pass.
const ROWS: usize = 6;

/// [`super::gemv_t_many`] for `B` adjoints of equal length `n` (a multiple of nothing in
/// particular; the tails go through [`finish`]) and `dx` of equal length: six rows at a
/// time, taken by two adjoints at once (twelve partial-sum registers, six row loads and two
/// adjoint loads per eight-float chunk), every pair of adjoints in turn while the rows are in
/// L1. A last odd adjoint and the rows after the last six go through [`dot`]. The bits are
/// [`dot`]'s.
#[inline]
pub(super) fn gemv_t_many<const B: usize>(dx: &mut [&mut [f32]; B], w: &[f32], dy: &[&[f32]; B]) {
    let n = dy.first().map_or(0, |d| d.len());
    let ni = dx.first().map_or(0, |d| d.len());
    let nc = n / LANES;
    let Some(ys) = cut_chunks(dy, nc) else {
        return;
    };
    let mut rows = w.chunks_exact(n);
    let mut i = 0;
    while i + ROWS <= ni {
        let group: [Option<&[f32]>; ROWS] = core::array::from_fn(|_| rows.next());
        if group.iter().any(Option::is_none) {
            return;
        }
        let group = group.map(|r| r.unwrap_or(&[]));
        let Some(xs) = cut_chunks(&group, nc) else {
            return;
        };
        let mut b = 0;
        while b + 2 <= B {
            let s = rows_by_two(&xs, ys[b], ys[b + 1]);
            for (r, row) in group.iter().enumerate() {
                let tail = row.as_chunks::<LANES>().1;
                for (j, sj) in [(b, &s[r][0]), (b + 1, &s[r][1])] {
                    if let Some(v) = dx[j].get_mut(i + r) {
                        *v = finish(sj, tail, dy[j].as_chunks::<LANES>().1);
                    }
                }
            }
            b += 2;
        }
        if b < B {
            for (r, row) in group.iter().enumerate() {
                if let Some(v) = dx[b].get_mut(i + r) {
                    *v = dot(row, dy[b]);
                }
            }
        }
        i += ROWS;
    }
    for (r, row) in rows.enumerate() {
        for (d, y) in dx.iter_mut().zip(dy) {
            if let Some(v) = d.get_mut(i + r) {
                *v = dot(row, y);
            }
        }
    }
}

/// The partial sums of rows `xs` (each `nc` chunks) against two adjoints `p`, `q` (as long):
/// `[row][adjoint]`.
#[inline(always)]
fn rows_by_two(
    xs: &[&[[f32; LANES]]; ROWS],
    p: &[[f32; LANES]],
    q: &[[f32; LANES]],
) -> [[[f32; LANES]; 2]; ROWS] {
    let nc = p.len().min(q.len());
    let xs = xs.map(|x| x.get(..nc).unwrap_or(&[]));
    let z = zeroed_m256();
    let mut acc = [[z; 2]; ROWS];
    if xs.iter().all(|x| x.len() == nc) {
        for (k, (pk, qk)) in p.iter().zip(q).enumerate() {
            let (pv, qv) = (m256::from_array(*pk), m256::from_array(*qk));
            for (a, x) in acc.iter_mut().zip(&xs) {
                let Some(xk) = x.get(k) else {
                    continue;
                };
                let xv = m256::from_array(*xk);
                a[0] = add_m256(a[0], mul_m256(xv, pv));
                a[1] = add_m256(a[1], mul_m256(xv, qv));
            }
        }
    }
    acc.map(|a| a.map(m256::to_array))
}
