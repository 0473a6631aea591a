//! The controller: determinism, strategies, rejection of bad states, and the episode protocol.

mod closed_loop;

use closed_loop::*;
use tfstl::controller::{ControllerState, StepError, Strategy};
use tfstl::dynamics::{Bicycle, Dynamics, StateError};
use tfstl::rng::Rng;

type State = ControllerState<NX, NU, NH, T, N, M, NS, CAP>;

/// Runs one closed-loop episode; returns every state and control.
fn episode(w: &Weights, strategy: Strategy, seed: u64) -> (Vec<[f32; NX]>, Vec<[f32; NU]>) {
    let policy = w.policy();
    let formula = formula();
    let ctl = controller(&policy, &formula, strategy);
    let mut st = Box::new(State::new());
    ctl.reset(&mut st, &lstm_state(7), &signals(), seed);
    let mut plant = Rng::new(seed ^ 0xABCD);
    let mut x = x0();
    let (mut xs, mut us) = (vec![x], vec![]);
    for _ in 0..T {
        let (u, _) = ctl.step(&mut st, &x).unwrap();
        let std = Bicycle::PAPER.disturbance_std();
        let d = [std[0] * plant.gaussian(), std[1] * plant.gaussian()];
        x = Bicycle::PAPER.step(&x, &Bicycle::PAPER.actuate(&u, &d));
        xs.push(x);
        us.push(u);
    }
    assert_eq!(ctl.step(&mut st, &x), Err(StepError::EpisodeOver));
    (xs, us)
}

fn bits<const K: usize>(v: &[[f32; K]]) -> Vec<u32> {
    v.iter().flatten().map(|x| x.to_bits()).collect()
}

#[test]
fn same_seed_same_bits() {
    let w = Weights::random(11);
    for s in [Strategy::Tf, Strategy::TfStar(3), Strategy::OpenLoop] {
        let (xa, ua) = episode(&w, s, 42);
        let (xb, ub) = episode(&w, s, 42);
        assert_eq!(bits(&xa), bits(&xb), "{s:?}");
        assert_eq!(bits(&ua), bits(&ub), "{s:?}");
    }
    let (_, u1) = episode(&w, Strategy::TfStar(3), 1);
    let (_, u2) = episode(&w, Strategy::TfStar(3), 2);
    assert_ne!(
        bits(&u1),
        bits(&u2),
        "different seeds sample different disturbances"
    );
}

#[test]
fn adaptation_changes_the_controls_and_persists() {
    let w = Weights::random(11);
    let (_, tf) = episode(&w, Strategy::Tf, 3);
    let (_, star) = episode(&w, Strategy::TfStar(3), 3);
    assert_eq!(tf.len(), star.len());
    assert_ne!(bits(&tf), bits(&star));
}

#[test]
fn open_loop_ignores_the_states_it_sees() {
    let w = Weights::random(11);
    let policy = w.policy();
    let formula = formula();
    let ctl = controller(&policy, &formula, Strategy::OpenLoop);
    let mut a = Box::new(State::new());
    let mut b = Box::new(State::new());
    ctl.reset(&mut a, &lstm_state(7), &signals(), 0);
    ctl.reset(&mut b, &lstm_state(7), &signals(), 0);
    let (u0a, _) = ctl.step(&mut a, &x0()).unwrap();
    let (u0b, _) = ctl.step(&mut b, &x0()).unwrap();
    assert_eq!(u0a, u0b);
    for k in 1..T {
        let (ua, _) = ctl.step(&mut a, &[1.0, 2.0, 0.3, 0.5]).unwrap();
        let (ub, _) = ctl.step(&mut b, &[k as f32, -3.0, 2.0, 4.0]).unwrap();
        assert_eq!(ua, ub);
    }
}

#[test]
fn bad_states_are_errors_with_a_safe_fallback() {
    let w = Weights::random(11);
    let policy = w.policy();
    let formula = formula();
    let ctl = controller(&policy, &formula, Strategy::TfStar(3));
    let mut st = Box::new(State::new());
    assert_eq!(ctl.step(&mut st, &x0()), Err(StepError::NotReset));
    ctl.reset(&mut st, &lstm_state(7), &signals(), 0);
    for bad in [
        [f32::NAN, 0.0, 0.0, 1.0],
        [0.0, f32::INFINITY, 0.0, 1.0],
        [0.0, 0.0, 0.0, -0.5],
        [0.0, 0.0, 0.0, 7.0],
    ] {
        match ctl.step(&mut st, &bad) {
            Err(StepError::State(
                StateError::NotFinite { .. }
                | StateError::BelowMin { .. }
                | StateError::AboveMax { .. },
            )) => {}
            other => panic!("{bad:?} gave {other:?}"),
        }
    }
    assert_eq!(st.time(), 0, "a rejected state is not consumed");
    assert_eq!(ctl.fallback(), [-3.0, 0.0]);
    // The episode continues normally after rejected states.
    let (u, r) = ctl.step(&mut st, &x0()).unwrap();
    assert!(u.iter().all(|v| v.is_finite()));
    assert_eq!(r.t, 0);
    assert!(r.adapt.is_some());
}

/// `episode_robustness` scores the consumed states plus a tail in the state's own buffers, bit
/// for bit what fresh buffers give for the whole trajectory — mid-episode and at the end, after
/// adaptation has used those buffers.
#[test]
fn episode_robustness_is_the_trajectory_robustness() {
    use tfstl::robustness::{TrajectoryBuffers, robustness};
    use tfstl::stl::Mode;
    let w = Weights::random(5);
    let policy = w.policy();
    let formula = formula();
    let signals = signals();
    let ctl = controller(&policy, &formula, Strategy::TfStar(3));
    let mut st = Box::new(State::new());
    ctl.reset(&mut st, &lstm_state(3), &signals, 9);
    let mut fresh = Box::new(TrajectoryBuffers::<NX, N, NS, CAP>::new());
    let mut x = x0();
    let mut xs = vec![x];
    for t in 0..T {
        let (u, _) = ctl.step(&mut st, &x).unwrap();
        x = Bicycle::PAPER.step(&x, &u);
        xs.push(x);
        if t % 17 == 3 || t == T - 1 {
            let got = ctl.episode_robustness(&mut st, &[x]).unwrap();
            let want = robustness(&formula, &signals, &[], &xs, Mode::Exact, &mut fresh).unwrap();
            assert_eq!(got.to_bits(), want.to_bits(), "after {} steps", t + 1);
        }
    }
}
