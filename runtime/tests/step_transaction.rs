//! `Controller::step` is transactional: a failure at any point a step can fail leaves the
//! controller state exactly as it was (compared bit for bit), and stepping again then gives
//! the reference trajectory. Failures are injected by a plant whose `k`-th evaluation (step or
//! VJP) returns NaN, for every `k` a step makes, and by policies whose controls are not finite.

mod closed_loop;

use closed_loop::*;
use std::cell::Cell;
use tfstl::adapt::AdaptError;
use tfstl::controller::{Controller, ControllerState, StepError, StepReport, Strategy};
use tfstl::dynamics::{Bicycle, Dynamics, StateError};
use tfstl::nn::kernel::LOCK_STEP;
use tfstl::policy::Policy;
use tfstl::rng::Rng;
use tfstl::robustness::RobustnessError;
use tfstl::stl::{Formula, StlError};

/// One tape (the firmware's buffers) and a tape and a gate tape per sample in lock step.
type OneTape = ControllerState<NX, NU, NH, T, N, M, NS, CAP>;
type LockStep = ControllerState<NX, NU, NH, T, N, M, NS, CAP, 0, N, LOCK_STEP, LOCK_STEP>;

/// The paper's bicycle, whose evaluation number `fail_at` (steps and VJPs counted together)
/// returns NaN.
struct Faulty {
    calls: Cell<usize>,
    fail_at: Cell<Option<usize>>,
}

impl Faulty {
    fn new() -> Self {
        Faulty {
            calls: Cell::new(0),
            fail_at: Cell::new(None),
        }
    }

    /// Counts an evaluation; whether it is the one that fails.
    fn tick(&self) -> bool {
        let k = self.calls.get();
        self.calls.set(k + 1);
        self.fail_at.get() == Some(k)
    }
}

impl Dynamics<4, 2> for Faulty {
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
        if self.tick() {
            [f32::NAN; 4]
        } else {
            Bicycle::PAPER.step(x, u)
        }
    }
    fn step_vjp(&self, x: &[f32; 4], u: &[f32; 2], d: &[f32; 4]) -> ([f32; 4], [f32; 2]) {
        if self.tick() {
            ([f32::NAN; 4], [f32::NAN; 2])
        } else {
            Bicycle::PAPER.step_vjp(x, u, d)
        }
    }
    fn check_state(&self, x: &[f32; 4]) -> Result<(), StateError> {
        Bicycle::PAPER.check_state(x)
    }
}

fn ctl<'a, 'w, D: Dynamics<4, 2>>(
    policy: &'a Policy<'w, NX, NU, NH>,
    formula: &'a Formula<CAP>,
    dynamics: &'a D,
    strategy: Strategy,
) -> Controller<'a, 'w, D, NX, NU, NH, CAP> {
    let c = controller(policy, formula, strategy);
    Controller {
        dynamics,
        policy: c.policy,
        formula: c.formula,
        strategy: c.strategy,
        adapt: c.adapt,
    }
}

/// The real plant's next state (its own disturbance stream).
fn plant(x: &[f32; NX], u: &[f32; NU], rng: &mut Rng) -> [f32; NX] {
    let std = Bicycle::PAPER.disturbance_std();
    let d = [std[0] * rng.gaussian(), std[1] * rng.gaussian()];
    Bicycle::PAPER.step(x, &Bicycle::PAPER.actuate(u, &d))
}

fn bits(u: &[f32]) -> Vec<u32> {
    u.iter().map(|v| v.to_bits()).collect()
}

/// For every step of an episode and every plant evaluation `k` that step makes: the step with
/// evaluation `k` failing either errs with the state unchanged, after which the rest of the
/// episode is the reference one, or succeeds by undoing an adaptation step. Returns how many
/// injected failures were errors and how many were undone.
fn every_failure<St>(strategy: Strategy, new_state: fn() -> Box<St>) -> (usize, usize)
where
    St: Clone + StepState,
{
    let w = Weights::random(11);
    let policy = w.policy();
    let formula = formula();
    let faulty = Faulty::new();
    let faulty_ctl = ctl(&policy, &formula, &faulty, strategy);
    let clean = ctl(&policy, &formula, &Bicycle::PAPER, strategy);
    let init = lstm_state(7);
    // The reference episode, its state before every step, and the evaluations per step.
    let mut st = new_state();
    St::reset(&clean, &mut st, &init, 3);
    let mut rng = Rng::new(99);
    let mut x = x0();
    let (mut before, mut xs, mut us, mut calls) = (vec![], vec![], vec![], vec![]);
    for _ in 0..T {
        before.push(st.clone());
        xs.push(x);
        faulty.calls.set(0);
        let (u, _) = St::step(&faulty_ctl, &mut st, &x).unwrap();
        calls.push(faulty.calls.get());
        us.push(u);
        x = plant(&x, &u, &mut rng);
    }
    let (mut errors, mut undone) = (0, 0);
    for t in 0..T {
        for k in 0..calls[t] {
            let mut st = before[t].clone();
            faulty.calls.set(0);
            faulty.fail_at.set(Some(k));
            let r = St::step(&faulty_ctl, &mut st, &xs[t]);
            faulty.fail_at.set(None);
            match r {
                Err(e) => {
                    errors += 1;
                    assert!(
                        st.same(&before[t]),
                        "t = {t}, evaluation {k}: {e:?} changed the state"
                    );
                    // Stepping again gives the reference from here on (the whole rest of the
                    // episode for the first failure of each step, the next step otherwise).
                    let end = if k == 0 { T } else { t + 1 };
                    for s in t..end {
                        let (u, _) = St::step(&clean, &mut st, &xs[s]).unwrap();
                        assert_eq!(bits(&u), bits(&us[s]), "retry at t = {s} after {t}/{k}");
                    }
                    if end == T {
                        let mut last = before[T - 1].clone();
                        St::step(&clean, &mut last, &xs[T - 1]).unwrap();
                        assert!(st.same(&last), "the episode after {t}/{k}");
                    }
                }
                Ok((_, report)) => {
                    undone += 1;
                    let a = report.adapt.expect("only an adaptation absorbs a failure");
                    assert!(a.reverted, "t = {t}, evaluation {k}: {a:?}");
                }
            }
        }
    }
    (errors, undone)
}

/// The two state types behind one interface.
trait StepState {
    fn reset<D: Dynamics<4, 2>>(
        c: &Controller<'_, '_, D, NX, NU, NH, CAP>,
        st: &mut Self,
        init: &tfstl::nn::LstmState<NH>,
        seed: u64,
    );
    fn step<D: Dynamics<4, 2>>(
        c: &Controller<'_, '_, D, NX, NU, NH, CAP>,
        st: &mut Self,
        x: &[f32; NX],
    ) -> Result<([f32; NU], StepReport), StepError>;
    fn same(&self, other: &Self) -> bool;
}

macro_rules! step_state {
    ($t:ty) => {
        impl StepState for $t {
            fn reset<D: Dynamics<4, 2>>(
                c: &Controller<'_, '_, D, NX, NU, NH, CAP>,
                st: &mut Self,
                init: &tfstl::nn::LstmState<NH>,
                seed: u64,
            ) {
                c.reset(st, init, &signals(), seed);
            }
            fn step<D: Dynamics<4, 2>>(
                c: &Controller<'_, '_, D, NX, NU, NH, CAP>,
                st: &mut Self,
                x: &[f32; NX],
            ) -> Result<([f32; NU], StepReport), StepError> {
                c.step(st, x)
            }
            fn same(&self, other: &Self) -> bool {
                self.same_state(other)
            }
        }
    };
}
step_state!(OneTape);
step_state!(LockStep);

#[test]
fn every_adapting_step_failure_is_undone() {
    for n in [1, 3] {
        let (errors, undone) = every_failure(Strategy::TfStar(n), || Box::new(OneTape::new()));
        // Failures in the first estimate are errors; later ones undo an adaptation step.
        assert!(errors > 100 && undone > 100, "TF*-{n}: {errors} {undone}");
        let (errors, undone) = every_failure(Strategy::TfStar(n), || Box::new(LockStep::new()));
        assert!(
            errors > 100 && undone > 100,
            "TF*-{n}, lock step: {errors} {undone}"
        );
    }
}

/// The first estimate's failure is the robustness of a NaN prediction.
#[test]
fn a_failed_estimate_is_an_error_naming_it() {
    let w = Weights::random(11);
    let policy = w.policy();
    let formula = formula();
    let faulty = Faulty::new();
    faulty.fail_at.set(Some(0));
    let c = ctl(&policy, &formula, &faulty, Strategy::TfStar(3));
    let mut st = Box::new(OneTape::new());
    c.reset(&mut st, &lstm_state(7), &signals(), 3);
    let before = st.clone();
    assert_eq!(
        c.step(&mut st, &x0()),
        Err(StepError::Adapt(AdaptError::Robustness(
            RobustnessError::Stl(StlError::NanSignal)
        )))
    );
    assert!(st.same_state(&before));
}

/// Non-finite controls (a control box with a NaN bound) are errors that change nothing, at
/// every step of an episode the good policy runs.
#[test]
fn a_non_finite_control_changes_nothing() {
    let w = Weights::random(11);
    let formula = formula();
    for strategy in [Strategy::OpenLoop, Strategy::Tf, Strategy::TfStar(3)] {
        let good = w.policy();
        let mut broken = w.policy();
        broken.u_lo[1] = f32::NAN;
        let c = ctl(&good, &formula, &Bicycle::PAPER, strategy);
        let b = ctl(&broken, &formula, &Bicycle::PAPER, strategy);
        let mut st = Box::new(OneTape::new());
        c.reset(&mut st, &lstm_state(7), &signals(), 5);
        let (mut rng, mut x) = (Rng::new(1), x0());
        for t in 0..T {
            // The open-loop plan is made at t = 0 and replayed afterwards.
            if t == 0 || strategy != Strategy::OpenLoop {
                let mut probe = st.clone();
                assert_eq!(
                    b.step(&mut probe, &x),
                    Err(StepError::NonFiniteControl),
                    "{strategy:?} t = {t}"
                );
                assert!(probe.same_state(&st), "{strategy:?} t = {t}");
            }
            let (u, _) = c.step(&mut st, &x).unwrap();
            x = plant(&x, &u, &mut rng);
        }
    }
}

/// Refusals before anything is computed change nothing either.
#[test]
fn refused_steps_change_nothing() {
    let w = Weights::random(11);
    let policy = w.policy();
    let formula = formula();
    let mut c = ctl(&policy, &formula, &Bicycle::PAPER, Strategy::TfStar(3));
    let mut st = Box::new(OneTape::new());
    let fresh = st.clone();
    assert_eq!(c.step(&mut st, &x0()), Err(StepError::NotReset));
    assert!(st.same_state(&fresh));
    c.reset(&mut st, &lstm_state(7), &signals(), 3);
    c.step(&mut st, &x0()).unwrap();
    let before = st.clone();
    assert!(matches!(
        c.step(&mut st, &[0.0, 0.0, 0.0, 9.0]),
        Err(StepError::State(StateError::AboveMax { index: 3, .. }))
    ));
    assert!(st.same_state(&before));
    for samples in [0, M as u16 + 1] {
        c.adapt.samples = samples;
        assert_eq!(
            c.step(&mut st, &x0()),
            Err(StepError::Adapt(AdaptError::BadSampleCount)),
            "{samples} samples"
        );
        assert!(st.same_state(&before));
    }
    c.adapt.samples = M as u16;
    for _ in 1..T {
        c.step(&mut st, &x0()).unwrap();
    }
    let over = st.clone();
    assert_eq!(c.step(&mut st, &x0()), Err(StepError::EpisodeOver));
    assert!(st.same_state(&over));
}

/// `same_state` sees every part a later step reads.
#[test]
fn same_state_compares_the_episode() {
    let w = Weights::random(11);
    let policy = w.policy();
    let formula = formula();
    let c = ctl(&policy, &formula, &Bicycle::PAPER, Strategy::TfStar(3));
    let mut a = Box::new(OneTape::new());
    c.reset(&mut a, &lstm_state(7), &signals(), 3);
    let b = a.clone();
    assert!(a.same_state(&b));
    // Another seed (the generator), another initial state, one more step.
    let mut s = b.clone();
    c.reset(&mut s, &lstm_state(7), &signals(), 4);
    assert!(!a.same_state(&s));
    let mut s = b.clone();
    c.reset(&mut s, &lstm_state(8), &signals(), 3);
    assert!(!a.same_state(&s));
    c.step(&mut a, &x0()).unwrap();
    assert!(!a.same_state(&b));
}
