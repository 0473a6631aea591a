//! Network kernels at the paper's sizes: LSTM 4 → 128 (step, gate recompute, two samples in one
//! pass, VJP), the head, the init nets, the 4×480×480 CNN and one step's gate activations; and
//! the core's f32 ceiling (the add latency, which gives the clock, and independent
//! multiply-add throughput).

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use tfstl::encoder::{CnnParams, InitStateParams, InitStateTape, PaperCnn, PaperCnnScratch};
use tfstl::nn::kernel::LOCK_STEP;
use tfstl::nn::{
    DenseParams, GATE_G, Gates, LstmParams, LstmState, PackRow, ParamSet, act, pack_rows,
};

const NX: usize = 4;
const NH: usize = 128;

/// Deterministic fill in ±scale (SplitMix64).
fn fill<P: ParamSet>(p: &mut P, seed: u64, scale: f32) {
    let mut s = seed;
    for i in 0..P::TENSORS {
        for v in p.tensor_mut(i) {
            s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            *v = scale * ((z >> 40) as f32 / (1u64 << 23) as f32 - 1.0);
        }
    }
}

fn bench_lstm(c: &mut Criterion) {
    let mut p = Box::new(LstmParams::<NX, NH>::zeros());
    fill(&mut *p, 1, 0.09);
    let lstm = p.view();
    let x = [0.3, -0.2, 0.1, 0.5];
    let s0 = LstmState {
        h: [0.1; NH],
        c: [0.2; NH],
    };
    let mut out = LstmState::zeros();
    let mut gates: Gates<NH> = [[0.0; NH]; 4];
    c.bench_function("lstm_step_4x128", |b| {
        b.iter(|| lstm.step(black_box(&x), black_box(&s0), &mut out, &mut gates))
    });
    c.bench_function("lstm_gates_4x128", |b| {
        b.iter(|| lstm.gates(black_box(&x), black_box(&s0.h), &mut gates))
    });
    let mut gates2: [Gates<NH>; 2] = [[[0.0; NH]; 4]; 2];
    c.bench_function("lstm_gates_many_2x4x128", |b| {
        b.iter(|| {
            let [g0, g1] = &mut gates2;
            lstm.gates_many(
                black_box(&[&x, &x]),
                black_box(&[&s0.h, &s0.h]),
                &mut [g0, g1],
            )
        })
    });
    // The lock-step kernels against one sample's, as the rollouts use them: the forward
    // products from the packed copy, the backward's transposed products.
    let mut rows = vec![PackRow::ZERO; pack_rows(NX, NH)];
    lstm.pack_into(&mut rows).expect("sized by pack_rows");
    let packed = lstm.with_pack(&rows).expect("its own copy");
    c.bench_function("lstm_gates_packed_1x4x128", |b| {
        b.iter(|| packed.gates(black_box(&x), black_box(&s0.h), &mut gates))
    });
    let mut gates_l: [Gates<NH>; LOCK_STEP] = [[[0.0; NH]; 4]; LOCK_STEP];
    c.bench_function("lstm_gates_packed_lock_step_4x128", |b| {
        b.iter(|| {
            packed.gates_many(
                black_box(&[&x; LOCK_STEP]),
                black_box(&[&s0.h; LOCK_STEP]),
                &mut gates_l.each_mut(),
            )
        })
    });
    lstm.step(&x, &s0, &mut out, &mut gates);
    let mut grad = Box::new(LstmParams::<NX, NH>::zeros());
    let mut dz: Gates<NH> = [[0.0; NH]; 4];
    let mut dx = [0.0; NX];
    c.bench_function("lstm_vjp_4x128_with_param_grads", |b| {
        b.iter(|| {
            let mut d = LstmState {
                h: [0.01; NH],
                c: [0.02; NH],
            };
            lstm.vjp(
                &x,
                &s0,
                &gates,
                &out.c,
                &mut d,
                Some(&mut dx),
                Some(&mut *grad),
                &mut dz,
            );
            black_box(d)
        })
    });
    let mut dx_l = [[0.0; NX]; LOCK_STEP];
    let mut dz_l: [Gates<NH>; LOCK_STEP] = [[[0.0; NH]; 4]; LOCK_STEP];
    c.bench_function("lstm_vjp_lock_step_4x128", |b| {
        b.iter(|| {
            let mut d = [LstmState {
                h: [0.01; NH],
                c: [0.02; NH],
            }; LOCK_STEP];
            lstm.vjp_many(
                &[&s0; LOCK_STEP],
                &[&gates; LOCK_STEP],
                &[&out.c; LOCK_STEP],
                &mut d.each_mut(),
                &mut dx_l.each_mut(),
                &mut dz_l.each_mut(),
            );
            black_box(d)
        })
    });
    c.bench_function("lstm_vjp_4x128_state_only", |b| {
        b.iter(|| {
            let mut d = LstmState {
                h: [0.01; NH],
                c: [0.02; NH],
            };
            lstm.vjp(
                &x,
                &s0,
                &gates,
                &out.c,
                &mut d,
                Some(&mut dx),
                None,
                &mut dz,
            );
            black_box(d)
        })
    });
}

fn bench_head_and_init(c: &mut Criterion) {
    let mut head = DenseParams::<NH, 2>::zeros();
    fill(&mut head, 2, 0.1);
    let h = [0.1f32; NH];
    let mut y = [0.0; 2];
    c.bench_function("head_forward_128x2", |b| {
        b.iter(|| head.view().forward(black_box(&h), &mut y))
    });
    let mut init = Box::new(InitStateParams::<64, NX, NH>::zeros());
    fill(&mut *init, 3, 0.1);
    let mut tape = InitStateTape::zeros();
    let mut s0 = LstmState::zeros();
    c.bench_function("init_state_forward_68x128x128x128_x2", |b| {
        b.iter(|| {
            init.view()
                .forward(black_box(&[0.1; 64]), &[0.2; NX], &mut tape, &mut s0)
        })
    });
}

fn bench_cnn(c: &mut Criterion) {
    let mut p = CnnParams::<4, 4, 8>::zeros();
    fill(&mut p, 4, 0.06);
    p.bn_var = [0.1; 4];
    let cnn: PaperCnn = p.view();
    let mut image: Box<[[[u8; 480]; 480]; 4]> = vec![[[0u8; 480]; 480]; 4]
        .into_boxed_slice()
        .try_into()
        .expect("4 planes");
    for (k, v) in image
        .as_flattened_mut()
        .as_flattened_mut()
        .iter_mut()
        .enumerate()
    {
        *v = ((k * 2_654_435_761) >> 13 & 1) as u8;
    }
    let mut scratch = Box::new(PaperCnnScratch::zeros());
    let mut code = [0.0; 64];
    let mut g = CnnParams::<4, 4, 8>::zeros();
    let mut group = c.benchmark_group("cnn_paper_4x480x480");
    group.sample_size(10);
    group.bench_function("forward", |b| {
        b.iter(|| cnn.forward(black_box(&*image), &mut scratch, &mut code))
    });
    group.bench_function("vjp", |b| {
        b.iter(|| cnn.vjp(black_box(&*image), &mut scratch, &[0.1; 64], &mut g))
    });
    group.finish();
}

/// One LSTM step's gate nonlinearities at NH = 128 (σ on 384 pre-activations, `tanh` on
/// 128, spread over ±4), as `Lstm::gates` applies them after its products.
fn bench_activations(c: &mut Criterion) {
    let z0: Gates<NH> = core::array::from_fn(|g| {
        core::array::from_fn(|j| ((g * NH + j) * 37 % 512) as f32 / 64.0 - 4.0)
    });
    let mut z = z0;
    c.bench_function("gate_activations_4x128", |b| {
        b.iter(|| {
            z = black_box(z0);
            for (g, zg) in z.iter_mut().enumerate() {
                if g == GATE_G {
                    zg.iter_mut().for_each(|v| *v = act::tanh(*v));
                } else {
                    zg.iter_mut().for_each(|v| *v = act::sigmoid(*v));
                }
            }
            black_box(&z);
        })
    });
}

/// The f32 ceiling of one core: 1024 dependent adds (their latency, 3 cycles on Zen 1 and
/// Zen 3, gives the clock; the chain runs on from one iteration into the next, so that the
/// core cannot overlap one iteration's adds with the next's, which made an earlier version of
/// this bench read a 6 % faster clock on Zen 3) and 24 independent multiply-adds (6 chains of
/// 4 lanes, enough to hide the add latency, few enough to stay in 16 vector registers) × 1024
/// with one load each round, which only the core's multiply and add pipes limit.
fn bench_peak(c: &mut Criterion) {
    let mut s = 0.0f32;
    c.bench_function("f32_add_chain_1024", |b| {
        b.iter(|| {
            let a = black_box(1.0e-3f32);
            for _ in 0..1024 {
                s += a;
            }
            black_box(s)
        })
    });
    let ys: Vec<[f32; 4]> = (0..64).map(|i| [1.0 + i as f32 * 1e-3; 4]).collect();
    c.bench_function("f32_mul_add_24x1024", |b| {
        b.iter(|| {
            let x = black_box([[0.999f32; 4]; 6]);
            let mut acc = [[0.0f32; 4]; 6];
            for i in 0..1024 {
                let y = ys[i % 64];
                for r in 0..6 {
                    for l in 0..4 {
                        acc[r][l] += x[r][l] * y[l];
                    }
                }
            }
            acc
        })
    });
}

criterion_group!(
    benches,
    bench_lstm,
    bench_head_and_init,
    bench_cnn,
    bench_activations,
    bench_peak
);
criterion_main!(benches);
