//! `Controller::step` with adaptation (TF*-3, forced to take its steps) allocates nothing.

mod closed_loop;

use closed_loop::*;
use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};
use std::alloc::System;
use tfstl::controller::{ControllerState, Strategy};
use tfstl::dynamics::{Bicycle, Dynamics};

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

#[test]
fn step_with_adaptation_allocates_nothing() {
    let w = Weights::random(11);
    let policy = w.policy();
    let formula = formula();
    let signals = signals();
    let init = lstm_state(7);
    let ctl = controller(&policy, &formula, Strategy::TfStar(3));
    let mut st = Box::new(ControllerState::<NX, NU, NH, T, N, M, NS, CAP>::new());
    // The region counts every thread's allocations (the harness's too), so measure three
    // episodes: an allocation of `step` shows up in each.
    let mut fewest = None;
    let mut adapted = 0;
    for _ in 0..3 {
        ctl.reset(&mut st, &init, &signals, 1);
        let mut x = x0();
        let region = Region::new(GLOBAL);
        for _ in 0..T {
            let (u, r) = ctl.step(&mut st, &x).unwrap();
            adapted += r.adapt.map_or(0, |a| a.steps as usize);
            x = Bicycle::PAPER.step(&x, &Bicycle::PAPER.actuate(&u, &[0.0, 0.0]));
        }
        let stats = region.change();
        let n = (stats.allocations, stats.reallocations);
        fewest = Some(fewest.map_or(n, |f: (usize, usize)| f.min(n)));
    }
    assert_eq!(fewest, Some((0, 0)), "Controller::step allocated");
    assert!(adapted > 0, "the episode must exercise adaptation");
}
