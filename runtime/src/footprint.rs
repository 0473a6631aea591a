//! Byte sizes of the caller-owned state and buffer types for shapes known only at run time
//! (a tool reporting what a blob needs), beside `core::mem::size_of` for shapes known at
//! compile time.
//!
//! Each state or buffer type has a `const fn` next to it that gives its size from a [`Shape`]
//! (the type's const generics as values) and an [`Abi`] (the width of `usize`, the only part
//! of these layouts that differs between a 64-bit host and the 32-bit Cortex-M4F):
//! [`crate::controller::controller_state_bytes`], [`crate::adapt::adapt_buffers_bytes`],
//! [`crate::adapt::head_state_bytes`], [`crate::rollout::tape_bytes`],
//! [`crate::rollout::gate_tape_bytes`], [`crate::robustness::trajectory_buffers_bytes`],
//! [`crate::stl::stl_scratch_bytes`], [`crate::stl::signal_set_bytes`],
//! [`crate::nn::lstm_state_bytes`], [`crate::nn::dense_params_bytes`], the encoders'
//! [`crate::encoder::mlp_encoder_tape_bytes`], [`crate::encoder::cnn_scratch_bytes`],
//! [`crate::encoder::init_state_tape_bytes`], and [`crate::model::model_config_bytes`].
//! Every one equals `size_of` of its type (tested for many shapes on the host, and asserted at
//! compile time for the firmware's shapes on every target the crate builds for). Sizes
//! saturate at `usize::MAX` instead of overflowing.
//!
//! ```
//! use tfstl::controller::{ControllerState, controller_state_bytes};
//! use tfstl::footprint::{Abi, Shape};
//! // NH = 32, T = 55, M = 4 samples, 4 signals, 15 formula nodes; a tape with 7 checkpoints
//! // of 8 LSTM states.
//! let shape = Shape::new(4, 2, 32, 55, 4, 4, 15).with_checkpoints(7, 8);
//! type State = ControllerState<4, 2, 32, 55, 56, 4, 4, 15, 7, 8>;
//! assert_eq!(shape, State::SHAPE);
//! assert_eq!(controller_state_bytes(Abi::NATIVE, &shape), size_of::<State>());
//! assert!(controller_state_bytes(Abi::BITS32, &shape) <= size_of::<State>());
//! ```

/// What these layouts depend on besides their shapes: the width of `usize` (its alignment is
/// its width on every target the crate builds for).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Abi {
    /// `size_of::<usize>()`.
    pub usize_bytes: usize,
}

impl Abi {
    /// The target this crate is compiled for.
    pub const NATIVE: Abi = Abi {
        usize_bytes: size_of::<usize>(),
    };
    /// 32-bit targets, among them the Cortex-M4F (`thumbv7em-none-eabihf`).
    pub const BITS32: Abi = Abi { usize_bytes: 4 };
    /// 64-bit targets (x86-64 hosts).
    pub const BITS64: Abi = Abi { usize_bytes: 8 };
}

/// The const generics of a [`crate::controller::ControllerState`] (and of the buffers inside
/// it) as run-time values: state and control dimensions `nx`, `nu`, hidden size `nh`, horizon
/// `t` (`n = t + 1` states), disturbance samples `m`, signals `ns`, formula nodes `cap`, and the
/// adaptation buffers' tape checkpoints `s` of segments of `l` LSTM states, tapes `mt`, gate
/// tapes `g` of `w` steps (see [`crate::adapt::AdaptBuffers`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shape {
    /// State dimension `NX`.
    pub nx: usize,
    /// Control dimension `NU`.
    pub nu: usize,
    /// LSTM hidden size `NH`.
    pub nh: usize,
    /// Control steps per episode `T`.
    pub t: usize,
    /// States per episode `N` (`T + 1`).
    pub n: usize,
    /// Disturbance-sample capacity `M`.
    pub m: usize,
    /// Signal capacity `NS`.
    pub ns: usize,
    /// Formula-node capacity `CAP`.
    pub cap: usize,
    /// Tape checkpoints `S` (0: none).
    pub s: usize,
    /// LSTM states per tape segment `L`.
    pub l: usize,
    /// Rollout tapes `MT`.
    pub mt: usize,
    /// Gate tapes `G` (0 or `MT`).
    pub g: usize,
    /// Steps per gate tape `W`.
    pub w: usize,
}

impl Shape {
    /// The shape with the default buffers of [`crate::controller::ControllerState`]: `n = t +
    /// 1`, one tape without checkpoints (`s = 0`, `l = n`, `mt = 1`), no gate tape (`g = 0`,
    /// `w = t`).
    pub const fn new(
        nx: usize,
        nu: usize,
        nh: usize,
        t: usize,
        m: usize,
        ns: usize,
        cap: usize,
    ) -> Shape {
        let n = t.saturating_add(1);
        Shape {
            nx,
            nu,
            nh,
            t,
            n,
            m,
            ns,
            cap,
            s: 0,
            l: n,
            mt: 1,
            g: 0,
            w: t,
        }
    }

    /// With a tape of `s` checkpoints and segments of `l` LSTM states.
    pub const fn with_checkpoints(self, s: usize, l: usize) -> Shape {
        Shape { s, l, ..self }
    }

    /// With `mt` tapes and `g` gate tapes.
    pub const fn with_tapes(self, mt: usize, g: usize) -> Shape {
        Shape { mt, g, ..self }
    }

    /// With gate tapes of `w` steps.
    pub const fn with_gate_steps(self, w: usize) -> Shape {
        Shape { w, ..self }
    }
}

/// `n` rounded up to a multiple of `align` (a power of two).
pub(crate) const fn round_up(n: usize, align: usize) -> usize {
    match n.checked_next_multiple_of(align) {
        Some(v) => v,
        None => usize::MAX,
    }
}

/// `a · b`, saturating.
pub(crate) const fn mul(a: usize, b: usize) -> usize {
    a.saturating_mul(b)
}

/// `Σ parts`, saturating.
pub(crate) const fn sum(parts: &[usize]) -> usize {
    let mut total = 0usize;
    let mut i = 0;
    while i < parts.len() {
        total = total.saturating_add(parts[i]);
        i += 1;
    }
    total
}

/// `n` `f32`s.
pub(crate) const fn floats(n: usize) -> usize {
    mul(n, 4)
}

/// A struct of fields of `parts` bytes in all, aligned to `align`: Rust orders fields by
/// alignment, so the only padding is at the end.
pub(crate) const fn record(parts: &[usize], align: usize) -> usize {
    round_up(sum(parts), align)
}

/// A `heapless::Vec<T, cap>` of elements of `size` bytes aligned to `align`: a `usize` length
/// and the elements.
pub(crate) const fn heapless_vec(abi: Abi, size: usize, align: usize, cap: usize) -> usize {
    let a = if align > abi.usize_bytes {
        align
    } else {
        abi.usize_bytes
    };
    record(&[abi.usize_bytes, mul(size, cap)], a)
}

/// The size functions against `size_of` for the firmware's shapes and a host's, checked when
/// the crate compiles, so every target it builds for (the M4F's 32-bit `usize` among them)
/// checks its own layout; `tests/footprint.rs` checks many more shapes on the host.
mod checks {
    use super::{Abi, Shape};
    use crate::adapt::{AdaptBuffers, HeadState, adapt_buffers_bytes, head_state_bytes};
    use crate::controller::{ControllerState, controller_state_bytes};
    use crate::encoder::{
        CnnScratch, InitStateTape, MlpEncoderTape, cnn_scratch_bytes, init_state_tape_bytes,
        mlp_encoder_tape_bytes,
    };
    use crate::model::{ModelConfig, model_config_bytes};
    use crate::rollout::{GateTape, Tape, gate_tape_bytes, tape_bytes};
    use crate::stl::{Formula, SignalSet, formula_bytes, signal_set_bytes};

    const fn state<T>(shape: Shape) -> bool {
        controller_state_bytes(Abi::NATIVE, &shape) == size_of::<T>()
    }

    // The NH = 32 firmware (checkpointed tape), the NH = 128 one (and a gate window), the
    // defaults, and a host's lock-step buffers.
    const _: () = assert!(state::<ControllerState<4, 2, 32, 55, 56, 4, 4, 15, 7, 8>>(
        Shape::new(4, 2, 32, 55, 4, 4, 15).with_checkpoints(7, 8)
    ));
    const _: () = assert!(state::<
        ControllerState<4, 2, 128, 55, 56, 4, 4, 15, 7, 8, 1, 1, 37>,
    >(
        Shape::new(4, 2, 128, 55, 4, 4, 15)
            .with_checkpoints(7, 8)
            .with_tapes(1, 1)
            .with_gate_steps(37)
    ));
    const _: () = assert!(state::<ControllerState<4, 2, 32, 55, 56, 7, 4, 15>>(
        Shape::new(4, 2, 32, 55, 7, 4, 15)
    ));
    const _: () = assert!(state::<
        ControllerState<4, 2, 64, 55, 56, 8, 5, 17, 0, 56, 8, 8>,
    >(Shape::new(4, 2, 64, 55, 8, 5, 17).with_tapes(8, 8)));

    const H32: Shape = Shape::new(4, 2, 32, 55, 4, 4, 15)
        .with_checkpoints(7, 8)
        .with_tapes(1, 1)
        .with_gate_steps(9);
    const _: () = assert!(
        adapt_buffers_bytes(Abi::NATIVE, &H32)
            == size_of::<AdaptBuffers<4, 2, 32, 55, 56, 4, 15, 7, 8, 1, 1, 9>>()
    );
    const _: () =
        assert!(tape_bytes(Abi::NATIVE, &H32) == size_of::<Tape<4, 2, 32, 55, 56, 7, 8>>());
    const _: () = assert!(gate_tape_bytes(Abi::NATIVE, &H32) == size_of::<GateTape<32, 9>>());
    const _: () = assert!(head_state_bytes(&H32) == size_of::<HeadState<32, 2>>());
    const _: () = assert!(signal_set_bytes(Abi::NATIVE, 4) == size_of::<SignalSet<4>>());
    const _: () = assert!(formula_bytes(Abi::NATIVE, 15) == size_of::<Formula<15>>());
    const _: () =
        assert!(model_config_bytes(Abi::NATIVE, 15, 4, 2) == size_of::<ModelConfig<15, 4, 2>>());
    const _: () = assert!(mlp_encoder_tape_bytes(16) == size_of::<MlpEncoderTape<16>>());
    const _: () = assert!(init_state_tape_bytes(32) == size_of::<InitStateTape<32>>());
    const _: () = assert!(cnn_scratch_bytes(4, 17, 4) == size_of::<CnnScratch<4, 17, 4>>());
}
