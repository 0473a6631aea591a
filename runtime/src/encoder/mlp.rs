//! The cheap encoder: an MLP over an environment parameter vector,
//! `Linear(NP→NE), Tanh, Linear(NE→NE), Tanh`.

use crate::nn::act::{tanh_in_place, tanh_vjp_in_place};
use crate::nn::{Dense, DenseParams, impl_param_set_composite};

/// A read-only parameter-vector encoder `NP → NE`.
#[derive(Clone, Copy, Debug)]
pub struct MlpEncoder<'a, const NP: usize, const NE: usize> {
    /// First layer (followed by tanh).
    pub l0: Dense<'a, NP, NE>,
    /// Second layer (followed by tanh).
    pub l1: Dense<'a, NE, NE>,
}

/// Activations of an [`MlpEncoder`] forward, needed by its VJP.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MlpEncoderTape<const NE: usize> {
    /// `tanh(l0(p))`.
    pub hidden: [f32; NE],
    /// The code, `tanh(l1(hidden))`.
    pub code: [f32; NE],
}

impl<const NE: usize> MlpEncoderTape<NE> {
    /// All zeros.
    pub const fn zeros() -> Self {
        MlpEncoderTape {
            hidden: [0.0; NE],
            code: [0.0; NE],
        }
    }
}

/// `size_of::<MlpEncoderTape<ne>>()`.
pub const fn mlp_encoder_tape_bytes(ne: usize) -> usize {
    crate::footprint::floats(crate::footprint::mul(2, ne))
}

impl<const NP: usize, const NE: usize> MlpEncoder<'_, NP, NE> {
    /// Encodes the parameter vector `p`; the code is `tape.code`.
    pub fn forward(&self, p: &[f32; NP], tape: &mut MlpEncoderTape<NE>) {
        self.l0.forward(p, &mut tape.hidden);
        tanh_in_place(&mut tape.hidden);
        self.l1.forward(&tape.hidden, &mut tape.code);
        tanh_in_place(&mut tape.code);
    }

    /// Reverse mode from the code adjoint `dcode`: overwrites `dp` (if asked) and accumulates
    /// parameter gradients into `grad` (if given).
    pub fn vjp(
        &self,
        p: &[f32; NP],
        tape: &MlpEncoderTape<NE>,
        dcode: &[f32; NE],
        dp: Option<&mut [f32; NP]>,
        grad: Option<&mut MlpEncoderParams<NP, NE>>,
    ) {
        let (g0, g1) = match grad {
            Some(g) => (Some(&mut g.l0), Some(&mut g.l1)),
            None => (None, None),
        };
        let mut dz1 = *dcode;
        tanh_vjp_in_place(&tape.code, &mut dz1);
        let mut dz0 = [0.0; NE];
        self.l1.vjp(&tape.hidden, &dz1, Some(&mut dz0), g1);
        tanh_vjp_in_place(&tape.hidden, &mut dz0);
        self.l0.vjp(p, &dz0, dp, g0);
    }
}

/// Owned parameters (or gradient accumulator) of an [`MlpEncoder`].
#[derive(Clone, Debug, PartialEq)]
pub struct MlpEncoderParams<const NP: usize, const NE: usize> {
    /// First layer.
    pub l0: DenseParams<NP, NE>,
    /// Second layer.
    pub l1: DenseParams<NE, NE>,
}

impl<const NP: usize, const NE: usize> MlpEncoderParams<NP, NE> {
    /// All zeros (usable in a `static`).
    pub const fn zeros() -> Self {
        MlpEncoderParams {
            l0: DenseParams::zeros(),
            l1: DenseParams::zeros(),
        }
    }

    /// A read-only view for the forward/VJP.
    pub fn view(&self) -> MlpEncoder<'_, NP, NE> {
        MlpEncoder {
            l0: self.l0.view(),
            l1: self.l1.view(),
        }
    }
}

impl_param_set_composite!(impl[const NP: usize, const NE: usize] MlpEncoderParams<NP, NE> {
    l0: DenseParams<NP, NE>,
    l1: DenseParams<NE, NE>,
});
