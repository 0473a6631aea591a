//! Instruction counts of the kernels under one controller step (NH = 128 blob): where the
//! time of an adapting step goes. Prints `kernel NAME instr=N` (or `cycles=N`) lines.
#![no_std]
#![no_main]

use core::hint::black_box;
use cortex_m_rt::entry;
use static_cell::ConstStaticCell;
use tfstl::dynamics::Dynamics;
use tfstl::encoder::MlpEncoder;
use tfstl::nn::{Gates, LstmState};
use tfstl::rng::Rng;
use tfstl::rollout::{GateTape, Grads, Rollout, Start, Tape};
use tfstl_episodes::fixed::h128::{CKPT, GATE_STEPS, NE, NH, SEG};
use tfstl_episodes::fixed::{CAP, N, NP, NS, NT, T};
use tfstl_firmware::blobs;
use tfstl_firmware::board::{Active, Board};
use tfstl_firmware::outln;

/// A tape of every state (the comparison rows; with the closed-loop firmware's tape beside it,
/// more than an STM32F4's 128 KiB SRAM, so the `stm32f4` build leaves them out).
#[cfg(not(feature = "stm32f4"))]
static TAPE: ConstStaticCell<Tape<4, 2, NH, T, N>> = ConstStaticCell::new(Tape::new());
static GX: ConstStaticCell<[[f32; 4]; N]> = ConstStaticCell::new([[0.0; 4]; N]);
/// The closed-loop firmware's tape: checkpoints, and the gates of the last steps.
static TAPE_W: ConstStaticCell<Tape<4, 2, NH, T, N, CKPT, SEG>> = ConstStaticCell::new(Tape::new());
static GATES_W: ConstStaticCell<GateTape<NH, GATE_STEPS>> = ConstStaticCell::new(GateTape::new());

/// The state adjoints a backward pass starts from (the same for every measured pass).
fn seed_adjoints(gx: &mut [[f32; 4]; N]) {
    for (k, g) in gx.iter_mut().enumerate() {
        *g = [0.01 * k as f32, 0.0, 0.0, 0.001];
    }
}

/// What one run of `f` takes (cycles or instructions, as the board counts), over `reps` runs.
fn count(board: &Active, name: &str, reps: u32, mut f: impl FnMut()) {
    let t0 = board.now();
    for _ in 0..reps {
        f();
    }
    let mut c = board.count(t0, board.now());
    c.n /= u64::from(reps);
    outln!("kernel {} {}", name, c);
}

#[entry]
fn main() -> ! {
    let Some(p) = cortex_m::Peripherals::take() else {
        tfstl_firmware::board::exit(false)
    };
    let clock = Active::start(p);
    let Ok(d) =
        tfstl::weights::decode::<MlpEncoder<'static, NP, NE>, NH, NE, CAP, NS, NT>(&blobs::H128.0)
    else {
        tfstl_firmware::board::exit(false)
    };
    let m = &d.model;
    let b = m.config.dynamics;
    let mut rng = Rng::new(1);
    let x = [4.0f32, -3.0, 1.5, 1.0];
    let u = [0.5f32, 0.1];
    count(&clock, "expf", 1000, || {
        black_box(libm::expf(black_box(-0.7)));
    });
    count(&clock, "tanhf", 1000, || {
        black_box(libm::tanhf(black_box(0.7)));
    });
    count(&clock, "act_sigmoid", 1000, || {
        black_box(tfstl::nn::act::sigmoid(black_box(-0.7)));
    });
    count(&clock, "act_tanh", 1000, || {
        black_box(tfstl::nn::act::tanh(black_box(0.7)));
    });
    count(&clock, "act_tanh_small", 1000, || {
        black_box(tfstl::nn::act::tanh(black_box(0.3)));
    });
    count(&clock, "sincosf", 1000, || {
        black_box(libm::sincosf(black_box(1.3)));
    });
    count(&clock, "atanf", 1000, || {
        black_box(libm::atanf(black_box(0.3)));
    });
    count(&clock, "tanf", 1000, || {
        black_box(libm::tanf(black_box(0.3)));
    });
    count(&clock, "rng_gaussian", 1000, || {
        black_box(rng.gaussian());
    });
    count(&clock, "bicycle_step", 100, || {
        black_box(b.step(black_box(&x), black_box(&u)));
    });
    count(&clock, "bicycle_step_vjp", 100, || {
        black_box(b.step_vjp(
            black_box(&x),
            black_box(&u),
            black_box(&[1.0, 0.5, 0.2, 0.1]),
        ));
    });
    let lstm = m.policy.lstm;
    let mut s = LstmState::<NH>::zeros();
    let mut g: Gates<NH> = [[0.0; NH]; 4];
    let xin = m.policy.input.apply(&x);
    count(&clock, "lstm_gates_nh128", 10, || {
        lstm.gates(black_box(&xin), black_box(&s.h), &mut g);
    });
    count(&clock, "lstm_step_nh128", 10, || {
        lstm.step_in_place(black_box(&xin), &mut s, &mut g);
    });
    let wflat = lstm.w_hh.as_flattened().as_flattened();
    let dz = [0.25f32; 4 * NH];
    let mut dh = [0.0f32; NH];
    count(&clock, "gemv_t_nh128", 10, || {
        tfstl::nn::kernel::gemv_t(&mut dh, black_box(wflat), black_box(&dz));
    });
    count(&clock, "gemv_t_transposed_nh128", 10, || {
        tfstl::nn::kernel::gemv_t_transposed(&mut dh, black_box(wflat), black_box(&dz));
    });
    let head = m.policy.head;
    count(&clock, "head_nh128", 100, || {
        black_box(m.policy.control(head, black_box(&s.h)));
    });
    let ro = Rollout {
        policy: &m.policy,
        dynamics: &b,
    };
    let gx = GX.take();
    let w = [[0.01f32, 0.001]; T];
    let st = s;
    let mut hg = tfstl::nn::DenseParams::<NH, 2>::zeros();
    #[cfg(not(feature = "stm32f4"))]
    {
        let tape = TAPE.take();
        count(&clock, "rollout_forward_55", 1, || {
            let none = None::<&mut GateTape<NH, 0>>;
            let _ = ro.forward(head, Start::Cached { x, state: &st }, &w, None, tape, none);
        });
        seed_adjoints(gx);
        count(&clock, "rollout_backward_55", 1, || {
            let _ = ro.backward(
                head,
                tape,
                None::<&mut GateTape<NH, 0>>,
                None,
                &mut gx[..],
                None,
                Grads {
                    head: Some(&mut hg),
                    lstm: None,
                },
            );
        });
    }
    // The same rollout and backward pass through the closed-loop firmware's tape, then with
    // its transposed copy of `w_hh` attached too.
    let Ok(lstm_t) = lstm.with_recurrent_transpose_bytes(&blobs::H128_WHH_T.0) else {
        tfstl_firmware::board::exit(false)
    };
    let policy_t = tfstl::policy::Policy {
        lstm: lstm_t,
        ..m.policy
    };
    let ro_t = Rollout {
        policy: &policy_t,
        dynamics: &b,
    };
    let (tape_w, gates_w) = (TAPE_W.take(), GATES_W.take());
    count(&clock, "rollout_forward_55_window", 1, || {
        let start = Start::Cached { x, state: &st };
        let _ = ro.forward(head, start, &w, None, tape_w, Some(&mut *gates_w));
    });
    for (name, r) in [
        ("rollout_backward_55_window", &ro),
        ("rollout_backward_55_window_transposed", &ro_t),
    ] {
        // The forward pass again (the same bits with either rollout) to refill the tape.
        let start = Start::Cached { x, state: &st };
        let _ = r.forward(head, start, &w, None, tape_w, Some(&mut *gates_w));
        seed_adjoints(gx);
        count(&clock, name, 1, || {
            let _ = r.backward(
                head,
                tape_w,
                Some(&mut *gates_w),
                None,
                &mut gx[..],
                None,
                Grads {
                    head: Some(&mut hg),
                    lstm: None,
                },
            );
        });
    }
    tfstl_firmware::board::exit(true)
}
