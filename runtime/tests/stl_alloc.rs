//! `robustness`, `trace`, `gradient` and `explain` never allocate: a counting global allocator
//! (`stats_alloc`, so this crate stays free of `unsafe`) sees no allocation or reallocation
//! during any of them, in either mode, on caller-owned buffers.

use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};
use std::alloc::System;
use tfstl::stl::{
    Cmp, Formula, Interval, Mode, Signals, Step, StlScratch, Workspace, workspace_floats,
};

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

const N: usize = 64;

/// Every operator: `(F[0,5] a U[2,9] G b) & !(c -> F[1,inf] a) | G[3,3] (a U b)`.
fn formula() -> Formula<16> {
    let mut f = Formula::new();
    let a = f.pred(0, Cmp::Gt, 0.1).unwrap();
    let fa = f.eventually(Interval::bounded(0, 5).unwrap(), a).unwrap();
    let b = f.pred(1, Cmp::Lt, 0.3).unwrap();
    let gb = f.always(Interval::ALL, b).unwrap();
    let u = f.until(Interval::bounded(2, 9).unwrap(), fa, gb).unwrap();
    let c = f.pred(2, Cmp::Ge, -0.2).unwrap();
    let a2 = f.pred(0, Cmp::Le, 0.4).unwrap();
    let fa2 = f.eventually(Interval::from(1), a2).unwrap();
    let imp = f.implies(c, fa2).unwrap();
    let nimp = f.not(imp).unwrap();
    let and = f.and(u, nimp).unwrap();
    let a3 = f.pred(0, Cmp::Gt, 0.0).unwrap();
    let b3 = f.pred(1, Cmp::Gt, 0.0).unwrap();
    let u3 = f.until(Interval::ALL, a3, b3).unwrap();
    let g3 = f.always(Interval::bounded(3, 3).unwrap(), u3).unwrap();
    f.or(and, g3).unwrap();
    f
}

#[test]
fn evaluation_allocates_nothing() {
    let f = formula();
    let sig: Vec<f32> = (0..3 * N)
        .map(|i| ((i * 37) % 11) as f32 / 10.0 - 0.5)
        .collect();
    let s = Signals::new(&sig, N).unwrap();
    let mut buf = vec![0.0f32; workspace_floats(f.len(), N)];
    let mut scratch = Box::new(StlScratch::<16, N>::new());
    let mut out = vec![0.0f32; N];
    let mut grad = vec![0.0f32; sig.len()];
    let mut steps = [Step { node: 0, t: 0 }; 16];
    let mut sink = 0.0f32;

    // Other threads of the test harness may allocate while a region is open (it counts
    // globally), so measure three times: an allocation of ours shows up every time.
    let mut fewest = None;
    for _ in 0..3 {
        let region = Region::new(GLOBAL);
        for mode in [Mode::Exact, Mode::Smooth { beta: 5.0 }] {
            let mut ws = Workspace::new(&mut buf, &mut []);
            sink += f.robustness(s, mode, &mut ws).unwrap();
            f.trace(s, mode, &mut ws, &mut out).unwrap();
            sink += out[3];
            sink += f.gradient(s, mode, &mut ws, &mut grad).unwrap();
            sink += f
                .gradient(s, mode, &mut scratch.workspace(), &mut grad)
                .unwrap();
            sink += f.explain(s, &mut ws, &mut steps).unwrap() as f32;
        }
        let stats = region.change();
        let n = (stats.allocations, stats.reallocations);
        fewest = Some(fewest.map_or(n, |f: (usize, usize)| f.min(n)));
    }
    assert!(sink.is_finite());
    assert_eq!(fewest, Some((0, 0)), "evaluation allocated");

    // The counter does see allocations (so the zero above can fail).
    let region = Region::new(GLOBAL);
    let v = std::hint::black_box(vec![1u8; 10]);
    assert!(region.change().allocations >= 1);
    drop(v);
}
