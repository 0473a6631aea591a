//! [`super::gemv_acc_packed`] with x86-64 vector registers written out: SSE (4 lanes), AVX
//! (8) or AVX-512 (16), the widest the build targets.
//!
//! Written with `safe_arch`'s safe wrappers rather than left to LLVM's vectoriser, which keeps
//! or loses a block's accumulators in registers by heuristics that differ between vector
//! units: from plain arrays, four samples' accumulators under AVX-512 and two under SSE2 were
//! kept on the stack and updated one float at a time (`bench/results.md`). A multiply, then an
//! add, never fused, in the order of the portable kernel, so every result keeps its bits.

use super::{PACK, PackRow};

/// The operations the kernel needs from one vector register of `W` lanes.
pub(super) trait Vector: Copy {
    /// Lanes.
    const W: usize;
    /// All lanes `x`.
    fn splat(x: f32) -> Self;
    /// The first `W` values of `s` (zeros where `s` is shorter).
    fn load(s: &[f32]) -> Self;
    /// Writes the lanes to the first `W` values of `s` (as many as fit).
    fn store(self, s: &mut [f32]);
    /// Lane-wise `self + o`, rounded once.
    fn add(self, o: Self) -> Self;
    /// Lane-wise `self · o`, rounded once.
    fn mul(self, o: Self) -> Self;
}

macro_rules! vector {
    ($t:ident, $w:literal, $splat:ident, $add:ident, $mul:ident) => {
        impl Vector for safe_arch::$t {
            const W: usize = $w;
            #[inline(always)]
            fn splat(x: f32) -> Self {
                safe_arch::$splat(x)
            }
            #[inline(always)]
            fn load(s: &[f32]) -> Self {
                Self::from_array(s.first_chunk::<$w>().copied().unwrap_or([0.0; $w]))
            }
            #[inline(always)]
            fn store(self, s: &mut [f32]) {
                if let Some(c) = s.first_chunk_mut::<$w>() {
                    *c = self.to_array();
                }
            }
            #[inline(always)]
            fn add(self, o: Self) -> Self {
                safe_arch::$add(self, o)
            }
            #[inline(always)]
            fn mul(self, o: Self) -> Self {
                safe_arch::$mul(self, o)
            }
        }
    };
}

vector!(m128, 4, set_splat_m128, add_m128, mul_m128);
#[cfg(target_feature = "avx")]
vector!(m256, 8, set_splat_m256, add_m256, mul_m256);
#[cfg(target_feature = "avx512f")]
vector!(m512, 16, set_splat_m512, add_m512, mul_m512);

/// The widest vector the build targets.
#[cfg(target_feature = "avx512f")]
pub(super) type Widest = safe_arch::m512;
/// The widest vector the build targets.
#[cfg(all(target_feature = "avx", not(target_feature = "avx512f")))]
pub(super) type Widest = safe_arch::m256;
/// The widest vector the build targets.
#[cfg(not(target_feature = "avx"))]
pub(super) type Widest = safe_arch::m128;

/// Accumulator registers per pass: eight independent add chains, enough to keep two add pipes
/// busy through their latency, and with the weights and a broadcast within 16 registers.
const ACC: usize = 8;

/// [`super::gemv_acc_packed`]: `ys[b] += [w_ih; w_hh]ᵀ [xs[b]; hs[b]]` from the packed copy
/// `p`, each output's sum over the `x` rows then the `h` rows in order. A pass keeps [`ACC`]
/// vectors of accumulators in registers: `ACC / B` per sample, as whole blocks of [`PACK`]
/// outputs or a part of one. Returns `false`, doing nothing, unless every `ys[b]` has the
/// `4·NH` outputs of `p`'s blocks.
#[inline]
pub(super) fn packed<V: Vector, const B: usize, const NI: usize, const NH: usize>(
    ys: &mut [&mut [f32]; B],
    p: &[PackRow],
    xs: &[&[f32; NI]; B],
    hs: &[&[f32; NH]; B],
) -> bool {
    let nq = p.len() / (NI + NH);
    if B == 0 || ys.iter().any(|y| y.len() != nq * PACK) {
        return false;
    }
    // Vectors per block, and per sample in a pass: `q_step` whole blocks of `nv` vectors, or
    // `nv` vectors of one block at a time.
    let per_block = PACK / V::W;
    let per = (ACC / B).max(1);
    let (q_step, nv) = if per >= per_block {
        ((per / per_block).min(4), per_block)
    } else {
        (1, per)
    };
    let pass = |ys: &mut [&mut [f32]; B], q: usize, q_step: usize| {
        macro_rules! at {
            ($q:literal, $nv:literal) => {
                for v0 in (0..per_block).step_by($nv) {
                    blocks::<V, B, NI, NH, $q, $nv>(ys, p, xs, hs, q, v0);
                }
            };
        }
        match (q_step, nv) {
            (4, 2) => at!(4, 2),
            (2, 2) => at!(2, 2),
            (2, 4) => at!(2, 4),
            (_, 8) => at!(1, 8),
            (_, 4) => at!(1, 4),
            (_, 2) => at!(1, 2),
            _ => at!(1, 1),
        }
    };
    let mut q = 0;
    while q + q_step <= nq {
        pass(ys, q, q_step);
        q += q_step;
    }
    while q < nq {
        pass(ys, q, 1);
        q += 1;
    }
    true
}

/// Vectors `v0 .. v0 + NV` of blocks `q0 .. q0 + Q` of [`packed`] for every sample, their
/// accumulators in registers.
#[inline(always)]
fn blocks<
    V: Vector,
    const B: usize,
    const NI: usize,
    const NH: usize,
    const Q: usize,
    const NV: usize,
>(
    ys: &mut [&mut [f32]; B],
    p: &[PackRow],
    xs: &[&[f32; NI]; B],
    hs: &[&[f32; NH]; B],
    q0: usize,
    v0: usize,
) {
    let nr = NI + NH;
    let Some(rows) = p.get(q0 * nr..(q0 + Q) * nr) else {
        return;
    };
    if (v0 + NV) * V::W > PACK {
        return;
    }
    let blk: [&[PackRow]; Q] = core::array::from_fn(|j| &rows[j * nr..(j + 1) * nr]);
    let col = |j: usize, v: usize| (q0 + j) * PACK + (v0 + v) * V::W;
    let mut acc = [[[V::splat(0.0); NV]; Q]; B];
    for (a, y) in acc.iter_mut().zip(ys.iter()) {
        for (j, aj) in a.iter_mut().enumerate() {
            for (v, av) in aj.iter_mut().enumerate() {
                *av = V::load(y.get(col(j, v)..).unwrap_or(&[]));
            }
        }
    }
    let mut step = |r: usize, inputs: [f32; B]| {
        let w: [[V; NV]; Q] = core::array::from_fn(|j| {
            let row = &blk[j][r].0;
            core::array::from_fn(|v| V::load(&row[(v0 + v) * V::W..]))
        });
        for (a, &x) in acc.iter_mut().zip(&inputs) {
            let s = V::splat(x);
            for (aj, wj) in a.iter_mut().zip(&w) {
                for (av, &wv) in aj.iter_mut().zip(wj) {
                    *av = av.add(wv.mul(s));
                }
            }
        }
    };
    for i in 0..NI {
        step(i, core::array::from_fn(|b| xs[b][i]));
    }
    for k in 0..NH {
        step(NI + k, core::array::from_fn(|b| hs[b][k]));
    }
    for (a, y) in acc.iter().zip(ys.iter_mut()) {
        for (j, aj) in a.iter().enumerate() {
            for (v, av) in aj.iter().enumerate() {
                if let Some(s) = y.get_mut(col(j, v)..) {
                    av.store(s);
                }
            }
        }
    }
}
