//! End-to-end controller costs at the paper's sizes, one host core.
//!
//! NH ∈ {32, 128}, T = 55 (N = 56 states), M ∈ {1, 4, 16} disturbance samples, the paper's
//! coverage spec `((F G[0,8] cov) U (F G goal)) & G !obs` for x_cov = 5, exact semantics:
//!
//! - `rollout_rho`: `Estimate::value` — M full-horizon rollouts from t = 0 plus robustness;
//! - `rollout_grad_recompute` / `rollout_grad_full`: `Estimate::value_and_grad` (rollouts,
//!   robustness gradient, BPTT to the head) with one tape, recomputing the gates or with a
//!   gate tape; `rollout_grad_tapes`: the same with a tape and a gate tape per sample (the
//!   host's buffers: the rollouts run in lock step first);
//! - `tfstar3_step`: `Controller::step` at t = 0 with `Strategy::TfStar(3)`, a worst case (the
//!   setup asserts that all three optimiser steps were taken: random weights never satisfy the
//!   spec, and three Adam steps at lr 1e-3 cannot change that);
//! - `tf_step`: `Controller::step` with `Strategy::Tf` (one LSTM update and the head).
//!
//! Weights are U(±1/√NH) (PyTorch's LSTM and Linear initialisation, so the LSTM is not
//! saturated), drawn from a SplitMix64 stream that `bench/torch_reference.py` reproduces bit
//! for bit; the disturbances of the estimate benches come from the same stream. The setup
//! prints `tfstl-check` lines (E[ρ] and the head-gradient norm) that `bench/compare.py` sets
//! beside the PyTorch reference's values, so both sides are seen to compute the same thing.

use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::time::{Duration, Instant};
use tfstl::adapt::{AdaptBuffers, AdaptConfig, Estimate};
use tfstl::controller::{Controller, ControllerState, Strategy};
use tfstl::dynamics::{Bicycle, Dynamics};
use tfstl::nn::{DenseParams, LstmParams, LstmState, PackRow, ParamSet, pack_rows};
use tfstl::policy::{Policy, Standardise};
use tfstl::rollout::{GateTape, Rollout, Start};
use tfstl::stl::{Cmp, Formula, Interval, Mode, SignalMap, SignalSet};

const NX: usize = 4;
const NU: usize = 2;
const T: usize = 55;
const N: usize = T + 1;
/// Disturbance-sample capacity; the benches use the first `m` of them.
const MCAP: usize = 16;
const MS: [usize; 3] = [1, 4, 16];
const NS: usize = 4;
const CAP: usize = 16;

/// The initial state (inside the paper's initial set) and the standardisation.
const X0: [f32; NX] = [4.0, -3.0, 1.2, 1.0];
const MEAN: [f32; NX] = [5.0, 4.0, 1.57, 1.5];
const STD: [f32; NX] = [3.0, 6.0, 0.8, 1.5];
/// Stream seed; `bench/torch_reference.py` uses the same.
const SEED: u64 = 0x7F57_1000;

type Buf<const NH: usize> = AdaptBuffers<NX, NU, NH, T, N, NS, CAP>;
/// A tape per sample: estimates roll four samples out in lock step.
type BufTapes<const NH: usize> = AdaptBuffers<NX, NU, NH, T, N, NS, CAP, 0, N, MCAP, 0>;
/// A tape and a gate tape per sample (the host's buffers): a gradient rolls its samples out in
/// lock step first, and no backward pass recomputes gates.
type BufGates<const NH: usize> = AdaptBuffers<NX, NU, NH, T, N, NS, CAP, 0, N, MCAP, MCAP>;
type State<const NH: usize> = ControllerState<NX, NU, NH, T, N, MCAP, NS, CAP>;
/// A tape and a gate tape per sample: no forward pass for a gradient, no recomputed gates.
type StateTapes<const NH: usize> =
    ControllerState<NX, NU, NH, T, N, MCAP, NS, CAP, 0, N, MCAP, MCAP>;

/// SplitMix64; `sym` as in `benches/nn.rs`, `unit` the top 53 bits as an f64 in [0, 1).
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// `scale · u`, u uniform on the 24-bit grid of [−1, 1) (exact in f32).
    fn sym(&mut self, scale: f32) -> f32 {
        scale * ((self.next() >> 40) as f32 / (1u64 << 23) as f32 - 1.0)
    }

    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }

    fn fill<P: ParamSet>(&mut self, p: &mut P, scale: f32) {
        for i in 0..P::TENSORS {
            for v in p.tensor_mut(i) {
                *v = self.sym(scale);
            }
        }
    }
}

/// Weights, LSTM states and disturbance samples for one hidden size.
struct Setup<const NH: usize> {
    lstm: Box<LstmParams<NX, NH>>,
    head: Box<DenseParams<NH, NU>>,
    /// `(h0, c0)` as the init nets would give it.
    init: LstmState<NH>,
    /// The LSTM state after consuming `X0` from `init`.
    cached: LstmState<NH>,
    w: Box<[[[f32; NU]; T]; MCAP]>,
    /// The LSTM's packed copy (`nn::LstmPack`), which the benched policy uses unless
    /// `TFSTL_BENCH_UNPACKED` is set (for side-by-side runs).
    pack: Vec<PackRow>,
}

impl<const NH: usize> Setup<NH> {
    /// Draws, in this order: LSTM tensors, head tensors (all U(±1/√NH)), h0 and c0 (U(±0.5)),
    /// then the disturbances `w[m][k][i] = σ_i · z` with Box–Muller pairs (cos first).
    fn new() -> Self {
        let mut r = SplitMix(SEED + NH as u64);
        let scale = 1.0 / (NH as f32).sqrt();
        let mut lstm = Box::new(LstmParams::zeros());
        r.fill(&mut *lstm, scale);
        let mut head = Box::new(DenseParams::zeros());
        r.fill(&mut *head, scale);
        let mut init = LstmState::zeros();
        for v in init.h.iter_mut().chain(init.c.iter_mut()) {
            *v = r.sym(0.5);
        }
        let std = Bicycle::PAPER.disturbance_std();
        let mut w = Box::new([[[0.0; NU]; T]; MCAP]);
        let mut spare = None;
        for wk in w.as_flattened_mut() {
            for i in 0..NU {
                let z = spare.take().unwrap_or_else(|| {
                    let (u1, u2) = (1.0 - r.unit(), r.unit());
                    let rad = (-2.0 * u1.ln()).sqrt();
                    let th = std::f64::consts::TAU * u2;
                    spare = Some(rad * th.sin());
                    rad * th.cos()
                });
                wk[i] = std[i] * z as f32;
            }
        }
        let mut cached = init;
        let mut gates = [[0.0; NH]; 4];
        let xin = standardise().apply(&X0);
        lstm.view().step_in_place(&xin, &mut cached, &mut gates);
        let mut pack = vec![PackRow::ZERO; pack_rows(NX, NH)];
        lstm.view().pack_into(&mut pack).expect("the LSTM packs");
        Setup {
            lstm,
            head,
            init,
            cached,
            w,
            pack,
        }
    }

    /// The policy, with the packed LSTM copy if `packed`.
    fn policy(&self, packed: bool) -> Policy<'_, NX, NU, NH> {
        let (u_lo, u_hi) = Bicycle::PAPER.control_bounds();
        let lstm = self.lstm.view();
        Policy {
            lstm: if packed {
                lstm.with_pack(&self.pack).expect("its own packed copy")
            } else {
                lstm
            },
            head: self.head.view(),
            input: standardise(),
            u_lo,
            u_hi,
        }
    }
}

fn standardise() -> Standardise<NX> {
    Standardise {
        mean: MEAN,
        std: STD,
    }
}

/// Signals `d_cov`, `V`, `d_goal`, `d_obs` for x_cov = 5: coverage disc (5, 3.5) r 2,
/// obstacle (5, 9) r 1.5, goal (5, 13) r 1.
fn signals() -> SignalSet<NS> {
    let circle = |centre, radius| SignalMap::Circle {
        x: 0,
        y: 1,
        centre,
        radius,
    };
    let mut s = SignalSet::new();
    s.push("d_cov", circle([5.0, 3.5], 2.0)).expect("capacity");
    s.push("V", SignalMap::Component { index: 3 })
        .expect("capacity");
    s.push("d_goal", circle([5.0, 13.0], 1.0))
        .expect("capacity");
    s.push("d_obs", circle([5.0, 9.0], 1.5)).expect("capacity");
    s
}

/// `((F G[0,8] cov) U (F G goal)) & G !obs`, cov = `d_cov < 0 & V < 2`,
/// goal = `d_goal < 0 & V < 0.5`, obs = `d_obs < 0`.
fn formula() -> Formula<CAP> {
    let mut f = Formula::new();
    let build = |f: &mut Formula<CAP>| -> Result<(), tfstl::stl::FormulaError> {
        let a = f.pred(0, Cmp::Lt, 0.0)?;
        let b = f.pred(1, Cmp::Lt, 2.0)?;
        let cov = f.and(a, b)?;
        let g8 = f.always(Interval::bounded(0, 8)?, cov)?;
        let lhs = f.eventually(Interval::ALL, g8)?;
        let c = f.pred(2, Cmp::Lt, 0.0)?;
        let d = f.pred(1, Cmp::Lt, 0.5)?;
        let goal = f.and(c, d)?;
        let gg = f.always(Interval::ALL, goal)?;
        let rhs = f.eventually(Interval::ALL, gg)?;
        let until = f.until(Interval::ALL, lhs, rhs)?;
        let o = f.pred(3, Cmp::Lt, 0.0)?;
        let no = f.not(o)?;
        let safe = f.always(Interval::ALL, no)?;
        f.and(until, safe)?;
        Ok(())
    };
    build(&mut f).expect("the paper's spec fits CAP nodes");
    f
}

/// Everything the benches of one hidden size borrow.
struct Ctx<'a, const NH: usize> {
    s: &'a Setup<NH>,
    policy: Policy<'a, NX, NU, NH>,
    /// The policy without the packed copy, for the checks.
    plain: Policy<'a, NX, NU, NH>,
    formula: &'a Formula<CAP>,
    signals: &'a SignalSet<NS>,
}

impl<'a, const NH: usize> Ctx<'a, NH> {
    fn estimate(&'a self, m: usize) -> Estimate<'a, 'a, Bicycle, NX, NU, NH, T, CAP, NS> {
        self.estimate_with(&self.policy, m)
    }

    fn estimate_with(
        &'a self,
        policy: &'a Policy<'a, NX, NU, NH>,
        m: usize,
    ) -> Estimate<'a, 'a, Bicycle, NX, NU, NH, T, CAP, NS> {
        Estimate {
            rollout: Rollout {
                policy,
                dynamics: &Bicycle::PAPER,
            },
            formula: self.formula,
            signals: self.signals,
            start: Start::Cached {
                x: X0,
                state: &self.s.cached,
            },
            history: std::slice::from_ref(&X0),
            w: &self.s.w[..m],
            steps: T,
            mode: Mode::Exact,
        }
    }

    fn controller(
        &'a self,
        strategy: Strategy,
        m: usize,
    ) -> Controller<'a, 'a, Bicycle, NX, NU, NH, CAP> {
        Controller {
            policy: &self.policy,
            dynamics: &Bicycle::PAPER,
            formula: self.formula,
            strategy,
            adapt: AdaptConfig {
                samples: m as u16,
                ..Default::default()
            },
        }
    }

    /// Prints the values `bench/compare.py` checks against PyTorch (and their bits, to compare
    /// builds), and asserts that the TF*-3 case really takes all three steps.
    fn check(&self) {
        let mut buf = Box::new(Buf::<NH>::new());
        for m in MS {
            let est = self.estimate(m);
            let rho = est.value(self.s.head.view(), &mut buf).expect("estimate");
            let rho_plain = self
                .estimate_with(&self.plain, m)
                .value(self.s.head.view(), &mut buf)
                .expect("estimate");
            assert_eq!(
                rho.to_bits(),
                rho_plain.to_bits(),
                "the packed copy changes no bit"
            );
            let mut tapes = Box::new(BufTapes::<NH>::new());
            let rho_tapes = est.value(self.s.head.view(), &mut tapes).expect("estimate");
            assert_eq!(
                rho.to_bits(),
                rho_tapes.to_bits(),
                "lock step changes no bit"
            );
            let mut grad = DenseParams::zeros();
            let rho_g = est
                .value_and_grad(self.s.head.view(), &mut buf, None, &mut grad)
                .expect("gradient");
            assert_eq!(rho.to_bits(), rho_g.to_bits());
            let mut grad_tapes = DenseParams::zeros();
            let mut gates = Box::new(BufGates::<NH>::new());
            let rho_gt = est
                .value_and_grad(self.s.head.view(), &mut gates, None, &mut grad_tapes)
                .expect("gradient");
            assert!(
                rho_gt.to_bits() == rho.to_bits()
                    && (0..2).all(|i| {
                        let bits = |g: &DenseParams<NH, NU>| {
                            g.tensor(i).iter().map(|x| x.to_bits()).collect::<Vec<_>>()
                        };
                        bits(&grad) == bits(&grad_tapes)
                    }),
                "a tape per sample changes no bit of the gradient"
            );
            let norm: f64 = (0..2)
                .flat_map(|i| grad.tensor(i).iter())
                .map(|&g| g as f64 * g as f64)
                .sum::<f64>()
                .sqrt();
            let ctl = self.controller(Strategy::TfStar(3), m);
            let mut st = Box::new(State::<NH>::new());
            ctl.reset(&mut st, &self.s.init, self.signals, 1);
            let (u, report) = ctl.step(&mut st, &X0).expect("TF*-3 step");
            let a = report.adapt.expect("TF* adapts");
            assert!(
                a.steps == 3 && !a.reverted && a.rho_after < 0.0,
                "the TF*-3 bench must be a worst case: {a:?}"
            );
            let mut st = Box::new(StateTapes::<NH>::new());
            ctl.reset(&mut st, &self.s.init, self.signals, 1);
            let (u_tapes, report_tapes) = ctl.step(&mut st, &X0).expect("TF*-3 step");
            assert!(
                report_tapes == report && u_tapes.map(f32::to_bits) == u.map(f32::to_bits),
                "a tape per sample changes no bit: {report_tapes:?} against {report:?}"
            );
            eprintln!(
                "tfstl-check nh={NH} m={m} rho={rho:.6} grad_norm={norm:.6e} \
                 tfstar3_rho_before={:.6} tfstar3_rho_after={:.6} tfstar3_steps={} \
                 rho_bits={:#010x} grad_norm_bits={:#018x}",
                a.rho_before,
                a.rho_after,
                a.steps,
                rho.to_bits(),
                norm.to_bits()
            );
        }
    }

    fn rollout_rho(&self, g: &mut BenchmarkGroup<'_, WallTime>) {
        let mut buf = Box::new(BufTapes::<NH>::new());
        for m in MS {
            let est = self.estimate(m);
            g.bench_function(format!("nh{NH}_m{m}"), |b| {
                b.iter(|| est.value(black_box(self.s.head.view()), &mut buf))
            });
        }
    }

    /// `Estimate::value_and_grad` with `buf`, and a gate tape of its own when `full`.
    fn rollout_grad<const MT: usize, const G: usize>(
        &self,
        g: &mut BenchmarkGroup<'_, WallTime>,
        buf: &mut AdaptBuffers<NX, NU, NH, T, N, NS, CAP, 0, N, MT, G>,
        full: bool,
    ) {
        let mut gates = Box::new(GateTape::<NH, T>::new());
        let mut grad = Box::new(DenseParams::<NH, NU>::zeros());
        for m in MS {
            let est = self.estimate(m);
            g.bench_function(format!("nh{NH}_m{m}"), |b| {
                b.iter(|| {
                    grad.zero();
                    let gt = full.then_some(&mut *gates);
                    let rho = est.value_and_grad(black_box(self.s.head.view()), buf, gt, &mut grad);
                    black_box(&*grad);
                    rho
                })
            });
        }
    }

    /// One TF*-3 step at t = 0 per iteration in `st`; the episode reset before it is not
    /// timed.
    fn tfstar3_step<const MT: usize, const G: usize>(
        &self,
        g: &mut BenchmarkGroup<'_, WallTime>,
        st: &mut ControllerState<NX, NU, NH, T, N, MCAP, NS, CAP, 0, N, MT, G>,
    ) {
        for m in MS {
            let ctl = self.controller(Strategy::TfStar(3), m);
            g.bench_function(format!("nh{NH}_m{m}"), |b| {
                b.iter_custom(|iters| {
                    let mut total = Duration::ZERO;
                    for _ in 0..iters {
                        ctl.reset(st, &self.s.init, self.signals, 1);
                        let t0 = Instant::now();
                        let out = ctl.step(st, black_box(&X0));
                        total += t0.elapsed();
                        black_box(out).expect("TF*-3 step");
                    }
                    total
                })
            });
        }
    }

    /// TF steps over whole episodes (t = 0..T); the resets between episodes are not timed.
    fn tf_step(&self, g: &mut BenchmarkGroup<'_, WallTime>) {
        let mut st = Box::new(State::<NH>::new());
        let ctl = self.controller(Strategy::Tf, 1);
        g.bench_function(format!("nh{NH}"), |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                let mut left = iters;
                while left > 0 {
                    let k = left.min(T as u64);
                    ctl.reset(&mut st, &self.s.init, self.signals, 1);
                    let t0 = Instant::now();
                    for _ in 0..k {
                        black_box(ctl.step(&mut st, black_box(&X0))).expect("TF step");
                    }
                    total += t0.elapsed();
                    left -= k;
                }
                total
            })
        });
    }
}

fn benches(c: &mut Criterion) {
    eprintln!(
        "tfstl-build vector_unit={} lock_step={}",
        tfstl::nn::kernel::VECTOR_UNIT,
        tfstl::nn::kernel::LOCK_STEP
    );
    let (s32, s128) = (Setup::<32>::new(), Setup::<128>::new());
    let (formula, signals) = (formula(), signals());
    let packed = std::env::var_os("TFSTL_BENCH_UNPACKED").is_none();
    let c32 = Ctx {
        s: &s32,
        policy: s32.policy(packed),
        plain: s32.policy(false),
        formula: &formula,
        signals: &signals,
    };
    let c128 = Ctx {
        s: &s128,
        policy: s128.policy(packed),
        plain: s128.policy(false),
        formula: &formula,
        signals: &signals,
    };
    c32.check();
    c128.check();

    let mut g = c.benchmark_group("rollout_rho");
    c32.rollout_rho(&mut g);
    c128.rollout_rho(&mut g);
    g.finish();
    for (name, full) in [
        ("rollout_grad_recompute", false),
        ("rollout_grad_full", true),
    ] {
        let mut g = c.benchmark_group(name);
        c32.rollout_grad(&mut g, &mut Box::new(Buf::<32>::new()), full);
        c128.rollout_grad(&mut g, &mut Box::new(Buf::<128>::new()), full);
        g.finish();
    }
    // The host's buffers: a tape and a gate tape per sample.
    let mut g = c.benchmark_group("rollout_grad_tapes");
    c32.rollout_grad(&mut g, &mut Box::new(BufGates::<32>::new()), false);
    c128.rollout_grad(&mut g, &mut Box::new(BufGates::<128>::new()), false);
    g.finish();
    let mut g = c.benchmark_group("tfstar3_step");
    g.sample_size(50);
    c32.tfstar3_step(&mut g, &mut Box::new(State::<32>::new()));
    c128.tfstar3_step(&mut g, &mut Box::new(State::<128>::new()));
    g.finish();
    let mut g = c.benchmark_group("tfstar3_step_tapes");
    g.sample_size(50);
    c32.tfstar3_step(&mut g, &mut Box::new(StateTapes::<32>::new()));
    c128.tfstar3_step(&mut g, &mut Box::new(StateTapes::<128>::new()));
    g.finish();
    let mut g = c.benchmark_group("tf_step");
    c32.tf_step(&mut g);
    c128.tf_step(&mut g);
    g.finish();
}

criterion_group!(controller, benches);
criterion_main!(controller);
