//! Environment → initial LSTM state `(h0, c0)`; runs once per environment.
//!
//! An encoder turns the environment into a code — [`Cnn`] over per-region image channels (the
//! paper's design) or [`MlpEncoder`] over an environment parameter vector (the paper's
//! footnote; the cheap choice on an MCU) — and [`InitState`] maps `[code, standardised x0]` to
//! `(h0, c0)`. Every part has a forward and a VJP, as in [`crate::nn`].

mod cnn;
mod init;
mod mlp;

pub use cnn::{
    BN_EPS, CONV_PAD, CONV_STRIDE, Cnn, CnnParams, CnnScratch, POOL, PaperCnn, PaperCnnScratch,
    cnn_scratch_bytes,
};
pub use init::{
    InitNet, InitNetParams, InitNetTape, InitState, InitStateParams, InitStateTape,
    init_state_tape_bytes,
};
pub use mlp::{MlpEncoder, MlpEncoderParams, MlpEncoderTape, mlp_encoder_tape_bytes};
