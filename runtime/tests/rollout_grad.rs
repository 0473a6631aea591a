//! End-to-end gradients of the closed loop against finite differences: ∂E[ρ]/∂head (smooth,
//! and exact away from kinks), ∂loss/∂(LSTM, head, initial state) with teacher forcing and
//! control seeds (the same two modes), and full vs recompute vs checkpointed tapes.

mod closed_loop;

use closed_loop::*;
use tfstl::adapt::{AdaptBuffers, Estimate};
use tfstl::dynamics::Bicycle;
use tfstl::nn::{DenseParams, LstmParams, LstmState, ParamSet};
use tfstl::policy::Policy;
use tfstl::robustness::{TrajectoryBuffers, robustness, robustness_grad};
use tfstl::rollout::{GateTape, Grads, Rollout, Start, Tape, Teacher};
use tfstl::stl::{Formula, Mode, SignalSet};

/// E[ρ] of the bicycle closed loop after the observed history `hist` (cached LSTM state `s`)
/// to the horizon, under the disturbance samples `w`.
fn after_history<'a, 'w>(
    policy: &'a Policy<'w, NX, NU, NH>,
    formula: &'a Formula<CAP>,
    signals: &'a SignalSet<NS>,
    hist: &'a [[f32; NX]],
    s: &'a LstmState<NH>,
    w: &'a [[[f32; NU]; T]],
    mode: Mode,
) -> Estimate<'a, 'w, Bicycle, NX, NU, NH, T, CAP, NS> {
    let t = hist.len() - 1;
    Estimate {
        rollout: Rollout {
            policy,
            dynamics: &Bicycle::PAPER,
        },
        formula,
        signals,
        start: Start::Cached {
            x: hist[t],
            state: s,
        },
        history: hist,
        w,
        steps: T - t,
        mode,
    }
}

/// Tolerances, `|analytic − fd| ≤ ATOL + RTOL · |fd|`, for f32 evaluations differenced at `H`.
const H: f32 = 2e-3;
const ATOL: f64 = 3e-3;
const RTOL: f64 = 3e-2;

type Buf = AdaptBuffers<NX, NU, NH, T, N, NS, CAP>;

/// An observed history of `t + 1` states from a zero-disturbance closed loop, and the cached
/// LSTM state after it.
fn history(w: &Weights, t: usize) -> (Vec<[f32; NX]>, LstmState<NH>) {
    let p = w.policy();
    let mut s = lstm_state(7);
    let mut x = x0();
    let mut hist = vec![];
    let mut gates = [[0.0; NH]; 4];
    for k in 0..=t {
        p.lstm.step_in_place(&p.input.apply(&x), &mut s, &mut gates);
        hist.push(x);
        if k < t {
            let u = p.control(w.head.view(), &s.h).u;
            x = tfstl::dynamics::Dynamics::step(&Bicycle::PAPER, &x, &u);
        }
    }
    (hist, s)
}

fn check(what: &str, got: &[f32], fd: &[(f64, f64, f64)], skip_kinks: bool) -> usize {
    let mut checked = 0;
    for (k, (&g, &(c, fwd, bwd))) in got.iter().zip(fd).enumerate() {
        if skip_kinks && (fwd - bwd).abs() > ATOL + RTOL * c.abs() {
            continue;
        }
        checked += 1;
        let err = (g as f64 - c).abs();
        assert!(
            err <= ATOL + RTOL * c.abs(),
            "{what}[{k}]: analytic {g}, fd {c} (err {err:.2e})"
        );
    }
    checked
}

fn head_gradient(mode: Mode, t: usize, skip_kinks: bool) -> usize {
    head_gradient_with(mode, t, skip_kinks, None)
}

fn head_gradient_with(mode: Mode, t: usize, skip_kinks: bool, bias: Option<[f32; NU]>) -> usize {
    let mut w = Weights::random(11);
    if let Some(b) = bias {
        w.head.b = b;
    }
    let policy = w.policy();
    let (hist, s) = history(&w, t);
    let signals = signals();
    let formula = formula();
    let dist = disturbances(5);
    let est = after_history(&policy, &formula, &signals, &hist, &s, &dist, mode);
    let mut buf = Box::new(Buf::new());
    let mut grad = DenseParams::zeros();
    let rho = est
        .value_and_grad(w.head.view(), &mut buf, None, &mut grad)
        .unwrap();
    assert_eq!(rho, est.value(w.head.view(), &mut buf).unwrap());
    let fd = fd_params(&w.head, H, |h| {
        est.value(h.view(), &mut buf).unwrap() as f64
    });
    let mut checked = 0;
    for i in 0..2 {
        checked += check(
            &format!("head tensor {i}"),
            grad.tensor(i),
            &fd[i],
            skip_kinks,
        );
    }
    assert!(grad.all_finite() && grad.tensor(0).iter().any(|g| *g != 0.0));
    checked
}

#[test]
fn expected_robustness_head_gradient_smooth() {
    for t in [0, 3, 9] {
        assert_eq!(head_gradient(Mode::Smooth { beta: 4.0 }, t, false), 18);
    }
}

#[test]
fn expected_robustness_head_gradient_exact_away_from_kinks() {
    let checked: usize = [0, 3, 9]
        .iter()
        .map(|&t| head_gradient(Mode::Exact, t, true))
        .sum();
    assert!(
        checked >= 27,
        "only {checked} of 54 components were away from kinks"
    );
}

#[test]
fn head_gradient_through_control_clamping() {
    // Steering near its bound: the disturbance pushes it out of the box on some steps, where
    // the clamp passes no gradient.
    for t in [0, 4] {
        assert_eq!(
            head_gradient_with(Mode::Smooth { beta: 4.0 }, t, false, Some([0.2, 1.6])),
            18
        );
    }
}

#[test]
fn full_and_recompute_tapes_give_identical_gradients() {
    let w = Weights::random(3);
    let policy = w.policy();
    let (hist, s) = history(&w, 2);
    let signals = signals();
    let formula = formula();
    let dist = disturbances(9);
    for mode in [Mode::Exact, Mode::Smooth { beta: 3.0 }] {
        let est = after_history(&policy, &formula, &signals, &hist, &s, &dist, mode);
        let mut buf = Box::new(Buf::new());
        let mut gates = Box::new(GateTape::<NH, T>::new());
        let (mut g1, mut g2) = (DenseParams::zeros(), DenseParams::zeros());
        let r1 = est
            .value_and_grad(w.head.view(), &mut buf, None, &mut g1)
            .unwrap();
        let r2 = est
            .value_and_grad(w.head.view(), &mut buf, Some(&mut gates), &mut g2)
            .unwrap();
        assert_eq!(r1.to_bits(), r2.to_bits());
        assert_eq!(bits(&g1), bits(&g2));
        // Checkpointed tapes (every split of the 13 states, gates recomputed or stored).
        for (r, g) in [
            checkpointed::<13, 1>(&est, &w, false),
            checkpointed::<5, 3>(&est, &w, false),
            checkpointed::<4, 4>(&est, &w, true),
            checkpointed::<2, 7>(&est, &w, false),
            checkpointed::<1, 13>(&est, &w, true),
            windowed::<0, N, 4>(&est, &w),
            windowed::<0, N, T>(&est, &w),
            windowed::<2, 7, 7>(&est, &w),
            windowed::<3, 5, 5>(&est, &w),
            windowed::<5, 3, 2>(&est, &w),
            windowed::<13, 1, 1>(&est, &w),
            windowed::<5, 3, 8>(&est, &w),
            windowed::<7, 2, 9>(&est, &w),
        ] {
            assert_eq!(r.to_bits(), r1.to_bits());
            assert_eq!(g, bits(&g1));
        }
    }
}

/// Every bit of a head gradient.
fn bits(g: &DenseParams<NH, NU>) -> Vec<u32> {
    (0..2)
        .flat_map(|i| g.tensor(i).iter().map(|v| v.to_bits()))
        .collect()
}

/// E[ρ] and the bits of its head gradient through a tape with `S` checkpoints of `L` states,
/// twice over the same buffers (the second backward starts from the tape the first left).
fn checkpointed<const S: usize, const L: usize>(
    est: &Estimate<'_, '_, Bicycle, NX, NU, NH, T, CAP, NS>,
    w: &Weights,
    full: bool,
) -> (f32, Vec<u32>) {
    let mut buf = Box::new(AdaptBuffers::<NX, NU, NH, T, N, NS, CAP, S, L>::new());
    let mut gates = Box::new(GateTape::<NH, T>::new());
    twice(|g| {
        let gt = full.then_some(&mut *gates);
        est.value_and_grad(w.head.view(), &mut buf, gt, g).unwrap()
    })
}

/// [`checkpointed`] with a gate tape of `W` steps in the buffers (the firmware's layout).
fn windowed<const S: usize, const L: usize, const W: usize>(
    est: &Estimate<'_, '_, Bicycle, NX, NU, NH, T, CAP, NS>,
    w: &Weights,
) -> (f32, Vec<u32>) {
    let mut buf = Box::new(AdaptBuffers::<NX, NU, NH, T, N, NS, CAP, S, L, 1, 1, W>::new());
    twice(|g| {
        est.value_and_grad(w.head.view(), &mut buf, None, g)
            .unwrap()
    })
}

/// `run` twice (into a zeroed head gradient each time): its value and gradient bits, which
/// must agree between the runs.
fn twice(mut run: impl FnMut(&mut DenseParams<NH, NU>) -> f32) -> (f32, Vec<u32>) {
    let mut out = Vec::new();
    for _ in 0..2 {
        let mut g = DenseParams::zeros();
        let r = run(&mut g);
        out.push((r, bits(&g)));
    }
    assert_eq!(out[0].0.to_bits(), out[1].0.to_bits());
    assert_eq!(out[0].1, out[1].1);
    out.swap_remove(0)
}

/// All parameter gradients (LSTM, head, initial state, start-state adjoint) of a teacher-forced
/// rollout from the initial state through a tape with `S` checkpoints of `L` states (and, for
/// `W > 0`, a gate tape of the last `W` steps), as bits.
fn training_grad_bits<const S: usize, const L: usize, const W: usize>(
    tr: &Training,
    init: &LstmState<NH>,
) -> Vec<u32> {
    let policy = tr.w.policy();
    let mut tape = Box::new(Tape::<NX, NU, NH, T, N, S, L>::new());
    let mut gates = Box::new(GateTape::<NH, W>::new());
    let (r, teacher) = tr.record(
        &policy,
        &tr.w.head,
        init,
        &mut tape,
        (W > 0).then_some(&mut *gates),
    );
    let mut gx: Vec<[f32; NX]> = (0..=T).map(|k| [0.1 * k as f32, -0.2, 0.05, 0.3]).collect();
    let gu: Vec<[f32; NU]> = (0..T).map(|k| [0.01 * k as f32, -0.02]).collect();
    let mut gl = Box::new(LstmParams::<NX, NH>::zeros());
    let mut gh = DenseParams::<NH, NU>::zeros();
    let gi = r
        .backward(
            tr.w.head.view(),
            &mut tape,
            (W > 0).then_some(&mut *gates),
            Some(&teacher),
            &mut gx,
            Some(&gu),
            Grads {
                head: Some(&mut gh),
                lstm: Some(&mut gl),
            },
        )
        .unwrap();
    let mut v = bits(&gh);
    for i in 0..LstmParams::<NX, NH>::TENSORS {
        v.extend(gl.tensor(i).iter().map(|x| x.to_bits()));
    }
    v.extend(gi.h.iter().chain(&gi.c).map(|x| x.to_bits()));
    v.extend(gx.iter().flatten().map(|x| x.to_bits()));
    v
}

#[test]
fn checkpointed_tapes_give_identical_training_gradients() {
    let tr = Training::new();
    let init = lstm_state(31);
    let want = training_grad_bits::<0, N, 0>(&tr, &init);
    assert_eq!(training_grad_bits::<13, 1, 0>(&tr, &init), want);
    assert_eq!(training_grad_bits::<7, 2, 0>(&tr, &init), want);
    assert_eq!(training_grad_bits::<3, 5, 0>(&tr, &init), want);
    assert_eq!(training_grad_bits::<2, 8, 0>(&tr, &init), want);
    // Gate tapes: full, and windows shorter than, equal to and longer than a segment.
    assert_eq!(training_grad_bits::<0, N, T>(&tr, &init), want);
    assert_eq!(training_grad_bits::<0, N, 5>(&tr, &init), want);
    assert_eq!(training_grad_bits::<3, 5, 5>(&tr, &init), want);
    assert_eq!(training_grad_bits::<2, 7, 7>(&tr, &init), want);
    assert_eq!(training_grad_bits::<3, 5, 3>(&tr, &init), want);
    assert_eq!(training_grad_bits::<2, 8, 11>(&tr, &init), want);
    assert_eq!(training_grad_bits::<13, 1, 1>(&tr, &init), want);
    assert_eq!(training_grad_bits::<5, 3, 8>(&tr, &init), want);
}

/// A training-style loss over a rollout from the initial state, with teacher forcing:
/// ρ (in `mode`) + 0.3·Σ|x̂ − demo|² + 0.2·Σ|u − demo_u|².
struct Training {
    mode: Mode,
    w: Weights,
    demo: Vec<[f32; NX]>,
    demo_u: Vec<[f32; NU]>,
    forced: Vec<bool>,
    dist: [[f32; NU]; T],
}

impl Training {
    /// The loss with smooth robustness (β = 3).
    fn new() -> Self {
        Self::with_mode(Mode::Smooth { beta: 3.0 })
    }

    fn with_mode(mode: Mode) -> Self {
        let w = Weights::random(21);
        let (demo, _) = history(&Weights::random(22), T);
        let demo_u = (0..T).map(|k| [0.3 * (k as f32).sin(), 0.05]).collect();
        let forced = (0..T).map(|k| k % 3 == 1).collect();
        Training {
            mode,
            w,
            demo,
            demo_u,
            forced,
            dist: disturbances(4)[0],
        }
    }

    /// Records the teacher-forced rollout from `init` with `policy` and `head` on `tape`;
    /// returns the closed loop and the teacher for the backward pass.
    fn record<'p, 'w, const S: usize, const L: usize, const W: usize>(
        &'p self,
        policy: &'p Policy<'w, NX, NU, NH>,
        head: &DenseParams<NH, NU>,
        init: &LstmState<NH>,
        tape: &mut Tape<NX, NU, NH, T, N, S, L>,
        gates: Option<&mut GateTape<NH, W>>,
    ) -> (Rollout<'p, 'w, Bicycle, NX, NU, NH>, Teacher<'p, NX>) {
        let r = Rollout {
            policy,
            dynamics: &Bicycle::PAPER,
        };
        let teacher = Teacher {
            states: &self.demo,
            forced: &self.forced,
        };
        let start = Start::Initial {
            x: self.demo[0],
            init,
        };
        r.forward(head.view(), start, &self.dist, Some(&teacher), tape, gates)
            .unwrap();
        (r, teacher)
    }

    /// How many components the gradient has: the LSTM's, the head's and the initial state's.
    fn parameters(&self) -> usize {
        self.w.lstm.num_params() + self.w.head.num_params() + 2 * NH
    }

    fn loss(
        &self,
        lstm: &LstmParams<NX, NH>,
        head: &DenseParams<NH, NU>,
        init: &LstmState<NH>,
        grads: Option<(
            &mut LstmParams<NX, NH>,
            &mut DenseParams<NH, NU>,
            &mut LstmState<NH>,
        )>,
    ) -> f64 {
        let mut policy = self.w.policy();
        policy.lstm = lstm.view();
        let mut tape = Box::new(Tape::<NX, NU, NH, T, N>::new());
        let (r, teacher) =
            self.record(&policy, head, init, &mut tape, None::<&mut GateTape<NH, 0>>);
        let mode = self.mode;
        let mut buf = Box::new(TrajectoryBuffers::<NX, N, NS, CAP>::new());
        let pred = &tape.states()[1..];
        let mut loss = robustness(
            &formula(),
            &signals(),
            &[self.demo[0]],
            pred,
            mode,
            &mut buf,
        )
        .unwrap() as f64;
        for k in 1..=T {
            for i in 0..NX {
                loss += 0.3 * ((tape.x[k][i] - self.demo[k][i]) as f64).powi(2);
            }
        }
        for k in 0..T {
            for i in 0..NU {
                loss += 0.2 * ((tape.head[k].u[i] - self.demo_u[k][i]) as f64).powi(2);
            }
        }
        if let Some((gl, gh, gi)) = grads {
            let mut gx = vec![[0.0f32; NX]; T + 1];
            robustness_grad(
                &formula(),
                &signals(),
                &[self.demo[0]],
                pred,
                mode,
                1.0,
                &mut buf,
                &mut gx,
            )
            .unwrap();
            for k in 1..=T {
                for i in 0..NX {
                    gx[k][i] += 0.6 * (tape.x[k][i] - self.demo[k][i]);
                }
            }
            let gu: Vec<[f32; NU]> = (0..T)
                .map(|k| core::array::from_fn(|i| 0.4 * (tape.head[k].u[i] - self.demo_u[k][i])))
                .collect();
            *gi = r
                .backward(
                    head.view(),
                    &mut tape,
                    None::<&mut GateTape<NH, 0>>,
                    Some(&teacher),
                    &mut gx,
                    Some(&gu),
                    Grads {
                        head: Some(gh),
                        lstm: Some(gl),
                    },
                )
                .unwrap();
        }
        loss
    }
}

#[test]
fn all_parameter_gradients_with_teacher_forcing() {
    let tr = Training::new();
    let checked = all_parameter_gradients(&tr, false);
    assert_eq!(checked, tr.parameters());
}

#[test]
fn all_parameter_gradients_exact_away_from_kinks() {
    // Exact robustness is piecewise smooth: a component whose one-sided differences disagree
    // moves a min/max argument across a tie within ±H, and is skipped; every other one must
    // match, and most must be checked.
    let tr = Training::with_mode(Mode::Exact);
    let checked = all_parameter_gradients(&tr, true);
    let total = tr.parameters();
    assert!(
        checked * 4 >= total * 3,
        "only {checked} of {total} components were away from kinks"
    );
}

/// Checks ∂loss/∂(LSTM, head, initial state) of `tr` against central differences (skipping
/// components at a kink where `skip_kinks`); returns how many components it checked.
fn all_parameter_gradients(tr: &Training, skip_kinks: bool) -> usize {
    let init = lstm_state(31);
    let mut gl = Box::new(LstmParams::zeros());
    let mut gh = DenseParams::zeros();
    let mut gi = LstmState::zeros();
    let f0 = tr.loss(
        &tr.w.lstm,
        &tr.w.head,
        &init,
        Some((&mut gl, &mut gh, &mut gi)),
    );
    let mut checked = 0;
    let fd_l = fd_params(&*tr.w.lstm, H, |l| tr.loss(l, &tr.w.head, &init, None));
    for i in 0..LstmParams::<NX, NH>::TENSORS {
        checked += check(
            &format!("lstm tensor {i}"),
            gl.tensor(i),
            &fd_l[i],
            skip_kinks,
        );
    }
    let fd_h = fd_params(&tr.w.head, H, |h| tr.loss(&tr.w.lstm, h, &init, None));
    for i in 0..2 {
        checked += check(
            &format!("head tensor {i}"),
            gh.tensor(i),
            &fd_h[i],
            skip_kinks,
        );
    }
    // The initial state, as two parameter-like vectors.
    for which in 0..2 {
        for j in 0..NH {
            let mut p = init;
            let mut m = init;
            let (vp, vm) = if which == 0 {
                (&mut p.h[j], &mut m.h[j])
            } else {
                (&mut p.c[j], &mut m.c[j])
            };
            *vp += H;
            *vm -= H;
            let (fp, fm) = (
                tr.loss(&tr.w.lstm, &tr.w.head, &p, None),
                tr.loss(&tr.w.lstm, &tr.w.head, &m, None),
            );
            let h = H as f64;
            let fd = [((fp - fm) / (2.0 * h), (fp - f0) / h, (f0 - fm) / h)];
            let g = if which == 0 { gi.h[j] } else { gi.c[j] };
            checked += check(&format!("init[{which}][{j}]"), &[g], &fd, skip_kinks);
        }
    }
    checked
}

/// Nine disturbance samples: two lock-step groups of four and one left over.
fn nine_samples() -> Vec<[[f32; NU]; T]> {
    (0..3).flat_map(|s| disturbances(20 + s)).collect()
}

/// Every bit a tape holds for steps `0..steps` (states, controls, LSTM states).
fn tape_bits<const S: usize, const L: usize>(tape: &Tape<NX, NU, NH, T, N, S, L>) -> Vec<u32> {
    let mut v: Vec<u32> = tape
        .states()
        .iter()
        .flatten()
        .map(|x| x.to_bits())
        .collect();
    for k in 0..tape.steps() {
        v.extend(tape.control(k).unwrap().map(f32::to_bits));
    }
    for k in 0..=tape.steps() {
        match tape.lstm_state(k) {
            Some(s) => v.extend(s.h.iter().chain(&s.c).map(|x| x.to_bits())),
            None => v.push(u32::MAX),
        }
    }
    v
}

#[test]
fn lock_step_rollouts_are_the_single_ones() {
    let w = Weights::random(4);
    let policy = w.policy();
    let (hist, s) = history(&w, 1);
    let init = lstm_state(3);
    let dist = nine_samples();
    let ro = Rollout {
        policy: &policy,
        dynamics: &Bicycle::PAPER,
    };
    let starts = [
        Start::Cached {
            x: hist[1],
            state: &s,
        },
        Start::Initial {
            x: x0(),
            init: &init,
        },
    ];
    for (start, steps) in starts.into_iter().zip([T - 1, T]) {
        let ws: [&[[f32; NU]]; 4] = core::array::from_fn(|b| &dist[b][..steps]);
        let mut many: Vec<Tape<NX, NU, NH, T, N>> = (0..4).map(|_| Tape::new()).collect();
        let mut gates: Vec<GateTape<NH, T>> = (0..4).map(|_| GateTape::new()).collect();
        let [t0, t1, t2, t3] = &mut many[..] else {
            unreachable!()
        };
        let [g0, g1, g2, g3] = &mut gates[..] else {
            unreachable!()
        };
        ro.forward_many(
            w.head.view(),
            start,
            ws,
            [t0, t1, t2, t3],
            Some([g0, g1, g2, g3]),
        )
        .unwrap();
        for b in 0..4 {
            let (mut one, mut g) = (Tape::<NX, NU, NH, T, N>::new(), GateTape::<NH, T>::new());
            ro.forward(w.head.view(), start, ws[b], None, &mut one, Some(&mut g))
                .unwrap();
            assert_eq!(tape_bits(&many[b]), tape_bits(&one), "sample {b}");
            let gb = |g: &GateTape<NH, T>| -> Vec<u32> {
                (0..T)
                    .filter_map(|k| g.get(k))
                    .flatten()
                    .flatten()
                    .map(|x| x.to_bits())
                    .collect()
            };
            assert_eq!(gb(&gates[b]), gb(&g), "gates of sample {b}");
        }
        // Recompute mode (no gate tapes) and a checkpointed tape.
        let mut ck: Vec<Tape<NX, NU, NH, T, N, 5, 3>> = (0..4).map(|_| Tape::new()).collect();
        let [c0, c1, c2, c3] = &mut ck[..] else {
            unreachable!()
        };
        ro.forward_many(
            w.head.view(),
            start,
            ws,
            [c0, c1, c2, c3],
            None::<[&mut GateTape<NH, 0>; 4]>,
        )
        .unwrap();
        for b in 0..4 {
            let mut one = Tape::<NX, NU, NH, T, N, 5, 3>::new();
            ro.forward(
                w.head.view(),
                start,
                ws[b],
                None,
                &mut one,
                None::<&mut GateTape<NH, 0>>,
            )
            .unwrap();
            assert_eq!(ck[b].states(), one.states(), "checkpointed sample {b}");
        }
    }
    // Unequal lengths are an error, not a panic.
    let mut tp: Vec<Tape<NX, NU, NH, T, N>> = (0..2).map(|_| Tape::new()).collect();
    let [a, b] = &mut tp[..] else { unreachable!() };
    let err = ro.forward_many(
        w.head.view(),
        starts[0],
        [&dist[0][..3], &dist[1][..4]],
        [a, b],
        None::<[&mut GateTape<NH, 0>; 2]>,
    );
    assert_eq!(err, Err(tfstl::rollout::RolloutError::LengthMismatch));
}

#[test]
fn lock_step_estimates_and_adaptation_change_no_bit() {
    use tfstl::adapt::{AdaptConfig, HeadState, adapt};
    use tfstl::optim::{Optimizer, Sgd};
    let w = Weights::random(5);
    let policy = w.policy();
    let (hist, s) = history(&w, 1);
    let signals = signals();
    let formula = formula();
    let dist = nine_samples();
    for m in [4, 8, 9] {
        let est = after_history(
            &policy,
            &formula,
            &signals,
            &hist,
            &s,
            &dist[..m],
            Mode::Exact,
        );
        let mut one = Box::new(Buf::new());
        let mut many = Box::new(AdaptBuffers::<NX, NU, NH, T, N, NS, CAP, 0, N, 9, 9>::new());
        let mut eight = Box::new(AdaptBuffers::<NX, NU, NH, T, N, NS, CAP, 0, N, 8, 0>::new());
        let r1 = est.value(w.head.view(), &mut one).unwrap();
        assert_eq!(
            r1.to_bits(),
            est.value(w.head.view(), &mut many).unwrap().to_bits()
        );
        assert_eq!(
            r1.to_bits(),
            est.value(w.head.view(), &mut eight).unwrap().to_bits()
        );
        // The gradient: with a tape and a gate tape per sample (nine) its rollouts and backward
        // passes run in lock step; with one tape, or eight without gate tapes, one sample after
        // another. Fresh buffers, so no tape already holds a rollout.
        let grads: Vec<_> = (0..3)
            .map(|run| {
                let mut g = DenseParams::<NH, NU>::zeros();
                let head = w.head.view();
                let r = match run {
                    0 => est.value_and_grad(head, &mut Box::new(Buf::new()), None, &mut g),
                    1 => est.value_and_grad(
                        head,
                        &mut Box::new(AdaptBuffers::<NX, NU, NH, T, N, NS, CAP, 0, N, 9, 9>::new()),
                        None,
                        &mut g,
                    ),
                    _ => est.value_and_grad(
                        head,
                        &mut Box::new(AdaptBuffers::<NX, NU, NH, T, N, NS, CAP, 0, N, 8, 0>::new()),
                        None,
                        &mut g,
                    ),
                }
                .unwrap();
                (r.to_bits(), bits(&g))
            })
            .collect();
        assert_eq!(r1.to_bits(), grads[0].0);
        assert_eq!(
            grads[0], grads[1],
            "{m} samples, 9 tapes with gates: gradient"
        );
        assert_eq!(grads[0], grads[2], "{m} samples, 8 tapes: gradient");
        // Adam's first steps are ≈ lr · sign(g), blind to a gradient's last bits; SGD's step
        // carries every bit of the gradient into the head.
        for optimizer in [
            AdaptConfig::default().optimizer,
            Optimizer::Sgd(Sgd {
                lr: 0.01,
                ..Default::default()
            }),
        ] {
            let cfg = AdaptConfig {
                samples: m as u16,
                max_steps: 3,
                optimizer,
                ..Default::default()
            };
            let mut heads = Vec::new();
            for run in 0..3 {
                let mut head = Box::new(HeadState::<NH, NU>::new());
                head.reset(w.head.view());
                let r = match run {
                    0 => adapt(&cfg, &est, &mut head, &mut one),
                    1 => adapt(&cfg, &est, &mut head, &mut many),
                    _ => adapt(&cfg, &est, &mut head, &mut eight),
                }
                .unwrap();
                assert!(r.steps > 0, "a case that adapts: {r:?}");
                heads.push((r.rho_after.to_bits(), r.steps, bits(&head.head)));
            }
            assert_eq!(
                heads[0], heads[1],
                "{m} samples, 9 tapes with gates, {optimizer:?}"
            );
            assert_eq!(heads[0], heads[2], "{m} samples, 8 tapes, {optimizer:?}");
        }
    }
}

/// `Rollout::backward_many` gives each of three rollouts the state adjoints of
/// `Rollout::backward`, and its recorded control adjoints, added by `Rollout::head_grad` in
/// sample order, the head gradient bit for bit (from the initial state and from a cached one).
#[test]
fn backward_many_is_backward_per_rollout() {
    let w = Weights::random(9);
    let policy = w.policy();
    let r = Rollout {
        policy: &policy,
        dynamics: &Bicycle::PAPER,
    };
    let dist = nine_samples();
    let init = lstm_state(3);
    for start in [
        Start::Initial {
            x: x0(),
            init: &init,
        },
        Start::Cached {
            x: x0(),
            state: &init,
        },
    ] {
        let mut tapes: Vec<Tape<NX, NU, NH, T, N>> = (0..3).map(|_| Tape::new()).collect();
        let mut gates: Vec<GateTape<NH, T>> = (0..3).map(|_| GateTape::new()).collect();
        for b in 0..3 {
            r.forward(
                w.head.view(),
                start,
                &dist[b],
                None,
                &mut tapes[b],
                Some(&mut gates[b]),
            )
            .unwrap();
        }
        // A loss adjoint on every predicted state.
        let seed: Vec<Vec<[f32; NX]>> = (0..3)
            .map(|b| {
                (0..=T)
                    .map(|k| {
                        core::array::from_fn(|i| ((b * 31 + k * 7 + i) % 13) as f32 * 0.1 - 0.6)
                    })
                    .collect()
            })
            .collect();
        let mut want_grad = DenseParams::<NH, NU>::zeros();
        let mut want_gx = seed.clone();
        for b in 0..3 {
            let grads = Grads {
                head: Some(&mut want_grad),
                lstm: None,
            };
            r.backward(
                w.head.view(),
                &mut tapes[b],
                Some(&mut gates[b]),
                None,
                &mut want_gx[b],
                None,
                grads,
            )
            .unwrap();
        }
        let mut got_gx = seed.clone();
        let mut du = vec![[[0.0f32; NU]; T]; 3];
        {
            let [t0, t1, t2] = &mut tapes[..] else {
                unreachable!()
            };
            let [x0, x1, x2] = &mut got_gx[..] else {
                unreachable!()
            };
            let [d0, d1, d2] = &mut du[..] else {
                unreachable!()
            };
            r.backward_many(
                w.head.view(),
                [t0, t1, t2],
                [&gates[0], &gates[1], &gates[2]],
                [&mut x0[..], &mut x1[..], &mut x2[..]],
                [&mut d0[..], &mut d1[..], &mut d2[..]],
            )
            .unwrap();
        }
        let mut got_grad = DenseParams::<NH, NU>::zeros();
        for b in 0..3 {
            r.head_grad(w.head.view(), &tapes[b], &du[b], &mut got_grad)
                .unwrap();
        }
        let gx_bits = |g: &Vec<Vec<[f32; NX]>>| -> Vec<u32> {
            g.iter().flatten().flatten().map(|x| x.to_bits()).collect()
        };
        assert_eq!(gx_bits(&got_gx), gx_bits(&want_gx), "state adjoints");
        assert_eq!(bits(&got_grad), bits(&want_grad), "head gradient");
    }
}
