//! Online adaptation (Algorithm 2): it raises E[ρ] on a violating prediction, stops early when
//! the prediction is satisfied, and undoes a step whose gradient is not finite.

mod closed_loop;

use closed_loop::*;
use tfstl::adapt::{AdaptBuffers, AdaptConfig, Estimate, HeadState, adapt};
use tfstl::dynamics::{Bicycle, Dynamics, StateError};
use tfstl::nn::ParamSet;
use tfstl::optim::{Optimizer, Sgd};
use tfstl::rollout::{Rollout, Start};
use tfstl::stl::Mode;

type Buf = AdaptBuffers<NX, NU, NH, T, N, NS, CAP>;

/// The bicycle, except that its VJP returns NaN: a forced non-finite gradient.
struct NanVjp;

impl Dynamics<4, 2> for NanVjp {
    fn dt(&self) -> f32 {
        Bicycle::PAPER.dt()
    }
    fn control_bounds(&self) -> ([f32; 2], [f32; 2]) {
        Bicycle::PAPER.control_bounds()
    }
    fn disturbance_std(&self) -> [f32; 2] {
        Bicycle::PAPER.disturbance_std()
    }
    fn step(&self, x: &[f32; 4], u: &[f32; 2]) -> [f32; 4] {
        Bicycle::PAPER.step(x, u)
    }
    fn step_vjp(&self, _: &[f32; 4], _: &[f32; 2], _: &[f32; 4]) -> ([f32; 4], [f32; 2]) {
        ([f32::NAN; 4], [f32::NAN; 2])
    }
    fn check_state(&self, x: &[f32; 4]) -> Result<(), StateError> {
        Bicycle::PAPER.check_state(x)
    }
}

fn run<D: Dynamics<4, 2>>(
    dynamics: &D,
    cfg: &AdaptConfig,
) -> (tfstl::adapt::AdaptReport, Box<HeadState<NH, NU>>, Weights) {
    run_in(dynamics, cfg, &mut Box::new(Buf::new()))
}

/// [`run`] in caller-chosen buffers (`MT` tapes, `G` gate tapes).
fn run_in<D: Dynamics<4, 2>, const MT: usize, const G: usize>(
    dynamics: &D,
    cfg: &AdaptConfig,
    buf: &mut AdaptBuffers<NX, NU, NH, T, N, NS, CAP, 0, N, MT, G>,
) -> (tfstl::adapt::AdaptReport, Box<HeadState<NH, NU>>, Weights) {
    let w = Weights::random(11);
    let policy = w.policy();
    let s = lstm_state(7);
    let signals = signals();
    let formula = formula();
    let dist = disturbances(5);
    let est = Estimate {
        rollout: Rollout {
            policy: &policy,
            dynamics,
        },
        formula: &formula,
        signals: &signals,
        start: Start::Cached { x: x0(), state: &s },
        history: &[x0()],
        w: &dist,
        steps: T,
        mode: cfg.mode,
    };
    let mut head = Box::new(HeadState::new());
    head.reset(w.head.view());
    let r = adapt(cfg, &est, &mut head, buf).unwrap();
    (r, head, w)
}

#[test]
fn three_steps_raise_expected_robustness() {
    for mode in [Mode::Exact, Mode::Smooth { beta: 4.0 }] {
        let cfg = AdaptConfig {
            samples: M as u16,
            max_steps: 3,
            mode,
            ..Default::default()
        };
        let (r, head, w) = run(&Bicycle::PAPER, &cfg);
        assert!(
            r.rho_before < 0.0,
            "the constructed case must violate: {r:?}"
        );
        assert_eq!(r.steps, 3, "{r:?}");
        assert!(!r.reverted);
        assert!(r.rho_after > r.rho_before, "{mode:?}: {r:?}");
        assert_ne!(head.head, w.head);
    }
}

#[test]
fn a_larger_step_raises_it_more_and_sgd_works_too() {
    let small = AdaptConfig {
        samples: M as u16,
        max_steps: 3,
        ..Default::default()
    };
    let big = AdaptConfig {
        optimizer: Optimizer::Adam(tfstl::optim::Adam {
            lr: 2e-2,
            ..Default::default()
        }),
        ..small
    };
    let (rs, ..) = run(&Bicycle::PAPER, &small);
    let (rb, ..) = run(&Bicycle::PAPER, &big);
    assert!(rb.rho_after > rs.rho_after, "{rs:?} vs {rb:?}");
    let sgd = AdaptConfig {
        optimizer: Optimizer::Sgd(Sgd {
            lr: 1e-3,
            ..Default::default()
        }),
        ..small
    };
    let (r, ..) = run(&Bicycle::PAPER, &sgd);
    assert!(r.rho_after > r.rho_before, "{r:?}");
}

#[test]
fn no_step_when_the_prediction_is_satisfied() {
    // A spec every trajectory satisfies: V < 100.
    let w = Weights::random(11);
    let policy = w.policy();
    let s = lstm_state(7);
    let signals = signals();
    let mut formula = tfstl::stl::Formula::<CAP>::new();
    let p = formula.pred(1, tfstl::stl::Cmp::Lt, 100.0).unwrap();
    formula.always(tfstl::stl::Interval::ALL, p).unwrap();
    let dist = disturbances(5);
    let est = Estimate {
        rollout: Rollout {
            policy: &policy,
            dynamics: &Bicycle::PAPER,
        },
        formula: &formula,
        signals: &signals,
        start: Start::Cached { x: x0(), state: &s },
        history: &[x0()],
        w: &dist,
        steps: T,
        mode: Mode::Exact,
    };
    let mut head = Box::new(HeadState::new());
    head.reset(w.head.view());
    let mut buf = Box::new(Buf::new());
    let r = adapt(&AdaptConfig::default(), &est, &mut head, &mut buf).unwrap();
    assert!(r.rho_before > 0.0);
    assert_eq!((r.steps, r.reverted, r.rho_after), (0, false, r.rho_before));
    assert_eq!(head.head, w.head);
}

#[test]
fn a_non_finite_gradient_is_reverted() {
    let cfg = AdaptConfig {
        samples: M as u16,
        max_steps: 3,
        ..Default::default()
    };
    let (r, head, w) = run(&NanVjp, &cfg);
    assert!(r.rho_before < 0.0);
    assert!(r.reverted);
    assert_eq!(r.steps, 0);
    assert_eq!(r.rho_after, r.rho_before);
    for i in 0..2 {
        let a: Vec<u32> = head.head.tensor(i).iter().map(|v| v.to_bits()).collect();
        let b: Vec<u32> = w.head.tensor(i).iter().map(|v| v.to_bits()).collect();
        assert_eq!(a, b, "the head must be the last good one, bit for bit");
    }
}

#[test]
fn reset_restores_the_trained_head() {
    let cfg = AdaptConfig {
        samples: M as u16,
        max_steps: 3,
        ..Default::default()
    };
    let (_, mut head, w) = run(&Bicycle::PAPER, &cfg);
    assert_ne!(head.head, w.head);
    head.reset(w.head.view());
    assert_eq!(head.head, w.head);
}

#[test]
fn reusing_the_estimates_tape_changes_no_bit() {
    // Algorithm 2 written out with the public API (every gradient recomputes its forward
    // passes) must give the head `adapt` gives, bit for bit.
    let cfg = AdaptConfig {
        samples: M as u16,
        max_steps: 3,
        ..Default::default()
    };
    let (r, head, w) = run(&Bicycle::PAPER, &cfg);
    let policy = w.policy();
    let s = lstm_state(7);
    let signals = signals();
    let formula = formula();
    let dist = disturbances(5);
    let est = Estimate {
        rollout: Rollout {
            policy: &policy,
            dynamics: &Bicycle::PAPER,
        },
        formula: &formula,
        signals: &signals,
        start: Start::Cached { x: x0(), state: &s },
        history: &[x0()],
        w: &dist,
        steps: T,
        mode: cfg.mode,
    };
    let mut buf = Box::new(Buf::new());
    let mut p = w.head.clone();
    let (mut m, mut v) = (
        tfstl::nn::DenseParams::<NH, NU>::zeros(),
        tfstl::nn::DenseParams::<NH, NU>::zeros(),
    );
    let mut rho = est.value(p.view(), &mut buf).unwrap();
    assert_eq!(rho.to_bits(), r.rho_before.to_bits());
    for t in 1..=3 {
        let mut g = tfstl::nn::DenseParams::<NH, NU>::zeros();
        let again = est
            .value_and_grad(p.view(), &mut buf, None, &mut g)
            .unwrap();
        assert_eq!(
            again.to_bits(),
            rho.to_bits(),
            "value_and_grad's value is value's"
        );
        g.scale(-1.0);
        for i in 0..2 {
            cfg.optimizer.step(
                t,
                p.tensor_mut(i),
                g.tensor(i),
                m.tensor_mut(i),
                v.tensor_mut(i),
            );
        }
        rho = est.value(p.view(), &mut buf).unwrap();
    }
    assert_eq!(rho.to_bits(), r.rho_after.to_bits());
    for i in 0..2 {
        let a: Vec<u32> = head.head.tensor(i).iter().map(|x| x.to_bits()).collect();
        let b: Vec<u32> = p.tensor(i).iter().map(|x| x.to_bits()).collect();
        assert_eq!(a, b);
    }
}

#[test]
fn more_tapes_and_gate_tapes_change_no_bit() {
    // Buffers that keep every sample's rollout (and its gates) skip forward passes; the
    // reports and the adapted head must be those of one recompute-mode tape, bit for bit.
    let cfg = AdaptConfig {
        samples: M as u16,
        max_steps: 3,
        ..Default::default()
    };
    let bits = |r: &tfstl::adapt::AdaptReport, h: &HeadState<NH, NU>| {
        let mut v = vec![
            r.rho_before.to_bits(),
            r.rho_after.to_bits(),
            r.steps as u32,
        ];
        v.extend((0..2).flat_map(|i| h.head.tensor(i).iter().map(|x| x.to_bits())));
        v
    };
    let (r1, h1, _) = run(&Bicycle::PAPER, &cfg);
    assert_eq!(r1.steps, 3, "a case that takes every step: {r1:?}");
    let want = bits(&r1, &h1);
    let mut b2 = Box::new(AdaptBuffers::<NX, NU, NH, T, N, NS, CAP, 0, N, 2, 0>::new());
    let (r, h, _) = run_in(&Bicycle::PAPER, &cfg, &mut b2);
    assert_eq!(bits(&r, &h), want, "2 tapes, recompute mode");
    let mut b3 = Box::new(AdaptBuffers::<NX, NU, NH, T, N, NS, CAP, 0, N, 2, 2>::new());
    let (r, h, _) = run_in(&Bicycle::PAPER, &cfg, &mut b3);
    assert_eq!(bits(&r, &h), want, "2 tapes with gates");
    let mut bm = Box::new(AdaptBuffers::<NX, NU, NH, T, N, NS, CAP, 0, N, M, M>::new());
    let (r, h, _) = run_in(&Bicycle::PAPER, &cfg, &mut bm);
    assert_eq!(bits(&r, &h), want, "M tapes with gates");
    let mut bx = Box::new(AdaptBuffers::<NX, NU, NH, T, N, NS, CAP, 0, N, { M + 1 }, 0>::new());
    let (r, h, _) = run_in(&Bicycle::PAPER, &cfg, &mut bx);
    assert_eq!(bits(&r, &h), want, "more tapes than samples");
}
