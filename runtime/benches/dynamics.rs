//! Cost of one bicycle step, its VJP, a Gaussian sample and an Adam update.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use tfstl::dynamics::{Bicycle, Dynamics};
use tfstl::optim::Adam;
use tfstl::rng::Rng;

fn bench(c: &mut Criterion) {
    let b = Bicycle::PAPER;
    let x = [1.0f32, -2.0, 0.7, 3.2];
    let u = [0.8f32, 0.12];
    c.bench_function("bicycle_step", |bn| {
        bn.iter(|| b.step(black_box(&x), black_box(&u)))
    });
    c.bench_function("bicycle_step_vjp", |bn| {
        bn.iter(|| {
            b.step_vjp(
                black_box(&x),
                black_box(&u),
                black_box(&[0.3, -0.2, 1.0, 0.5]),
            )
        })
    });
    let mut r = Rng::new(1);
    c.bench_function("rng_gaussian", |bn| bn.iter(|| r.gaussian()));
    let a = Adam::default();
    let (mut p, g, mut m, mut v) = ([0.1f32; 258], [0.01f32; 258], [0.0f32; 258], [0.0f32; 258]);
    let mut t = 0u32;
    c.bench_function("adam_step_258", |bn| {
        bn.iter(|| {
            t += 1;
            a.step(t, &mut p, black_box(&g), &mut m, &mut v)
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
