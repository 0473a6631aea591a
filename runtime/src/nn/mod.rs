//! Neural-network layers with reverse-mode VJPs: dense layers, the LSTM cell, activations.
//!
//! Weights are read-only **views** (`Copy` structs of references to fixed-size arrays) so that
//! firmware can keep them in flash and borrow them zero-copy from a blob (nested `f32` arrays
//! are [`bytemuck::Pod`]). Beside each view is an **owned** parameter struct of the same shape,
//! used for training, for an adapted head in RAM and as the gradient accumulator.
//!
//! Layout conventions: dense weights are **input-major**, `w[i][o]` (PyTorch's `weight`
//! transposed), so every forward kernel is `y = b; for i { y += w[i] · x[i] }` with the outputs
//! as vector lanes. LSTM gate blocks are `[[f32; NH]; 4]` in PyTorch's gate order i, f, g, o.
//!
//! Two optional copies of the LSTM weights trade memory for speed, each checked bit for bit
//! against the cell when attached and changing no result: [`LstmPack`] ([`Lstm::with_pack`],
//! the forward products in blocks streamed in order; for hosts) and [`RecurrentTranspose`]
//! ([`Lstm::with_recurrent_transpose`], the backward pass's recurrent product; for the M4F).
//!
//! VJPs take what the forward needs plus the output adjoint, **overwrite** the input adjoints
//! and **accumulate** (`+=`) parameter gradients into an optional gradient struct.
//!
//! The paper's small MLPs are built from these layers, each with its forward pass and VJP:
//! the environment-vector encoder ([`crate::encoder::MlpEncoder`]), the h0/c0 nets over
//! (environment code, standardised x0) ([`crate::encoder::InitNet`],
//! [`crate::encoder::InitState`]) and the control head (a [`Dense`] and a scaled `tanh`,
//! [`crate::policy::Policy`]).

pub mod act;
mod dense;
pub mod kernel;
mod lstm;
mod params;

pub use dense::{ConcatDense, ConcatDenseParams, Dense, DenseParams, dense_params_bytes};
pub use lstm::{
    GATE_F, GATE_G, GATE_I, GATE_O, Gates, Lstm, LstmPack, LstmParams, LstmState, PackError,
    PackRow, RecurrentTranspose, TransposeError, lstm_state_bytes, pack_rows,
};
pub use params::ParamSet;
pub(crate) use params::impl_param_set_composite;
