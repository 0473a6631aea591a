//! The paper's image encoder: `Conv2d(C→C1, K, stride 4, pad 4) → BatchNorm2d (eval) → ReLU →
//! MaxPool2d(4) → Conv2d(C1→1, K, stride 4, pad 4)`, flattened to the code `[f32; NE]`.
//!
//! Shapes are const generics: image `C × S × S`, conv1 output `C1 × S1 × S1`, pool output
//! `C1 × SP × SP`, conv2 output `S2 × S2 = NE`, checked at compile time:
//! `S1 = (S + 8 − K)/4 + 1`, `SP = ⌊S1/4⌋`, `S2 = (SP + 8 − K)/4 + 1`, `NE = S2²`.
//! The paper's configuration is [`PaperCnn`] (4×480×480 → 4×121×121 → 4×30×30 → 8×8).
//!
//! Intermediates live in a caller-owned [`CnnScratch`] (≈ 234 KB for the paper's sizes).
//! The VJP recomputes BatchNorm, ReLU and the max-pool choice (ties: first in row-major window
//! order wins; ReLU′(0) = 0) from the stored conv1 output.

use crate::nn::{ParamSet, act};

/// Stride of both convolutions.
pub const CONV_STRIDE: usize = 4;
/// Zero padding of both convolutions (each side).
pub const CONV_PAD: usize = 4;
/// Max-pool kernel and stride (floor mode).
pub const POOL: usize = 4;
/// BatchNorm epsilon (PyTorch's default).
pub const BN_EPS: f32 = 1e-5;

/// A read-only CNN encoder: `Conv2d(C→C1, K, stride 4, pad 4) → BatchNorm2d (eval) → ReLU →
/// MaxPool2d(4) → Conv2d(C1→1, K, stride 4, pad 4)`, flattened row-major to `[f32; NE]`.
///
/// Const parameters: image `C × S × S`, conv1 output `C1 × S1 × S1`, pool output
/// `C1 × SP × SP`, conv2 output `S2 × S2`; compile-time checks require
/// `S1 = (S + 8 − K)/4 + 1`, `SP = ⌊S1/4⌋`, `S2 = (SP + 8 − K)/4 + 1`, `NE = S2²`.
/// [`PaperCnn`] is the paper's configuration (4×480×480 → 4×121×121 → 4×30×30 → 8×8).
/// Intermediates live in a caller-owned [`CnnScratch`]. Max-pool ties go to the first element
/// of the window in row-major order; ReLU′(0) = 0.
///
/// Weight layouts are PyTorch's: `conv1_w[co][ci][ky][kx]`, `conv2_w[ci][ky][kx]` (the single
/// output channel dropped).
#[derive(Clone, Copy, Debug)]
pub struct Cnn<
    'a,
    const C: usize,
    const S: usize,
    const C1: usize,
    const K: usize,
    const S1: usize,
    const SP: usize,
    const S2: usize,
    const NE: usize,
> {
    /// First convolution's weights.
    pub conv1_w: &'a [[[[f32; K]; K]; C]; C1],
    /// First convolution's bias.
    pub conv1_b: &'a [f32; C1],
    /// BatchNorm scale γ (`weight`).
    pub bn_weight: &'a [f32; C1],
    /// BatchNorm shift β (`bias`).
    pub bn_bias: &'a [f32; C1],
    /// BatchNorm running mean.
    pub bn_mean: &'a [f32; C1],
    /// BatchNorm running variance.
    pub bn_var: &'a [f32; C1],
    /// Second convolution's weights.
    pub conv2_w: &'a [[[f32; K]; K]; C1],
    /// Second convolution's bias.
    pub conv2_b: &'a [f32; 1],
}

/// The paper's encoder: 4×480×480 image, k = 8, 4 channels, code 8×8 = 64.
pub type PaperCnn<'a> = Cnn<'a, 4, 480, 4, 8, 121, 30, 8, 64>;
/// Scratch for [`PaperCnn`].
pub type PaperCnnScratch = CnnScratch<4, 121, 30>;

/// Caller-owned intermediates of the CNN: written by the forward, read by the VJP.
#[derive(Clone, Debug, PartialEq)]
pub struct CnnScratch<const C1: usize, const S1: usize, const SP: usize> {
    /// Conv1 output (before BatchNorm).
    pub conv1: [[[f32; S1]; S1]; C1],
    /// Max-pool output (after BatchNorm and ReLU).
    pub pool: [[[f32; SP]; SP]; C1],
    /// Adjoint of `pool` (used by the VJP).
    pub dpool: [[[f32; SP]; SP]; C1],
}

impl<const C1: usize, const S1: usize, const SP: usize> CnnScratch<C1, S1, SP> {
    /// All zeros (usable in a `static`).
    pub const fn zeros() -> Self {
        CnnScratch {
            conv1: [[[0.0; S1]; S1]; C1],
            pool: [[[0.0; SP]; SP]; C1],
            dpool: [[[0.0; SP]; SP]; C1],
        }
    }
}

/// `size_of::<CnnScratch<c1, s1, sp>>()`.
pub const fn cnn_scratch_bytes(c1: usize, s1: usize, sp: usize) -> usize {
    use crate::footprint::{floats, mul};
    floats(mul(c1, mul(s1, s1).saturating_add(mul(2, mul(sp, sp)))))
}

/// Input index for output index `o` and kernel tap `k`, or `None` in the zero padding.
#[inline]
fn tap(o: usize, k: usize, n: usize) -> Option<usize> {
    let p = o * CONV_STRIDE + k;
    if p < CONV_PAD || p - CONV_PAD >= n {
        None
    } else {
        Some(p - CONV_PAD)
    }
}

/// The output indices `lo..hi` (of `m`) whose tap `k` lands inside an input of side `n`.
#[inline]
fn tap_range(k: usize, n: usize, m: usize) -> core::ops::Range<usize> {
    let lo = CONV_PAD.saturating_sub(k).div_ceil(CONV_STRIDE);
    let hi = (CONV_PAD + n).saturating_sub(k).div_ceil(CONV_STRIDE);
    lo..if hi < m { hi } else { m }
}

/// BatchNorm (eval form) of one channel: `(z − mean) · inv_std · γ + β`.
#[derive(Clone, Copy)]
struct Bn {
    mean: f32,
    inv_std: f32,
    gamma: f32,
    beta: f32,
}

impl Bn {
    #[inline]
    fn normalise(&self, z: f32) -> f32 {
        (z - self.mean) * self.inv_std
    }

    #[inline]
    fn apply(&self, z: f32) -> f32 {
        self.normalise(z) * self.gamma + self.beta
    }
}

impl<
    const C: usize,
    const S: usize,
    const C1: usize,
    const K: usize,
    const S1: usize,
    const SP: usize,
    const S2: usize,
    const NE: usize,
> Cnn<'_, C, S, C1, K, S1, SP, S2, NE>
{
    const SHAPES_OK: () = {
        assert!(K >= 1, "kernel size must be at least 1");
        assert!(
            K <= S + 2 * CONV_PAD,
            "conv1 kernel larger than the padded image"
        );
        assert!(
            S1 == (S + 2 * CONV_PAD - K) / CONV_STRIDE + 1,
            "S1 must be conv1's output side"
        );
        assert!(SP == S1 / POOL, "SP must be ⌊S1 / 4⌋");
        assert!(SP >= 1, "pool output is empty");
        assert!(
            K <= SP + 2 * CONV_PAD,
            "conv2 kernel larger than the padded pool output"
        );
        assert!(
            S2 == (SP + 2 * CONV_PAD - K) / CONV_STRIDE + 1,
            "S2 must be conv2's output side"
        );
        assert!(NE == S2 * S2, "NE must be S2 · S2");
    };

    fn bn(&self, co: usize) -> Bn {
        Bn {
            mean: self.bn_mean[co],
            inv_std: 1.0 / libm::sqrtf(self.bn_var[co] + BN_EPS),
            gamma: self.bn_weight[co],
            beta: self.bn_bias[co],
        }
    }

    /// Position `(y, x)` in conv1's output and BatchNorm value of the first maximum in pool
    /// window `(py, px)` of channel `co`.
    #[inline]
    fn pool_argmax(conv1: &[[f32; S1]; S1], bn: &Bn, py: usize, px: usize) -> (usize, usize, f32) {
        let (y0, x0) = (py * POOL, px * POOL);
        let mut best = (y0, x0, bn.apply(conv1[y0][x0]));
        for y in y0..y0 + POOL {
            for x in x0..x0 + POOL {
                let v = bn.apply(conv1[y][x]);
                if v > best.2 {
                    best = (y, x, v);
                }
            }
        }
        best
    }

    /// Encodes `image` (channels × rows × columns; any pixel type convertible to `f32`, e.g.
    /// `u8` 0/1 masks) into `code` (row-major S2 × S2), keeping intermediates in `scratch`.
    pub fn forward<P: Copy + Into<f32>>(
        &self,
        image: &[[[P; S]; S]; C],
        scratch: &mut CnnScratch<C1, S1, SP>,
        code: &mut [f32; NE],
    ) {
        let () = Self::SHAPES_OK;
        // conv1: each output accumulates over (ci, ky, kx) in index order, after the bias.
        for co in 0..C1 {
            let out = &mut scratch.conv1[co];
            for row in out.iter_mut() {
                row.fill(self.conv1_b[co]);
            }
            for ci in 0..C {
                for ky in 0..K {
                    for kx in 0..K {
                        let w = self.conv1_w[co][ci][ky][kx];
                        for oy in 0..S1 {
                            let Some(iy) = tap(oy, ky, S) else { continue };
                            let src = &image[ci][iy];
                            for ox in tap_range(kx, S, S1) {
                                let ix = ox * CONV_STRIDE + kx - CONV_PAD;
                                out[oy][ox] += w * src[ix].into();
                            }
                        }
                    }
                }
            }
        }
        // BatchNorm → ReLU → max-pool (ReLU after the max: same value, first-wins ties).
        for co in 0..C1 {
            let bn = self.bn(co);
            for py in 0..SP {
                for px in 0..SP {
                    let (_, _, v) = Self::pool_argmax(&scratch.conv1[co], &bn, py, px);
                    scratch.pool[co][py][px] = act::relu(v);
                }
            }
        }
        // conv2 (one output channel).
        code.fill(self.conv2_b[0]);
        for ci in 0..C1 {
            for ky in 0..K {
                for kx in 0..K {
                    let w = self.conv2_w[ci][ky][kx];
                    for oy in 0..S2 {
                        let Some(iy) = tap(oy, ky, SP) else { continue };
                        for ox in 0..S2 {
                            if let Some(ix) = tap(ox, kx, SP) {
                                code[oy * S2 + ox] += w * scratch.pool[ci][iy][ix];
                            }
                        }
                    }
                }
            }
        }
    }

    /// Reverse mode: given the `image` and `scratch` of the forward and the code adjoint
    /// `dcode`, accumulates the gradients of every trainable tensor into `grad` (the BatchNorm
    /// running statistics get none). Uses `scratch.dpool`.
    pub fn vjp<P: Copy + Into<f32>>(
        &self,
        image: &[[[P; S]; S]; C],
        scratch: &mut CnnScratch<C1, S1, SP>,
        dcode: &[f32; NE],
        grad: &mut CnnParams<C, C1, K>,
    ) {
        let () = Self::SHAPES_OK;
        // conv2: bias, weights, and the adjoint of the pool output.
        for &d in dcode {
            grad.conv2_b[0] += d;
        }
        for plane in scratch.dpool.iter_mut() {
            for row in plane.iter_mut() {
                row.fill(0.0);
            }
        }
        for ci in 0..C1 {
            for ky in 0..K {
                for kx in 0..K {
                    let w = self.conv2_w[ci][ky][kx];
                    let mut gw = 0.0;
                    for oy in 0..S2 {
                        let Some(iy) = tap(oy, ky, SP) else { continue };
                        for ox in 0..S2 {
                            if let Some(ix) = tap(ox, kx, SP) {
                                let d = dcode[oy * S2 + ox];
                                gw += d * scratch.pool[ci][iy][ix];
                                scratch.dpool[ci][iy][ix] += w * d;
                            }
                        }
                    }
                    grad.conv2_w[ci][ky][kx] += gw;
                }
            }
        }
        // Max-pool → ReLU → BatchNorm → conv1: only each window's first maximum gets a gradient.
        for co in 0..C1 {
            let bn = self.bn(co);
            for py in 0..SP {
                for px in 0..SP {
                    let (y, x, v) = Self::pool_argmax(&scratch.conv1[co], &bn, py, px);
                    // ReLU′ is 0 at and below 0 (and where the forward pass gave 0 for NaN).
                    if act::relu_grad_from_output(act::relu(v)) == 0.0 {
                        continue;
                    }
                    let g = scratch.dpool[co][py][px];
                    grad.bn_bias[co] += g;
                    grad.bn_weight[co] += g * bn.normalise(scratch.conv1[co][y][x]);
                    let dz = g * bn.gamma * bn.inv_std;
                    grad.conv1_b[co] += dz;
                    for ci in 0..C {
                        for ky in 0..K {
                            let Some(iy) = tap(y, ky, S) else { continue };
                            for kx in 0..K {
                                if let Some(ix) = tap(x, kx, S) {
                                    grad.conv1_w[co][ci][ky][kx] += dz * image[ci][iy][ix].into();
                                }
                            }
                        }
                    }
                }
            }
        }
    }
}

/// Owned parameters (or gradient accumulator) of a [`Cnn`]; independent of the image size.
#[derive(Clone, Debug, PartialEq)]
pub struct CnnParams<const C: usize, const C1: usize, const K: usize> {
    /// First convolution's weights `[co][ci][ky][kx]`.
    pub conv1_w: [[[[f32; K]; K]; C]; C1],
    /// First convolution's bias.
    pub conv1_b: [f32; C1],
    /// BatchNorm scale γ.
    pub bn_weight: [f32; C1],
    /// BatchNorm shift β.
    pub bn_bias: [f32; C1],
    /// BatchNorm running mean (a buffer, not trained).
    pub bn_mean: [f32; C1],
    /// BatchNorm running variance (a buffer, not trained).
    pub bn_var: [f32; C1],
    /// Second convolution's weights `[ci][ky][kx]`.
    pub conv2_w: [[[f32; K]; K]; C1],
    /// Second convolution's bias.
    pub conv2_b: [f32; 1],
}

impl<const C: usize, const C1: usize, const K: usize> CnnParams<C, C1, K> {
    /// All zeros (usable in a `static`; as weights, set `bn_var` before use).
    pub const fn zeros() -> Self {
        CnnParams {
            conv1_w: [[[[0.0; K]; K]; C]; C1],
            conv1_b: [0.0; C1],
            bn_weight: [0.0; C1],
            bn_bias: [0.0; C1],
            bn_mean: [0.0; C1],
            bn_var: [0.0; C1],
            conv2_w: [[[0.0; K]; K]; C1],
            conv2_b: [0.0; 1],
        }
    }

    /// A read-only view for an image size given by the view's type.
    pub fn view<
        const S: usize,
        const S1: usize,
        const SP: usize,
        const S2: usize,
        const NE: usize,
    >(
        &self,
    ) -> Cnn<'_, C, S, C1, K, S1, SP, S2, NE> {
        Cnn {
            conv1_w: &self.conv1_w,
            conv1_b: &self.conv1_b,
            bn_weight: &self.bn_weight,
            bn_bias: &self.bn_bias,
            bn_mean: &self.bn_mean,
            bn_var: &self.bn_var,
            conv2_w: &self.conv2_w,
            conv2_b: &self.conv2_b,
        }
    }
}

/// Tensor indices of the BatchNorm running statistics in [`CnnParams`]'s [`ParamSet`] order.
const BN_BUFFERS: [usize; 2] = [4, 5];

impl<const C: usize, const C1: usize, const K: usize> ParamSet for CnnParams<C, C1, K> {
    const TENSORS: usize = 8;

    fn tensor(&self, i: usize) -> &[f32] {
        match i {
            0 => self.conv1_w.as_flattened().as_flattened().as_flattened(),
            1 => &self.conv1_b,
            2 => &self.bn_weight,
            3 => &self.bn_bias,
            4 => &self.bn_mean,
            5 => &self.bn_var,
            6 => self.conv2_w.as_flattened().as_flattened(),
            7 => &self.conv2_b,
            _ => &[],
        }
    }

    fn tensor_mut(&mut self, i: usize) -> &mut [f32] {
        match i {
            0 => self
                .conv1_w
                .as_flattened_mut()
                .as_flattened_mut()
                .as_flattened_mut(),
            1 => &mut self.conv1_b,
            2 => &mut self.bn_weight,
            3 => &mut self.bn_bias,
            4 => &mut self.bn_mean,
            5 => &mut self.bn_var,
            6 => self.conv2_w.as_flattened_mut().as_flattened_mut(),
            7 => &mut self.conv2_b,
            _ => &mut [],
        }
    }

    fn trainable(&self, i: usize) -> bool {
        i < Self::TENSORS && !BN_BUFFERS.contains(&i)
    }
}
