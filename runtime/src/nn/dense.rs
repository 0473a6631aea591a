//! Dense (fully connected) layers: `y = b + Σ_i x[i] · w[i]`, weights input-major.

use super::ParamSet;
use super::kernel::{add_assign, gemv_acc, gemv_t, ger_acc};

/// A read-only dense layer `NI → NO`: `y[o] = b[o] + Σ_i w[i][o] · x[i]`.
///
/// `w` is PyTorch's `weight` transposed (input-major).
#[derive(Clone, Copy, Debug)]
pub struct Dense<'a, const NI: usize, const NO: usize> {
    /// Weights, `w[i][o]`.
    pub w: &'a [[f32; NO]; NI],
    /// Bias.
    pub b: &'a [f32; NO],
}

impl<const NI: usize, const NO: usize> Dense<'_, NI, NO> {
    /// `y = b + Wᵀx` (overwrites `y`).
    #[inline]
    pub fn forward(&self, x: &[f32; NI], y: &mut [f32; NO]) {
        *y = *self.b;
        gemv_acc(y, self.w.as_flattened(), x);
    }

    /// Reverse mode: given the input `x` and the output adjoint `dy`, overwrites `dx` (if
    /// asked) with `W dy` and accumulates `dW += x dyᵀ`, `db += dy` into `grad` (if given).
    #[inline]
    pub fn vjp(
        &self,
        x: &[f32; NI],
        dy: &[f32; NO],
        dx: Option<&mut [f32; NI]>,
        grad: Option<&mut DenseParams<NI, NO>>,
    ) {
        if let Some(dx) = dx {
            gemv_t(dx, self.w.as_flattened(), dy);
        }
        if let Some(g) = grad {
            g.accumulate(x, dy);
        }
    }
}

/// Owned parameters (or gradient accumulator) of a [`Dense`] layer.
#[derive(Clone, Debug, PartialEq)]
pub struct DenseParams<const NI: usize, const NO: usize> {
    /// Weights, `w[i][o]`.
    pub w: [[f32; NO]; NI],
    /// Bias.
    pub b: [f32; NO],
}

/// `size_of::<DenseParams<ni, no>>()`.
pub const fn dense_params_bytes(ni: usize, no: usize) -> usize {
    use crate::footprint::{floats, mul};
    floats(mul(ni, no).saturating_add(no))
}

impl<const NI: usize, const NO: usize> DenseParams<NI, NO> {
    /// All zeros (usable in a `static`).
    pub const fn zeros() -> Self {
        DenseParams {
            w: [[0.0; NO]; NI],
            b: [0.0; NO],
        }
    }

    /// A read-only view for the forward/VJP.
    pub fn view(&self) -> Dense<'_, NI, NO> {
        Dense {
            w: &self.w,
            b: &self.b,
        }
    }

    /// Copies the weights of `v` (e.g. from flash into an adaptable copy in RAM).
    pub fn copy_from(&mut self, v: Dense<'_, NI, NO>) {
        self.w
            .as_flattened_mut()
            .copy_from_slice(v.w.as_flattened());
        self.b.copy_from_slice(v.b);
    }

    /// Gradient accumulation for input `x` and output adjoint `dy`.
    #[inline]
    fn accumulate(&mut self, x: &[f32; NI], dy: &[f32; NO]) {
        ger_acc(self.w.as_flattened_mut(), x, dy);
        add_assign(&mut self.b, dy);
    }
}

impl<const NI: usize, const NO: usize> ParamSet for DenseParams<NI, NO> {
    const TENSORS: usize = 2;

    fn tensor(&self, i: usize) -> &[f32] {
        match i {
            0 => self.w.as_flattened(),
            1 => &self.b,
            _ => &[],
        }
    }

    fn tensor_mut(&mut self, i: usize) -> &mut [f32] {
        match i {
            0 => self.w.as_flattened_mut(),
            1 => &mut self.b,
            _ => &mut [],
        }
    }
}

/// A read-only dense layer over a concatenated input `[a, b]` (`NA + NB → NO`), with the
/// weight split into the rows for `a` and the rows for `b`.
///
/// In PyTorch's column order the first `NA` input columns belong to `a`: with `W` the
/// PyTorch weight (`NO × (NA+NB)`), `wa[i][o] = W[o][i]` and `wb[i][o] = W[o][NA + i]`.
/// Stable Rust cannot write `NA + NB` as a const generic, hence the split.
#[derive(Clone, Copy, Debug)]
pub struct ConcatDense<'a, const NA: usize, const NB: usize, const NO: usize> {
    /// Weights from the first input part, `wa[i][o]`.
    pub wa: &'a [[f32; NO]; NA],
    /// Weights from the second input part, `wb[i][o]`.
    pub wb: &'a [[f32; NO]; NB],
    /// Bias.
    pub b: &'a [f32; NO],
}

impl<const NA: usize, const NB: usize, const NO: usize> ConcatDense<'_, NA, NB, NO> {
    /// `y = b + Waᵀ a + Wbᵀ b` (overwrites `y`; accumulation over `a` first, as in PyTorch's
    /// column order).
    #[inline]
    pub fn forward(&self, a: &[f32; NA], b: &[f32; NB], y: &mut [f32; NO]) {
        *y = *self.b;
        gemv_acc(y, self.wa.as_flattened(), a);
        gemv_acc(y, self.wb.as_flattened(), b);
    }

    /// Reverse mode: overwrites the requested input adjoints `da = Wa dy`, `db = Wb dy` and
    /// accumulates the parameter gradients into `grad` (if given).
    #[inline]
    pub fn vjp(
        &self,
        a: &[f32; NA],
        b: &[f32; NB],
        dy: &[f32; NO],
        da: Option<&mut [f32; NA]>,
        db: Option<&mut [f32; NB]>,
        grad: Option<&mut ConcatDenseParams<NA, NB, NO>>,
    ) {
        if let Some(da) = da {
            gemv_t(da, self.wa.as_flattened(), dy);
        }
        if let Some(db) = db {
            gemv_t(db, self.wb.as_flattened(), dy);
        }
        if let Some(g) = grad {
            ger_acc(g.wa.as_flattened_mut(), a, dy);
            ger_acc(g.wb.as_flattened_mut(), b, dy);
            add_assign(&mut g.b, dy);
        }
    }
}

/// Owned parameters (or gradient accumulator) of a [`ConcatDense`] layer.
#[derive(Clone, Debug, PartialEq)]
pub struct ConcatDenseParams<const NA: usize, const NB: usize, const NO: usize> {
    /// Weights from the first input part.
    pub wa: [[f32; NO]; NA],
    /// Weights from the second input part.
    pub wb: [[f32; NO]; NB],
    /// Bias.
    pub b: [f32; NO],
}

impl<const NA: usize, const NB: usize, const NO: usize> ConcatDenseParams<NA, NB, NO> {
    /// All zeros (usable in a `static`).
    pub const fn zeros() -> Self {
        ConcatDenseParams {
            wa: [[0.0; NO]; NA],
            wb: [[0.0; NO]; NB],
            b: [0.0; NO],
        }
    }

    /// A read-only view for the forward/VJP.
    pub fn view(&self) -> ConcatDense<'_, NA, NB, NO> {
        ConcatDense {
            wa: &self.wa,
            wb: &self.wb,
            b: &self.b,
        }
    }

    /// Copies the weights of `v`.
    pub fn copy_from(&mut self, v: ConcatDense<'_, NA, NB, NO>) {
        self.wa
            .as_flattened_mut()
            .copy_from_slice(v.wa.as_flattened());
        self.wb
            .as_flattened_mut()
            .copy_from_slice(v.wb.as_flattened());
        self.b.copy_from_slice(v.b);
    }
}

impl<const NA: usize, const NB: usize, const NO: usize> ParamSet for ConcatDenseParams<NA, NB, NO> {
    const TENSORS: usize = 3;

    fn tensor(&self, i: usize) -> &[f32] {
        match i {
            0 => self.wa.as_flattened(),
            1 => self.wb.as_flattened(),
            2 => &self.b,
            _ => &[],
        }
    }

    fn tensor_mut(&mut self, i: usize) -> &mut [f32] {
        match i {
            0 => self.wa.as_flattened_mut(),
            1 => self.wb.as_flattened_mut(),
            2 => &mut self.b,
            _ => &mut [],
        }
    }
}
