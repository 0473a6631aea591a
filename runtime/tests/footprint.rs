//! The byte-size functions of `tfstl::footprint` against `size_of` of the types they describe,
//! over shapes that vary every const generic (odd and even, zero where the type allows it).

use tfstl::adapt::{AdaptBuffers, HeadState, adapt_buffers_bytes, head_state_bytes};
use tfstl::controller::{ControllerState, controller_state_bytes};
use tfstl::encoder::{
    CnnScratch, InitStateTape, MlpEncoderTape, PaperCnnScratch, cnn_scratch_bytes,
    init_state_tape_bytes, mlp_encoder_tape_bytes,
};
use tfstl::footprint::{Abi, Shape};
use tfstl::model::{CheckpointedState, LockStepState, ModelConfig, ModelState, model_config_bytes};
use tfstl::nn::{DenseParams, LstmState, dense_params_bytes, lstm_state_bytes};
use tfstl::robustness::{TrajectoryBuffers, trajectory_buffers_bytes};
use tfstl::rollout::{GateTape, Tape, gate_tape_bytes, tape_bytes};
use tfstl::stl::{
    Formula, SignalSet, SignalTemplate, StlScratch, formula_bytes, signal_set_bytes,
    signal_template_bytes, stl_scratch_bytes,
};

const NATIVE: Abi = Abi::NATIVE;

/// Every part of a controller state of these const generics.
macro_rules! state {
    ($nx:literal, $nu:literal, $nh:literal, $t:literal, $n:literal, $m:literal, $ns:literal,
     $cap:literal, $s:literal, $l:literal, $mt:literal, $g:literal, $w:literal) => {{
        type St = ControllerState<$nx, $nu, $nh, $t, $n, $m, $ns, $cap, $s, $l, $mt, $g, $w>;
        let shape = Shape::new($nx, $nu, $nh, $t, $m, $ns, $cap)
            .with_checkpoints($s, $l)
            .with_tapes($mt, $g)
            .with_gate_steps($w);
        assert_eq!(St::SHAPE, shape);
        let what = stringify!($nx, $nu, $nh, $t, $n, $m, $ns, $cap, $s, $l, $mt, $g, $w);
        assert_eq!(
            controller_state_bytes(NATIVE, &shape),
            size_of::<St>(),
            "state {what}"
        );
        type B = AdaptBuffers<$nx, $nu, $nh, $t, $n, $ns, $cap, $s, $l, $mt, $g, $w>;
        assert_eq!(
            adapt_buffers_bytes(NATIVE, &shape),
            size_of::<B>(),
            "buffers {what}"
        );
        type Tp = Tape<$nx, $nu, $nh, $t, $n, $s, $l>;
        assert_eq!(tape_bytes(NATIVE, &shape), size_of::<Tp>(), "tape {what}");
        assert_eq!(
            gate_tape_bytes(NATIVE, &shape),
            size_of::<GateTape<$nh, $w>>(),
            "{what}"
        );
        assert_eq!(
            head_state_bytes(&shape),
            size_of::<HeadState<$nh, $nu>>(),
            "{what}"
        );
        type Tb = TrajectoryBuffers<$nx, $n, $ns, $cap>;
        assert_eq!(
            trajectory_buffers_bytes(&shape),
            size_of::<Tb>(),
            "traj {what}"
        );
    }};
}

#[test]
fn controller_states_and_their_parts() {
    state!(4, 2, 32, 55, 56, 4, 4, 15, 7, 8, 1, 0, 55);
    state!(4, 2, 32, 55, 56, 4, 4, 15, 0, 56, 1, 0, 55);
    state!(4, 2, 128, 55, 56, 4, 4, 15, 7, 8, 1, 1, 37);
    state!(4, 2, 128, 55, 56, 4, 4, 15, 7, 8, 1, 1, 54);
    state!(4, 2, 8, 12, 13, 3, 4, 24, 0, 13, 4, 4, 12);
    state!(3, 1, 5, 7, 8, 1, 1, 1, 0, 8, 1, 0, 7);
    state!(3, 1, 5, 7, 8, 1, 1, 1, 3, 3, 1, 1, 2);
    state!(1, 3, 1, 1, 2, 1, 0, 0, 0, 2, 1, 0, 1);
    state!(5, 3, 7, 9, 10, 5, 3, 11, 2, 5, 3, 3, 0);
    state!(4, 2, 64, 40, 41, 64, 6, 31, 0, 41, 64, 64, 40);
    state!(2, 2, 3, 100, 101, 2, 2, 9, 11, 10, 2, 0, 100);
}

#[test]
fn the_model_aliases_are_controller_states() {
    type A = ModelState<32, 55, 56, 4, 4, 15>;
    type B = CheckpointedState<32, 55, 56, 4, 4, 15, 7, 8>;
    type C = LockStepState<32, 55, 56, 4, 4, 15, 4>;
    assert_eq!(A::SHAPE, Shape::new(4, 2, 32, 55, 4, 4, 15));
    assert_eq!(B::SHAPE, A::SHAPE.with_checkpoints(7, 8));
    assert_eq!(C::SHAPE, A::SHAPE.with_tapes(4, 4));
    for (shape, size) in [
        (A::SHAPE, size_of::<A>()),
        (B::SHAPE, size_of::<B>()),
        (C::SHAPE, size_of::<C>()),
    ] {
        assert_eq!(controller_state_bytes(NATIVE, &shape), size);
    }
}

#[test]
fn small_parts() {
    macro_rules! each {
        ($($n:literal),*) => {$(
            assert_eq!(lstm_state_bytes($n), size_of::<LstmState<$n>>());
            assert_eq!(mlp_encoder_tape_bytes($n), size_of::<MlpEncoderTape<$n>>());
            assert_eq!(init_state_tape_bytes($n), size_of::<InitStateTape<$n>>());
            assert_eq!(dense_params_bytes($n, 3), size_of::<DenseParams<$n, 3>>());
            assert_eq!(signal_set_bytes(NATIVE, $n), size_of::<SignalSet<$n>>());
            assert_eq!(formula_bytes(NATIVE, $n), size_of::<Formula<$n>>());
            assert_eq!(stl_scratch_bytes($n, 7), size_of::<StlScratch<$n, 7>>());
            assert_eq!(signal_template_bytes(NATIVE, $n, 3), size_of::<SignalTemplate<$n, 3>>());
            assert_eq!(model_config_bytes(NATIVE, $n, 4, $n), size_of::<ModelConfig<$n, 4, $n>>());
        )*};
    }
    each!(0, 1, 2, 3, 5, 15, 16, 33, 128);
    assert_eq!(cnn_scratch_bytes(4, 121, 30), size_of::<PaperCnnScratch>());
    assert_eq!(
        cnn_scratch_bytes(3, 17, 5),
        size_of::<CnnScratch<3, 17, 5>>()
    );
}

/// The native ABI is one of the two named ones, and a 32-bit `usize` never makes a state larger.
#[test]
fn abis() {
    #[cfg(target_pointer_width = "64")]
    assert_eq!(NATIVE, Abi::BITS64);
    #[cfg(target_pointer_width = "32")]
    assert_eq!(NATIVE, Abi::BITS32);
    let shape = Shape::new(4, 2, 32, 55, 4, 4, 15).with_checkpoints(7, 8);
    let (b32, b64) = (
        controller_state_bytes(Abi::BITS32, &shape),
        controller_state_bytes(Abi::BITS64, &shape),
    );
    assert!(b32 < b64, "{b32} {b64}");
    // Absurd shapes saturate instead of overflowing.
    let huge = Shape::new(4, 2, usize::MAX / 2, usize::MAX, 9, 9, 9);
    assert_eq!(controller_state_bytes(NATIVE, &huge), usize::MAX);
}
