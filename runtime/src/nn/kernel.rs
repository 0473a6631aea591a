//! Fixed-order `f32` kernels shared by the layers.
//!
//! Every result depends only on the inputs, never on the target: element-wise kernels run over
//! outputs in index order with one accumulation per input (the host vectorises them across
//! outputs without changing any lane's order of operations), and reductions use [`LANES`]
//! explicit partial sums combined in a fixed tree. No fused multiply-add is ever used.

#[cfg(all(
    target_arch = "x86_64",
    target_feature = "avx",
    not(target_feature = "avx512f")
))]
mod avx;
#[cfg(all(target_arch = "x86_64", target_feature = "avx512f"))]
mod avx512;
#[cfg(target_arch = "x86_64")]
mod x86;

/// Number of partial sums in [`dot`].
pub const LANES: usize = 8;

/// `y[o] += a · x[o]` for every `o` (`y` and `x` of equal length).
#[inline]
pub fn axpy(y: &mut [f32], a: f32, x: &[f32]) {
    debug_assert_eq!(y.len(), x.len());
    for (yo, &xo) in y.iter_mut().zip(x) {
        *yo += a * xo;
    }
}

// Block sizes for the vector unit the build targets: AVX-512 (32 registers of 16 lanes), AVX2
// (16 of 8), else SSE2 on x86-64 (16 of 4) or 32-bit Arm (32 single registers). None of them
// changes a bit: they only group outputs (or rows) whose sums keep their order either way. Each
// is the fastest measured for its unit (`bench/results.md`, `firmware/PERFORMANCE.md`).
const AVX512: bool = cfg!(target_feature = "avx512f");
const AVX2: bool = cfg!(target_feature = "avx2");

/// The vector unit this build's kernels were compiled for: `avx512`, `avx2`, `avx`, `sse2`,
/// `arm` or `portable` (the bits are the same on every one; only the speed differs).
pub const VECTOR_UNIT: &str = if AVX512 {
    "avx512"
} else if AVX2 {
    "avx2"
} else if cfg!(all(target_arch = "x86_64", target_feature = "avx")) {
    "avx"
} else if cfg!(target_arch = "x86_64") {
    "sse2"
} else if cfg!(target_arch = "arm") {
    "arm"
} else {
    "portable"
};

/// Outputs per block of [`gemv_acc`]: a block's sums stay in registers across all inputs, as
/// many as the unit holds without spilling (on Arm 20, then [`BLOCK2`] for what is left: the
/// fewest instructions of the sizes tried under QEMU).
const BLOCK: usize = if AVX512 {
    128
} else if AVX2 {
    64
} else if cfg!(target_arch = "arm") {
    20
} else {
    16
};
/// Block size of [`gemv_acc`] for the outputs that [`BLOCK`] leaves (on the host `BLOCK`
/// itself, so none; on Arm 12, which at 4 · 128 = 25 · 20 + 12 leaves none); what is left
/// after it goes one [`axpy`] per input.
const BLOCK2: usize = if cfg!(target_arch = "arm") { 12 } else { BLOCK };

/// Outputs per sample per block of [`gemv_acc_many`] (the lock-step products without a packed
/// copy): the accumulators of every sample in registers.
const MANY_BLOCK: usize = if AVX512 { 64 } else { 16 };

/// Rows per pass of [`gemv_t_rows`] in [`gemv_t`] on the host: eight with AVX2 or AVX-512,
/// else four, so that each row's partial sums are independent chains of adds.
const T_ROWS: usize = if AVX2 { 8 } else { 4 };

/// Samples an estimate rolls out in lock step ([`gemv_acc_packed`]'s and [`gemv_acc_many`]'s
/// `B`) when it has a tape for each, and a gradient back-propagates in lock step when it has a
/// gate tape for each too ([`gemv_t_many`]'s `B`): four with AVX2 or AVX-512, each weight
/// loaded once for four samples' products in registers; two with SSE2, whose 16 registers
/// hold no more.
pub const LOCK_STEP: usize = if AVX512 || AVX2 { 4 } else { 2 };

/// `y[o] += Σ_i x[i] · w[i·n + o]`, `n = y.len()`, accumulated over `i` in index order.
///
/// `w` is input-major: row `i` holds the weights from input `i` to every output. Outputs are
/// processed in blocks (16 then 8 on Arm, 16 to 128 on the host by its vector unit) held in
/// registers across all inputs (each output's sum is still `((y + w₀x₀) + w₁x₁) + …`, so
/// blocking changes no bits). Always inlined on Arm, where the caller's constant `n` keeps
/// LLVM from unrolling the row loop.
#[cfg_attr(target_arch = "arm", inline(always))]
#[cfg_attr(not(target_arch = "arm"), inline)]
pub fn gemv_acc(y: &mut [f32], w: &[f32], x: &[f32]) {
    // On Arm, 20 then 12 only where they leave nothing over (4 · 128 outputs); elsewhere 16
    // then 8 (an NH = 32 LSTM's 128: 20-blocks would leave 8 to the slow per-input tail). The
    // caller's constant length folds the choice away.
    if cfg!(target_arch = "arm") && !matches!(y.len() % BLOCK, 0 | BLOCK2) {
        gemv_acc_blocked::<16, 8>(y, w, x);
    } else {
        gemv_acc_blocked::<BLOCK, BLOCK2>(y, w, x);
    }
}

/// [`gemv_acc`] in blocks of `K1` outputs, then of `K2` for what is left, then one [`axpy`]
/// per input, so tests on any target can check each target's blocking.
#[doc(hidden)]
#[inline(always)]
pub fn gemv_acc_blocked<const K1: usize, const K2: usize>(y: &mut [f32], w: &[f32], x: &[f32]) {
    debug_assert_eq!(w.len(), x.len() * y.len());
    let n = y.len();
    if n == 0 {
        return;
    }
    let t0 = gemv_blocks::<K1>(y, 0, w, x);
    let t0 = gemv_blocks::<K2>(y, t0, w, x);
    let tail = &mut y[t0..];
    for (row, &xi) in w.chunks_exact(n).zip(x) {
        axpy(tail, xi, &row[t0..]);
    }
}

/// [`gemv_acc_blocked`]'s outputs from `t0` in blocks of `K`; returns where the blocks end.
#[inline(always)]
fn gemv_blocks<const K: usize>(y: &mut [f32], t0: usize, w: &[f32], x: &[f32]) -> usize {
    let n = y.len();
    let Some(ys) = y.get_mut(t0..) else {
        return t0;
    };
    let (blocks, tail) = ys.as_chunks_mut::<K>();
    for (b, yb) in blocks.iter_mut().enumerate() {
        let mut acc = *yb;
        let c0 = t0 + b * K;
        for (row, &xi) in w.chunks_exact(n).zip(x) {
            let Some(wb) = row.get(c0..c0 + K) else {
                continue;
            };
            for k in 0..K {
                acc[k] += wb[k] * xi;
            }
        }
        *yb = acc;
    }
    n - tail.len()
}

/// Input rows per pass of [`gemv_acc_many`]: their `B` inputs are gathered once for all blocks
/// of outputs, so the inner loop loads no input through a bound check. 64: rollout + ρ at
/// NH = 128, M = 16 took 1.13 ms against 1.17 ms with 32 and 1.13 ms with 96 (the mean of
/// three alternating runs of each; this VM's speed drifted by 15 % across them).
const MANY_ROWS: usize = 64;

/// [`gemv_acc`] for `B` input vectors in one pass over `w`: `ys[b][o] += Σ_i xs[b][i] ·
/// w[i·n + o]`, each weight loaded once for all `B`. Every output's sum is [`gemv_acc`]'s,
/// bit for bit (the same order over `i`; only the outputs are grouped differently).
#[inline]
pub fn gemv_acc_many<const B: usize>(ys: &mut [&mut [f32]; B], w: &[f32], xs: &[&[f32]; B]) {
    let n = ys.first().map_or(0, |y| y.len());
    debug_assert!(ys.iter().all(|y| y.len() == n));
    debug_assert!(xs.iter().all(|x| x.len() * n == w.len()));
    if n == 0 {
        return;
    }
    let nb = n / MANY_BLOCK;
    for (c, wc) in w.chunks(n * MANY_ROWS).enumerate() {
        // The inputs of these rows, gathered once for every block (zero past a short input).
        let mut xt = [[0.0f32; B]; MANY_ROWS];
        for (r, xr) in xt.iter_mut().enumerate() {
            for (v, x) in xr.iter_mut().zip(xs) {
                *v = x.get(c * MANY_ROWS + r).copied().unwrap_or(0.0);
            }
        }
        for b in 0..nb {
            let cols = b * MANY_BLOCK..(b + 1) * MANY_BLOCK;
            let mut acc: [[f32; MANY_BLOCK]; B] = load_block(ys, cols.clone());
            for (row, xr) in wc.chunks_exact(n).zip(&xt) {
                let Some(wb) = row.get(cols.clone()) else {
                    continue;
                };
                for (a, &xi) in acc.iter_mut().zip(xr) {
                    for k in 0..MANY_BLOCK {
                        a[k] += wb[k] * xi;
                    }
                }
            }
            store_block(ys, cols, &acc);
        }
    }
    let t0 = nb * MANY_BLOCK;
    for (y, x) in ys.iter_mut().zip(xs) {
        let Some(yt) = y.get_mut(t0..) else {
            continue;
        };
        for (row, &xi) in w.chunks_exact(n).zip(x.iter()) {
            if let Some(wt) = row.get(t0..) {
                axpy(yt, xi, wt);
            }
        }
    }
}

/// Outputs `cols` of each of the `B` vectors `ys`, as a block of accumulators (zeros where a
/// vector is too short).
#[inline(always)]
fn load_block<const B: usize, const K: usize>(
    ys: &[&mut [f32]; B],
    cols: core::ops::Range<usize>,
) -> [[f32; K]; B] {
    let mut acc = [[0.0f32; K]; B];
    for (a, y) in acc.iter_mut().zip(ys.iter()) {
        if let Some(yb) = y.get(cols.clone()) {
            a.copy_from_slice(yb);
        }
    }
    acc
}

/// Writes a [`load_block`] block back to outputs `cols` (of the vectors long enough).
#[inline(always)]
fn store_block<const B: usize, const K: usize>(
    ys: &mut [&mut [f32]; B],
    cols: core::ops::Range<usize>,
    acc: &[[f32; K]; B],
) {
    for (a, y) in acc.iter().zip(ys.iter_mut()) {
        if let Some(yb) = y.get_mut(cols.clone()) {
            yb.copy_from_slice(a);
        }
    }
}

/// Outputs per block of a packed copy of an LSTM's weights ([`gemv_acc_packed`],
/// `nn::LstmPack`).
pub const PACK: usize = 32;

/// One row of a packed copy (`nn::LstmPack`): the weights from one input to [`PACK`]
/// consecutive gate pre-activations. Aligned to a 64-byte cache line, so that no vector load
/// of a row straddles two lines (the products are bound by their loads; on Zen 3 rollout + ρ
/// at NH = 128, M = 16 took 2.27 against 2.49 ms before the rows were aligned).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(64))]
pub struct PackRow(pub [f32; PACK]);

impl PackRow {
    /// A row of zeros (to size a buffer for `Lstm::pack_into`).
    pub const ZERO: Self = PackRow([0.0; PACK]);
}

impl Default for PackRow {
    fn default() -> Self {
        Self::ZERO
    }
}

/// A buffer aligned to a 64-byte cache line on the host, so that no vector load of it
/// straddles two lines (the M4F has no cache: there it is a plain wrapper).
#[derive(Clone, Copy, Debug)]
#[cfg_attr(not(target_arch = "arm"), repr(C, align(64)))]
pub(crate) struct Lines<T>(pub(crate) T);

/// [`gemv_acc`] of an LSTM's two products at once, from a packed copy `p` of `[w_ih; w_hh]`,
/// for `B` input and hidden vectors: `ys[b][o] += Σ_i xs[b][i] · w_ih[i·n + o]`, then
/// `+= Σ_k hs[b][k] · w_hh[k·n + o]`, in index order, bit for bit two [`gemv_acc`] calls.
///
/// `p` holds the weights in blocks of [`PACK`] outputs: block `q`'s `NI + NH` rows are
/// consecutive, row `r` the weights from input `r` (the `x` then the `h` ones) to outputs
/// `q·PACK ..`, so each block streams from memory in order, where [`gemv_acc`] reads a few
/// floats from rows 2 KiB apart. On x86-64 the block's accumulators are held in vector
/// registers written out (`x86`: SSE, AVX or AVX-512), elsewhere in blocks of 32 outputs for
/// up to three samples and 16 for four or more (the measurements: `bench/results.md`).
#[inline]
pub fn gemv_acc_packed<const B: usize, const NI: usize, const NH: usize>(
    ys: &mut [&mut [f32]; B],
    p: &[PackRow],
    xs: &[&[f32; NI]; B],
    hs: &[&[f32; NH]; B],
) {
    #[cfg(target_arch = "x86_64")]
    if x86::packed::<x86::Widest, B, NI, NH>(ys, p, xs, hs) {
        return;
    }
    if B >= 4 {
        packed_blocks::<B, NI, NH, 16>(ys, p, xs, hs);
    } else {
        packed_blocks::<B, NI, NH, 32>(ys, p, xs, hs);
    }
}

/// [`gemv_acc_packed`] with `SUB` outputs of a block at a time (`SUB` divides [`PACK`]).
/// Outputs of a short `ys` or rows missing from a short `p` are left as they are.
#[inline(always)]
fn packed_blocks<const B: usize, const NI: usize, const NH: usize, const SUB: usize>(
    ys: &mut [&mut [f32]; B],
    p: &[PackRow],
    xs: &[&[f32; NI]; B],
    hs: &[&[f32; NH]; B],
) {
    let xt: [[f32; B]; NI] = core::array::from_fn(|i| core::array::from_fn(|b| xs[b][i]));
    let ht: [[f32; B]; NH] = core::array::from_fn(|k| core::array::from_fn(|b| hs[b][k]));
    for (q, block) in p.chunks_exact(NI + NH).enumerate() {
        let (bx, bh) = block.split_at(NI);
        for s in 0..PACK / SUB {
            let cols = q * PACK + s * SUB..q * PACK + (s + 1) * SUB;
            let mut acc: [[f32; SUB]; B] = load_block(ys, cols.clone());
            for (rows, inputs) in [(bx, &xt[..]), (bh, &ht[..])] {
                for (row, xr) in rows.iter().zip(inputs) {
                    let Some(r) = row.0.as_chunks::<SUB>().0.get(s) else {
                        continue;
                    };
                    for (a, &xi) in acc.iter_mut().zip(xr) {
                        for k in 0..SUB {
                            a[k] += r[k] * xi;
                        }
                    }
                }
            }
            store_block(ys, cols, &acc);
        }
    }
}

/// `dx[i] = Σ_o w[i·n + o] · dy[o]`, `n = dy.len()` (the transpose of [`gemv_acc`]; overwrites
/// `dx`). Each sum is a [`dot`].
///
/// Rows are taken several per pass over `dy`, sharing its loads, with each row's [`LANES`]
/// partial sums as independent chains of adds: two on 32-bit Arm ([`gemv_t_pairs`]: −6 %
/// instructions in a backward rollout under QEMU; four spill the FPU registers), four or
/// eight on the host ([`gemv_t_rows`]; with AVX-512 a full-tape backward rollout at
/// NH = 128, M = 1 took 0.37 ms with eight, 0.50 ms with sixteen). The bits are the same
/// either way.
#[inline]
pub fn gemv_t(dx: &mut [f32], w: &[f32], dy: &[f32]) {
    if cfg!(target_arch = "arm") {
        gemv_t_pairs(dx, w, dy);
    } else if !dy.is_empty() && dy.len() < LANES {
        // Shorter than one chunk (a head's two controls): each sum is [`dot`]'s tail alone.
        // On Zen 3, rollout + backward at NH = 128, M = 16 with a tape per sample: 4.71 ms,
        // against 5.18 ms through [`gemv_t_rows`].
        for (d, row) in dx.iter_mut().zip(w.chunks_exact(dy.len())) {
            *d = finish(&[0.0; LANES], row, dy);
        }
    } else {
        gemv_t_rows::<T_ROWS>(dx, w, dy);
    }
}

/// [`gemv_t`] with `R` rows per pass over `dy` (the tail one row at a time), so tests on any
/// target can check every grouping against [`dot`].
#[doc(hidden)]
#[inline]
pub fn gemv_t_rows<const R: usize>(dx: &mut [f32], w: &[f32], dy: &[f32]) {
    debug_assert_eq!(w.len(), dx.len() * dy.len());
    if dy.is_empty() {
        dx.fill(0.0);
        return;
    }
    let mut rows = w.chunks_exact(dy.len());
    let (groups, rest) = dx.as_chunks_mut::<R>();
    for d in groups {
        let group: [Option<&[f32]>; R] = core::array::from_fn(|_| rows.next());
        if group.iter().any(Option::is_none) {
            return;
        }
        *d = dot_rows(&group.map(|r| r.unwrap_or(&[])), dy);
    }
    for (d, row) in rest.iter_mut().zip(rows) {
        *d = dot(row, dy);
    }
}

/// [`gemv_t`] two rows per pass, written out for Thumb-2 code generation (the general
/// [`gemv_t_rows`] with two rows costs 3 % more instructions in an NH = 32 adapting step).
#[doc(hidden)]
#[inline]
pub fn gemv_t_pairs(dx: &mut [f32], w: &[f32], dy: &[f32]) {
    debug_assert_eq!(w.len(), dx.len() * dy.len());
    if dy.is_empty() {
        dx.fill(0.0);
        return;
    }
    let mut rows = w.chunks_exact(dy.len());
    let (pairs, rest) = dx.as_chunks_mut::<2>();
    for d in pairs {
        let (Some(r0), Some(r1)) = (rows.next(), rows.next()) else {
            return;
        };
        (d[0], d[1]) = dot2(r0, r1, dy);
    }
    for (d, row) in rest.iter_mut().zip(rows) {
        *d = dot(row, dy);
    }
}

/// [`gemv_t`] from the output-major copy `wt` of `w`: `dx[i] = Σ_o wt[o·ni + i] · dy[o]`,
/// `ni = dx.len()`, bit for bit [`gemv_t`]'s (each a [`dot`]).
///
/// Each of [`dot`]'s [`LANES`] partial sums is accumulated like [`gemv_acc`]'s outputs, for a
/// block of inputs at once: lane `l` of inputs `i₀ ..` takes the rows `o ≡ l (mod LANES)` of
/// `wt` in order, each a contiguous run of weights scaled by one `dy[o]`. On the M4F that is
/// a load and a multiply-accumulate per weight, against [`gemv_t_pairs`]' one and a half
/// loads: an NH = 128 recurrent product (128 × 512) takes 152 728 instructions against
/// 180 164 (`cargo run --release --bin kernels` in `firmware/`). The price is the copy, `w`'s
/// size again.
#[inline]
pub fn gemv_t_transposed(dx: &mut [f32], wt: &[f32], dy: &[f32]) {
    gemv_t_transposed_blocked::<T_BLOCK, T_BLOCK2>(dx, wt, dy);
}

/// Inputs per block of [`gemv_t_transposed`], then [`T_BLOCK2`] for what is left: an NH = 128
/// recurrent product under QEMU takes 152 728 instructions with 20 then 8, 153 344 with 21
/// then 1, 153 736 with 16, 154 304 with 18 then 2 and 159 368 with 24 then 8.
const T_BLOCK: usize = 20;
/// Block size of [`gemv_t_transposed`] for the inputs that [`T_BLOCK`] leaves.
const T_BLOCK2: usize = 8;

/// [`gemv_t_transposed`] in blocks of `K1` inputs, then of `K2`, then one input at a time.
#[doc(hidden)]
#[inline(always)]
pub fn gemv_t_transposed_blocked<const K1: usize, const K2: usize>(
    dx: &mut [f32],
    wt: &[f32],
    dy: &[f32],
) {
    let ni = dx.len();
    debug_assert_eq!(wt.len(), ni * dy.len());
    if ni == 0 {
        return;
    }
    let i0 = t_blocks::<K1>(dx, 0, wt, dy);
    let i0 = t_blocks::<K2>(dx, i0, wt, dy);
    let nc = dy.len() / LANES;
    let (dyc, dyr) = dy.as_chunks::<LANES>();
    for (i, d) in dx.iter_mut().enumerate().skip(i0) {
        let mut s = [0.0f32; LANES];
        for (rows, yc) in wt.chunks_exact(LANES * ni).zip(&dyc[..nc]) {
            for l in 0..LANES {
                s[l] += rows.get(l * ni + i).copied().unwrap_or(0.0) * yc[l];
            }
        }
        *d = t_finish(&s, wt, dyr, (nc * LANES, ni, i));
    }
}

/// [`gemv_t_transposed_blocked`]'s inputs from `i0` in blocks of `K`; returns where the
/// blocks end.
#[inline(always)]
fn t_blocks<const K: usize>(dx: &mut [f32], i0: usize, wt: &[f32], dy: &[f32]) -> usize {
    let ni = dx.len();
    let Some(ds) = dx.get_mut(i0..) else {
        return i0;
    };
    let nc = dy.len() / LANES;
    let (dyc, dyr) = dy.as_chunks::<LANES>();
    let (blocks, tail) = ds.as_chunks_mut::<K>();
    for (b, db) in blocks.iter_mut().enumerate() {
        let c0 = i0 + b * K;
        let mut part = [[0.0f32; K]; LANES];
        for (l, acc) in part.iter_mut().enumerate() {
            let mut a = [0.0f32; K];
            for (rows, yc) in wt.chunks_exact(LANES * ni).zip(&dyc[..nc]) {
                let Some(wb) = rows.get(l * ni + c0..l * ni + c0 + K) else {
                    continue;
                };
                let y = yc[l];
                for r in 0..K {
                    a[r] += wb[r] * y;
                }
            }
            *acc = a;
        }
        for (r, d) in db.iter_mut().enumerate() {
            let s: [f32; LANES] = core::array::from_fn(|l| part[l][r]);
            *d = t_finish(&s, wt, dyr, (nc * LANES, ni, c0 + r));
        }
    }
    ni - tail.len()
}

/// The end of input `i`'s sum in [`gemv_t_transposed`]: the lanes `s` by [`lane_sum`], then
/// the outputs from `o0` (the tail `dyr` beyond the last full chunk) in index order.
#[inline(always)]
fn t_finish(s: &[f32; LANES], wt: &[f32], dyr: &[f32], (o0, ni, i): (usize, usize, usize)) -> f32 {
    let mut v = lane_sum(s);
    for (o, &y) in dyr.iter().enumerate() {
        v += wt.get((o0 + o) * ni + i).copied().unwrap_or(0.0) * y;
    }
    v
}

/// [`gemv_t`] for `B` adjoints in one pass over `w`: `dx[b][i] = Σ_o w[i·n + o] · dy[b][o]`,
/// each a [`dot`] bit for bit, each weight loaded once for all `B` (a backward pass over `B`
/// rollouts in lock step). With AVX-512 or AVX the partial sums are held in registers written
/// out (`avx512`, `avx`; up to 512 outputs); elsewhere [`gemv_t_many_rows`].
#[inline]
pub fn gemv_t_many<const B: usize>(dx: &mut [&mut [f32]; B], w: &[f32], dy: &[&[f32]; B]) {
    if !uniform(dx, dy) {
        for (d, y) in dx.iter_mut().zip(dy) {
            gemv_t(d, w, y);
        }
        return;
    }
    if !simd_t_many([(dx, w)], dy) {
        gemv_t_many_rows::<B, T_ROWS>(dx, w, dy);
    }
}

/// [`gemv_t_many`] of two matrices against the same adjoints (an LSTM's `w_hh` and `w_ih`):
/// the bits of two calls; with AVX or AVX-512 the adjoints are interleaved once for both (the
/// short `w_ih` product would otherwise cost as much again in interleaving as in products).
#[inline]
pub fn gemv_t_many2<'a, const B: usize>(
    dx: &mut [&'a mut [f32]; B],
    w: &[f32],
    dx2: &mut [&'a mut [f32]; B],
    w2: &[f32],
    dy: &[&[f32]; B],
) {
    if uniform(dx, dy) && uniform(dx2, dy) && simd_t_many([(dx, w), (dx2, w2)], dy) {
        return;
    }
    gemv_t_many(dx, w, dy);
    gemv_t_many(dx2, w2, dy);
}

/// Whether the adjoints `dy` are non-empty and of one length, and the outputs `dx` of one.
fn uniform<const B: usize>(dx: &[&mut [f32]; B], dy: &[&[f32]; B]) -> bool {
    let n = dy.first().map_or(0, |d| d.len());
    let ni = dx.first().map_or(0, |d| d.len());
    n != 0 && dy.iter().all(|d| d.len() == n) && dx.iter().all(|d| d.len() == ni)
}

/// The transposed products of `targets` against uniform adjoints `dy` ([`uniform`]) by the
/// build's vector kernel (`avx512` or `avx`); `false`, doing nothing, where there is none or
/// it does not take the shape.
#[inline]
#[allow(unused_variables)]
fn simd_t_many<const B: usize, const K: usize>(
    targets: [(&mut [&mut [f32]; B], &[f32]); K],
    dy: &[&[f32]; B],
) -> bool {
    #[cfg(all(target_arch = "x86_64", target_feature = "avx512f"))]
    return avx512::gemv_t_many(targets, dy);
    #[cfg(all(
        target_arch = "x86_64",
        target_feature = "avx",
        not(target_feature = "avx512f")
    ))]
    return avx::gemv_t_many(targets, dy);
    #[allow(unreachable_code)]
    false
}

/// [`gemv_t_many`] `R` rows at a time, each group taken by every adjoint in turn
/// ([`dot_rows`], as [`gemv_t_rows`]): the group's rows come from L2 for the first adjoint and
/// from L1 for the others, and each adjoint's loop is [`gemv_t_rows`]' vectorised one. (Four
/// adjoints' partial sums in registers from plain arrays vectorised badly with AVX2, in
/// 2-float halves: a gradient at NH = 128, M = 4 with a tape per sample took 3.3 ms, against
/// 2.0 ms one sample at a time and 1.95 ms this way.) Every `dx[b][i]` is a [`dot`], bit for
/// bit.
#[doc(hidden)]
#[inline]
pub fn gemv_t_many_rows<const B: usize, const R: usize>(
    dx: &mut [&mut [f32]; B],
    w: &[f32],
    dy: &[&[f32]; B],
) {
    let n = dy.first().map_or(0, |d| d.len());
    if n == 0 {
        for d in dx.iter_mut() {
            d.fill(0.0);
        }
        return;
    }
    let mut rows = w.chunks_exact(n);
    let mut i = 0;
    loop {
        let group: [Option<&[f32]>; R] = core::array::from_fn(|_| rows.next());
        let k = group.iter().take_while(|r| r.is_some()).count();
        if k == R {
            let group = group.map(|r| r.unwrap_or(&[]));
            for (d, y) in dx.iter_mut().zip(dy) {
                if let Some(dr) = d.get_mut(i..i + R) {
                    dr.copy_from_slice(&dot_rows(&group, y));
                }
            }
            i += R;
            continue;
        }
        for (r, row) in group.iter().take(k).enumerate() {
            for (d, y) in dx.iter_mut().zip(dy) {
                if let (Some(v), Some(row)) = (d.get_mut(i + r), row) {
                    *v = dot(row, y);
                }
            }
        }
        return;
    }
}

/// Each slice's first `nc` full chunks of [`LANES`], or `None` if one is shorter.
#[inline]
fn cut_chunks<'a, const K: usize>(
    v: &[&'a [f32]; K],
    nc: usize,
) -> Option<[&'a [[f32; LANES]]; K]> {
    let c = v.map(|x| x.as_chunks::<LANES>().0.get(..nc));
    if c.iter().any(Option::is_none) {
        return None;
    }
    Some(c.map(|x| x.unwrap_or(&[])))
}

/// Rank-one update `w[i·n + o] += x[i] · dy[o]`, `n = dy.len()` (weight gradient of a dense
/// layer).
#[inline]
pub fn ger_acc(w: &mut [f32], x: &[f32], dy: &[f32]) {
    debug_assert_eq!(w.len(), x.len() * dy.len());
    if dy.is_empty() {
        return;
    }
    for (row, &xi) in w.chunks_exact_mut(dy.len()).zip(x) {
        axpy(row, xi, dy);
    }
}

/// `y[o] = a[o] + b[o]` for every `o` (all of equal length). On Arm in chunks of 16, whose
/// loads take immediate offsets (the LSTM bias sum: an NH = 128 gate evaluation under QEMU
/// 186 128 → 183 756 instructions); on the host one loop, which it vectorises (in chunks,
/// rollout + ρ at NH = 128, M = 16 took 1.41–1.53 ms against 1.09–1.14 ms).
#[inline]
pub fn add_to(y: &mut [f32], a: &[f32], b: &[f32]) {
    debug_assert!(y.len() == a.len() && y.len() == b.len());
    if !cfg!(target_arch = "arm") {
        return add_each(y, a, b);
    }
    let (yc, yr) = y.as_chunks_mut::<16>();
    let (ac, ar) = a.as_chunks::<16>();
    let (bc, br) = b.as_chunks::<16>();
    for ((yk, ak), bk) in yc.iter_mut().zip(ac).zip(bc) {
        for l in 0..16 {
            yk[l] = ak[l] + bk[l];
        }
    }
    add_each(yr, ar, br);
}

/// [`add_to`] one element at a time.
#[inline]
fn add_each(y: &mut [f32], a: &[f32], b: &[f32]) {
    for ((yo, &ao), &bo) in y.iter_mut().zip(a).zip(b) {
        *yo = ao + bo;
    }
}

/// `y[o] += x[o]` for every `o`.
#[inline]
pub fn add_assign(y: &mut [f32], x: &[f32]) {
    debug_assert_eq!(y.len(), x.len());
    for (yo, &xo) in y.iter_mut().zip(x) {
        *yo += xo;
    }
}

/// `Σ_k a[k] · b[k]` in a fixed order: lane `l` of [`LANES`] partial sums takes the products
/// with `k ≡ l (mod LANES)` in index order; the lanes are combined as
/// `((s0+s4)+(s2+s6)) + ((s1+s5)+(s3+s7))`; the tail beyond the last full chunk is then added
/// in index order. Identical code on every target, so identical bits.
#[inline]
pub fn dot(a: &[f32], b: &[f32]) -> f32 {
    debug_assert_eq!(a.len(), b.len());
    let (ca, ra) = a.as_chunks::<LANES>();
    let (cb, rb) = b.as_chunks::<LANES>();
    let mut s = [0.0f32; LANES];
    for (xa, xb) in ca.iter().zip(cb) {
        for l in 0..LANES {
            s[l] += xa[l] * xb[l];
        }
    }
    finish(&s, ra, rb)
}

/// `[dot(rows[0], b), …]`, bit for bit, with one pass over `b`. Every row must be as long as
/// `b`, as [`gemv_t_rows`] passes them (otherwise each row is a separate [`dot`]).
#[inline]
fn dot_rows<const R: usize>(rows: &[&[f32]; R], b: &[f32]) -> [f32; R] {
    let (cb, rb) = b.as_chunks::<LANES>();
    // Each row cut to `b`'s full chunks, so the loop below needs no check per row.
    let Some(chunks) = cut_chunks(rows, cb.len()) else {
        return rows.map(|r| dot(r, b));
    };
    let mut s = [[0.0f32; LANES]; R];
    for (k, xb) in cb.iter().enumerate() {
        for (sr, c) in s.iter_mut().zip(&chunks) {
            let x = &c[k];
            for l in 0..LANES {
                sr[l] += x[l] * xb[l];
            }
        }
    }
    core::array::from_fn(|r| finish(&s[r], rows[r].as_chunks::<LANES>().1, rb))
}

/// `(dot(a0, b), dot(a1, b))`, bit for bit, with one pass over `b`.
#[inline]
fn dot2(a0: &[f32], a1: &[f32], b: &[f32]) -> (f32, f32) {
    debug_assert!(a0.len() == b.len() && a1.len() == b.len());
    let (c0, r0) = a0.as_chunks::<LANES>();
    let (c1, r1) = a1.as_chunks::<LANES>();
    let (cb, rb) = b.as_chunks::<LANES>();
    let mut s = [0.0f32; LANES];
    let mut t = [0.0f32; LANES];
    for ((x0, x1), xb) in c0.iter().zip(c1).zip(cb) {
        for l in 0..LANES {
            s[l] += x0[l] * xb[l];
            t[l] += x1[l] * xb[l];
        }
    }
    let (mut p, mut q) = (lane_sum(&s), lane_sum(&t));
    for ((&x0, &x1), &y) in r0.iter().zip(r1).zip(rb) {
        p += x0 * y;
        q += x1 * y;
    }
    (p, q)
}

/// The fixed tree of [`dot`]'s partial sums.
#[inline]
fn lane_sum(s: &[f32; LANES]) -> f32 {
    ((s[0] + s[4]) + (s[2] + s[6])) + ((s[1] + s[5]) + (s[3] + s[7]))
}

/// The end of a [`dot`]: its partial sums `s` combined by [`lane_sum`], then the tails `ta`,
/// `tb` beyond the last full chunks added in index order.
#[inline]
fn finish(s: &[f32; LANES], ta: &[f32], tb: &[f32]) -> f32 {
    add_tail(lane_sum(s), ta, tb)
}

/// `r` plus the products of the tails `ta`, `tb` in index order (the end of [`finish`]).
#[inline]
fn add_tail(mut r: f32, ta: &[f32], tb: &[f32]) -> f32 {
    for (&x, &y) in ta.iter().zip(tb) {
        r += x * y;
    }
    r
}
