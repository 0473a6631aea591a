//! Online adaptation (Algorithm 2): it raises E[ρ] on a violating prediction, stops when the
//! prediction is (or becomes) satisfied, undoes a step whose gradient or head is not finite
//! back to the last good head, clears the optimiser on a revert and a reset, and gives the same
//! bits with every buffer layout (the lock-step one included, for any sample count).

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

/// The bicycle, whose VJPs after the first `ok` return NaN (`ok = usize::MAX`: none); counts
/// them.
struct VjpFailsAfter {
    ok: usize,
    calls: std::cell::Cell<usize>,
}

impl VjpFailsAfter {
    fn new(ok: usize) -> Self {
        VjpFailsAfter {
            ok,
            calls: std::cell::Cell::new(0),
        }
    }
}

impl Dynamics<4, 2> for VjpFailsAfter {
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
    fn step_vjp(&self, x: &[f32; 4], u: &[f32; 2], d: &[f32; 4]) -> ([f32; 4], [f32; 2]) {
        let k = self.calls.get();
        self.calls.set(k + 1);
        if k < self.ok {
            Bicycle::PAPER.step_vjp(x, u, d)
        } else {
            ([f32::NAN; 4], [f32::NAN; 2])
        }
    }
    fn check_state(&self, x: &[f32; 4]) -> Result<(), StateError> {
        Bicycle::PAPER.check_state(x)
    }
}

/// The head's bits and the report's, for exact comparisons.
fn head_bits(h: &HeadState<NH, NU>) -> Vec<u32> {
    (0..2)
        .flat_map(|i| h.head.tensor(i).iter().map(|x| x.to_bits()))
        .collect()
}

fn report_bits(r: &tfstl::adapt::AdaptReport) -> (u32, u32, u8, bool) {
    (
        r.rho_before.to_bits(),
        r.rho_after.to_bits(),
        r.steps,
        r.reverted,
    )
}

/// Adapts `head` (as it is) with the test closed loop under `dynamics`.
fn adapt_from<D: Dynamics<4, 2>>(
    dynamics: &D,
    cfg: &AdaptConfig,
    head: &mut HeadState<NH, NU>,
) -> tfstl::adapt::AdaptReport {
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
    adapt(cfg, &est, head, &mut Box::new(Buf::new())).unwrap()
}

fn trained() -> Box<HeadState<NH, NU>> {
    let mut h = Box::new(HeadState::new());
    h.reset(Weights::random(11).head.view());
    h
}

/// A failure after good steps returns to the last good head, not to the one on entry.
#[test]
fn a_failure_after_good_steps_restores_the_last_good_one() {
    let cfg = |max_steps| AdaptConfig {
        samples: M as u16,
        max_steps,
        ..Default::default()
    };
    // The VJPs one gradient takes.
    let count = VjpFailsAfter::new(usize::MAX);
    let mut one = trained();
    let r1 = adapt_from(&count, &cfg(1), &mut one);
    assert_eq!((r1.steps, r1.reverted), (1, false), "{r1:?}");
    let per_gradient = count.calls.get();
    assert!(per_gradient > 0);
    for good in 1..=2u8 {
        let mut want = trained();
        let rw = adapt_from(&Bicycle::PAPER, &cfg(good), &mut want);
        assert_eq!(rw.steps, good, "{rw:?}");
        // The gradient after `good` steps is NaN.
        let failing = VjpFailsAfter::new(per_gradient * good as usize);
        let mut got = trained();
        let r = adapt_from(&failing, &cfg(4), &mut got);
        assert_eq!((r.steps, r.reverted), (good, true), "{r:?}");
        assert_eq!(r.rho_after.to_bits(), rw.rho_after.to_bits());
        assert_eq!(head_bits(&got), head_bits(&want), "after {good} good steps");
    }
}

/// A revert and a reset clear Adam's moments and step count: the next adaptation is that of a
/// fresh state holding the same head, bit for bit.
#[test]
fn reverts_and_resets_clear_the_optimizer() {
    let cfg = AdaptConfig {
        samples: M as u16,
        max_steps: 3,
        ..Default::default()
    };
    let fresh_like = |h: &HeadState<NH, NU>| {
        let mut f = Box::new(HeadState::new());
        f.reset(h.head.view());
        f
    };
    // Reverted after one good step (its moments non-zero until cleared).
    let count = VjpFailsAfter::new(usize::MAX);
    adapt_from(
        &count,
        &AdaptConfig {
            max_steps: 1,
            ..cfg
        },
        &mut trained(),
    );
    let mut reverted = trained();
    let r = adapt_from(&VjpFailsAfter::new(count.calls.get()), &cfg, &mut reverted);
    assert_eq!((r.steps, r.reverted), (1, true), "{r:?}");
    let mut fresh = fresh_like(&reverted);
    let a = adapt_from(&Bicycle::PAPER, &cfg, &mut reverted);
    let b = adapt_from(&Bicycle::PAPER, &cfg, &mut fresh);
    assert_eq!(a.steps, 3, "{a:?}");
    assert_eq!(report_bits(&a), report_bits(&b));
    assert_eq!(head_bits(&reverted), head_bits(&fresh), "after a revert");
    // Adapted three steps, then reset to the trained head.
    let mut used = trained();
    adapt_from(&Bicycle::PAPER, &cfg, &mut used);
    used.reset(Weights::random(11).head.view());
    let mut fresh = trained();
    let a = adapt_from(&Bicycle::PAPER, &cfg, &mut used);
    let b = adapt_from(&Bicycle::PAPER, &cfg, &mut fresh);
    assert_eq!(report_bits(&a), report_bits(&b));
    assert_eq!(head_bits(&used), head_bits(&fresh), "after a reset");
}

/// `F (d_goal < c)` over the test closed loop: E[ρ] = c − E[min d_goal] moves with `c` one
/// for one.
fn reach_goal(c: f32) -> tfstl::stl::Formula<CAP> {
    let mut f = tfstl::stl::Formula::<CAP>::new();
    let p = f.pred(2, tfstl::stl::Cmp::Lt, c).unwrap();
    f.eventually(tfstl::stl::Interval::ALL, p).unwrap();
    f
}

fn adapt_goal(c: f32, cfg: &AdaptConfig) -> (tfstl::adapt::AdaptReport, Box<HeadState<NH, NU>>) {
    let w = Weights::random(11);
    let policy = w.policy();
    let s = lstm_state(7);
    let signals = signals();
    let formula = reach_goal(c);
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
    let mut head = trained();
    let r = adapt(cfg, &est, &mut head, &mut Box::new(Buf::new())).unwrap();
    (r, head)
}

/// The loop tests the robustness after each step: once a step satisfies the prediction,
/// adaptation stops there.
#[test]
fn adaptation_stops_once_the_prediction_is_satisfied() {
    let cfg = AdaptConfig {
        samples: M as u16,
        max_steps: 1,
        optimizer: Optimizer::Adam(tfstl::optim::Adam {
            lr: 5e-2,
            ..Default::default()
        }),
        ..Default::default()
    };
    // Out of reach (the goal's radius is 1): every prediction violates.
    let c0 = -1.0;
    let (r, _) = adapt_goal(c0, &cfg);
    assert!(r.rho_before < 0.0, "{r:?}");
    assert!(r.rho_after > r.rho_before, "a step raises it: {r:?}");
    // Shifted so that the entry head violates and one step satisfies, by half the gain each.
    let c = c0 - 0.5 * (r.rho_before + r.rho_after);
    let (r, head) = adapt_goal(
        c,
        &AdaptConfig {
            max_steps: 5,
            ..cfg
        },
    );
    assert!(r.rho_before < 0.0 && r.rho_after > 0.0, "{r:?}");
    assert_eq!((r.steps, r.reverted), (1, false), "{r:?}");
    let (one, one_head) = adapt_goal(c, &cfg);
    assert_eq!(report_bits(&r), report_bits(&one));
    assert_eq!(head_bits(&head), head_bits(&one_head));
}

/// A finite gradient can step the head to infinity (SGD at the largest learning rate). With an
/// LSTM whose output is zero the infinite bias only saturates the controls, so the estimate at
/// that head is finite: only the head's own check refuses it, and the step is undone.
#[test]
fn a_step_to_a_non_finite_head_is_undone() {
    let w = Weights {
        lstm: Box::new(tfstl::nn::LstmParams::zeros()),
        head: Weights::random(11).head,
    };
    let policy = w.policy();
    let s = tfstl::nn::LstmState::<NH>::zeros();
    let signals = signals();
    let formula = reach_goal(-1.0);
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
    let sgd = Sgd {
        lr: f32::MAX,
        ..Default::default()
    };
    // The step the loop would take, written out: a finite gradient, a non-finite head, and a
    // finite estimate there.
    let mut buf = Box::new(Buf::new());
    let mut g = tfstl::nn::DenseParams::<NH, NU>::zeros();
    let rho0 = est
        .value_and_grad(w.head.view(), &mut buf, None, &mut g)
        .unwrap();
    assert!(rho0 < 0.0);
    assert!((0..2).all(|i| g.tensor(i).iter().all(|v| v.is_finite())));
    let mut stepped = w.head.clone();
    g.scale(-1.0);
    for i in 0..2 {
        sgd.step(stepped.tensor_mut(i), g.tensor(i), &mut []);
    }
    assert!(
        stepped.b.iter().any(|v| !v.is_finite()),
        "{:?} {:?}",
        g.b,
        stepped.b
    );
    let there = est.value(stepped.view(), &mut buf).unwrap();
    assert!(there.is_finite(), "{there}");
    let cfg = AdaptConfig {
        samples: M as u16,
        max_steps: 3,
        optimizer: Optimizer::Sgd(sgd),
        mode: Mode::Exact,
    };
    let mut head = Box::new(HeadState::new());
    head.reset(w.head.view());
    let r = adapt(&cfg, &est, &mut head, &mut buf).unwrap();
    assert_eq!((r.steps, r.reverted), (0, true), "{r:?}");
    assert_eq!(r.rho_after.to_bits(), rho0.to_bits());
    let mut entry = Box::new(HeadState::new());
    entry.reset(w.head.view());
    assert_eq!(head_bits(&head), head_bits(&entry));
}

/// `m` disturbance samples.
fn many_disturbances(m: usize, seed: u64) -> Vec<[[f32; NU]; T]> {
    let mut rng = tfstl::rng::Rng::new(seed);
    let std = Bicycle::PAPER.disturbance_std();
    (0..m)
        .map(|_| core::array::from_fn(|_| core::array::from_fn(|i| std[i] * rng.gaussian())))
        .collect()
}

/// The lock-step path (a tape and a gate tape per sample, `LOCK_STEP` of each, whatever the
/// CPU's `LOCK_STEP` is) gives the bits of one tape, for fewer samples than tapes, as many, and
/// more (which it must leave to the one-at-a-time path).
#[test]
fn lock_step_buffers_change_no_bit_for_any_sample_count() {
    use tfstl::nn::kernel::LOCK_STEP;
    let w = Weights::random(11);
    let policy = w.policy();
    let s = lstm_state(7);
    let signals = signals();
    let formula = formula();
    for m in [
        1,
        LOCK_STEP - 1,
        LOCK_STEP,
        LOCK_STEP + 1,
        2 * LOCK_STEP + 1,
    ] {
        let dist = many_disturbances(m, 5);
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
        let cfg = AdaptConfig {
            samples: m as u16,
            max_steps: 3,
            ..Default::default()
        };
        let mut one = Box::new(Buf::new());
        let mut lock = Box::new(AdaptBuffers::<
            NX,
            NU,
            NH,
            T,
            N,
            NS,
            CAP,
            0,
            N,
            LOCK_STEP,
            LOCK_STEP,
        >::new());
        // The gradient alone, then the whole adaptation.
        let (mut g1, mut g2) = (
            tfstl::nn::DenseParams::<NH, NU>::zeros(),
            tfstl::nn::DenseParams::<NH, NU>::zeros(),
        );
        let v1 = est.value_and_grad(w.head.view(), &mut one, None, &mut g1);
        let v2 = est.value_and_grad(w.head.view(), &mut lock, None, &mut g2);
        assert_eq!(v1.unwrap().to_bits(), v2.unwrap().to_bits(), "{m} samples");
        let bits = |g: &tfstl::nn::DenseParams<NH, NU>| -> Vec<u32> {
            (0..2)
                .flat_map(|i| g.tensor(i).iter().map(|x| x.to_bits()))
                .collect()
        };
        assert_eq!(bits(&g1), bits(&g2), "{m} samples: the gradient");
        let (mut h1, mut h2) = (trained(), trained());
        let r1 = adapt(&cfg, &est, &mut h1, &mut one).unwrap();
        let r2 = adapt(&cfg, &est, &mut h2, &mut lock).unwrap();
        assert!(r1.steps > 0, "{m} samples: {r1:?}");
        assert_eq!(report_bits(&r1), report_bits(&r2), "{m} samples");
        assert_eq!(head_bits(&h1), head_bits(&h2), "{m} samples: the head");
    }
}

/// The bicycle, whose step number `at` (counted from 0) returns NaN; counts them.
struct StepFailsAt {
    at: usize,
    calls: std::cell::Cell<usize>,
}

impl Dynamics<4, 2> for StepFailsAt {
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
        let k = self.calls.get();
        self.calls.set(k + 1);
        if k == self.at {
            [f32::NAN; 4]
        } else {
            Bicycle::PAPER.step(x, u)
        }
    }
    fn step_vjp(&self, x: &[f32; 4], u: &[f32; 2], d: &[f32; 4]) -> ([f32; 4], [f32; 2]) {
        Bicycle::PAPER.step_vjp(x, u, d)
    }
    fn check_state(&self, x: &[f32; 4]) -> Result<(), StateError> {
        Bicycle::PAPER.check_state(x)
    }
}

/// An error in the first gradient (a rollout it repeats meets a NaN state) comes before any
/// optimiser step: it is returned as the error, with the head as it was, not taken for a step
/// to undo.
#[test]
fn an_error_before_the_first_step_is_returned() {
    use tfstl::adapt::AdaptError;
    use tfstl::robustness::RobustnessError;
    use tfstl::stl::StlError;
    let cfg = AdaptConfig {
        samples: M as u16,
        max_steps: 3,
        ..Default::default()
    };
    // The plant steps of the first estimate; the first gradient's come next.
    let count = StepFailsAt {
        at: usize::MAX,
        calls: std::cell::Cell::new(0),
    };
    let r = adapt_from(
        &count,
        &AdaptConfig {
            max_steps: 0,
            ..cfg
        },
        &mut trained(),
    );
    assert!(r.rho_before < 0.0, "{r:?}");
    let first = count.calls.get();
    let plant = StepFailsAt {
        at: first,
        calls: std::cell::Cell::new(0),
    };
    let w = Weights::random(11);
    let policy = w.policy();
    let s = lstm_state(7);
    let signals = signals();
    let formula = formula();
    let dist = disturbances(5);
    let est = Estimate {
        rollout: Rollout {
            policy: &policy,
            dynamics: &plant,
        },
        formula: &formula,
        signals: &signals,
        start: Start::Cached { x: x0(), state: &s },
        history: &[x0()],
        w: &dist,
        steps: T,
        mode: cfg.mode,
    };
    let mut head = trained();
    let got = adapt(&cfg, &est, &mut head, &mut Box::new(Buf::new()));
    assert_eq!(
        got,
        Err(AdaptError::Robustness(RobustnessError::Stl(
            StlError::NanSignal
        )))
    );
    assert!(plant.calls.get() > first, "the gradient re-rolled a sample");
    assert_eq!(head_bits(&head), head_bits(&trained()));
}
