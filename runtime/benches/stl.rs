//! STL robustness: ns per sample for `F[0,w] p`, `G[0,w] p`, `p U[0,w] q` at N = 100 000
//! (forward and forward + gradient, exact and smooth), next to the brute-force f64 reference
//! (forward only, fewer samples), and the paper's formula at N = 56.
//!
//! `cargo bench -p tfstl --bench stl -- --warm-up-time 1 --measurement-time 2`

#[path = "../tests/support/reference.rs"]
mod reference;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use tfstl::stl::{Cmp, Formula, Interval, Mode, Signals, Workspace, workspace_floats};

const N: usize = 100_000;
const WIDTHS: [u32; 4] = [8, 64, 512, 4096];
const SMOOTH: Mode = Mode::Smooth { beta: 10.0 };

/// Two pseudo-random signals of `n` samples in [−1, 1).
fn signals(n: usize) -> Vec<f32> {
    let mut s = 0x2545_f491_u32;
    (0..2 * n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            (s >> 8) as f32 / (1u32 << 23) as f32 - 1.0
        })
        .collect()
}

fn op(kind: &str, w: u32) -> Formula<4> {
    let mut f = Formula::new();
    let iv = Interval::bounded(0, w).unwrap();
    let p = f.pred(0, Cmp::Gt, 0.0).unwrap();
    match kind {
        "F" => f.eventually(iv, p).unwrap(),
        "G" => f.always(iv, p).unwrap(),
        _ => {
            let q = f.pred(1, Cmp::Gt, 0.2).unwrap();
            f.until(iv, p, q).unwrap()
        }
    };
    f
}

fn paper() -> Formula<16> {
    let mut f = Formula::new();
    let c1 = f.pred(0, Cmp::Lt, 0.0).unwrap();
    let c2 = f.pred(3, Cmp::Lt, 2.0).unwrap();
    let cov = f.and(c1, c2).unwrap();
    let gcov = f.always(Interval::bounded(0, 8).unwrap(), cov).unwrap();
    let fgcov = f.eventually(Interval::ALL, gcov).unwrap();
    let g1 = f.pred(1, Cmp::Lt, 0.0).unwrap();
    let g2 = f.pred(3, Cmp::Lt, 0.5).unwrap();
    let goal = f.and(g1, g2).unwrap();
    let ggoal = f.always(Interval::ALL, goal).unwrap();
    let fggoal = f.eventually(Interval::ALL, ggoal).unwrap();
    let u = f.until(Interval::ALL, fgcov, fggoal).unwrap();
    let obs = f.pred(2, Cmp::Lt, 0.0).unwrap();
    let nobs = f.not(obs).unwrap();
    let gnobs = f.always(Interval::ALL, nobs).unwrap();
    f.and(u, gnobs).unwrap();
    f
}

/// Forward (`trace`) and forward + gradient of one formula on `sig`.
fn run<const CAP: usize>(
    c: &mut Criterion,
    group: &str,
    id: &str,
    f: &Formula<CAP>,
    sig: &[f32],
    n: usize,
    modes: &[(&str, Mode)],
) {
    let mut g = c.benchmark_group(group);
    g.throughput(Throughput::Elements(n as u64));
    let s = Signals::new(sig, n).unwrap();
    let mut buf = vec![0.0f32; workspace_floats(f.len(), n)];
    let mut out = vec![0.0f32; n];
    let mut grad = vec![0.0f32; sig.len()];
    for &(name, mode) in modes {
        g.bench_function(BenchmarkId::new(format!("{name}/fwd"), id), |b| {
            b.iter(|| {
                let mut ws = Workspace::new(&mut buf, &mut []);
                f.trace(black_box(s), mode, &mut ws, &mut out).unwrap();
                black_box(out[0])
            })
        });
        g.bench_function(BenchmarkId::new(format!("{name}/grad"), id), |b| {
            b.iter(|| {
                let mut ws = Workspace::new(&mut buf, &mut []);
                black_box(f.gradient(black_box(s), mode, &mut ws, &mut grad).unwrap())
            })
        });
    }
    g.finish();
}

fn operators(c: &mut Criterion) {
    let sig = signals(N);
    for kind in ["F", "G", "U"] {
        for w in WIDTHS {
            let f = op(kind, w);
            run(
                c,
                kind,
                &format!("w{w}"),
                &f,
                &sig,
                N,
                &[("exact", Mode::Exact), ("smooth", SMOOTH)],
            );
        }
    }
}

/// The f64 reference, forward only, on `2 w + 256` samples (it is O(N · w)).
fn references(c: &mut Criterion) {
    let mut g = c.benchmark_group("reference");
    g.sample_size(10);
    for kind in ["F", "G", "U"] {
        for w in WIDTHS {
            let n = 2 * w as usize + 256;
            let sig: Vec<f64> = signals(n).iter().map(|&v| v as f64).collect();
            let f = op(kind, w);
            g.throughput(Throughput::Elements(n as u64));
            g.bench_function(
                BenchmarkId::new(format!("{kind}/exact"), format!("w{w}")),
                |b| {
                    b.iter(|| {
                        black_box(reference::traces(
                            f.nodes(),
                            &sig,
                            n,
                            reference::RMode::Exact,
                            true,
                        ))
                    })
                },
            );
        }
    }
    g.finish();
}

fn paper_formula(c: &mut Criterion) {
    let n = 56;
    // 4 signals (d_cov, d_goal, d_obs, V) from the generator, scaled to plausible ranges.
    let mut sig = signals(2 * n);
    for v in sig.iter_mut() {
        *v *= 3.0;
    }
    let f = paper();
    run(
        c,
        "paper",
        "N56",
        &f,
        &sig,
        n,
        &[("exact", Mode::Exact), ("smooth", SMOOTH)],
    );
}

criterion_group!(benches, operators, references, paper_formula);
criterion_main!(benches);
