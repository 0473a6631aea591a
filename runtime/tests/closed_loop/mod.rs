//! A small closed-loop model for the rollout, adaptation and controller tests: the paper's
//! bicycle and coverage-style spec with a random NH = 8 policy over a 12-step horizon.
#![allow(dead_code)]

use tfstl::adapt::AdaptConfig;
use tfstl::controller::{Controller, Strategy};
use tfstl::dynamics::{Bicycle, Dynamics};
use tfstl::nn::{DenseParams, LstmParams, LstmState, ParamSet};
use tfstl::policy::{Policy, Standardise};
use tfstl::rng::Rng;
use tfstl::stl::{Cmp, Formula, Interval, SignalMap, SignalSet};

pub const NX: usize = 4;
pub const NU: usize = 2;
pub const NH: usize = 8;
pub const T: usize = 12;
pub const N: usize = T + 1;
pub const M: usize = 3;
pub const NS: usize = 4;
pub const CAP: usize = 24;

/// Owned weights of the test policy.
pub struct Weights {
    pub lstm: Box<LstmParams<NX, NH>>,
    pub head: DenseParams<NH, NU>,
}

pub fn fill<P: ParamSet>(p: &mut P, rng: &mut Rng, scale: f32) {
    for i in 0..P::TENSORS {
        for v in p.tensor_mut(i) {
            *v = rng.uniform_in(-scale, scale);
        }
    }
}

impl Weights {
    pub fn random(seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        let mut lstm = Box::new(LstmParams::zeros());
        fill(&mut *lstm, &mut rng, 0.6);
        let mut head = DenseParams::zeros();
        fill(&mut head, &mut rng, 0.6);
        // Drive forward and slightly left, so trajectories move through the regions.
        head.b = [0.4, 0.1];
        Weights { lstm, head }
    }

    pub fn policy(&self) -> Policy<'_, NX, NU, NH> {
        let (lo, hi) = Bicycle::PAPER.control_bounds();
        Policy {
            lstm: self.lstm.view(),
            head: self.head.view(),
            input: Standardise {
                mean: [5.0, 2.0, 1.5, 1.0],
                std: [3.0, 5.0, 0.8, 1.0],
            },
            u_lo: lo,
            u_hi: hi,
        }
    }
}

/// Signals `d_cov`, `V`, `d_goal`, `d_obs` for a scaled-down coverage task around the start.
pub fn signals() -> SignalSet<NS> {
    let mut s = SignalSet::new();
    s.push(
        "d_cov",
        SignalMap::Circle {
            x: 0,
            y: 1,
            centre: [5.0, -1.0],
            radius: 1.5,
        },
    )
    .unwrap();
    s.push("V", SignalMap::Component { index: 3 }).unwrap();
    s.push(
        "d_goal",
        SignalMap::Circle {
            x: 0,
            y: 1,
            centre: [5.5, 2.0],
            radius: 1.0,
        },
    )
    .unwrap();
    s.push(
        "d_obs",
        SignalMap::Circle {
            x: 0,
            y: 1,
            centre: [3.0, 0.5],
            radius: 0.7,
        },
    )
    .unwrap();
    s
}

/// `((F G[0,2] (d_cov < 0 & V < 2)) U (F G (d_goal < 0 & V < 1.5))) & G !(d_obs < 0)`.
pub fn formula() -> Formula<CAP> {
    let mut f = Formula::new();
    let a = f.pred(0, Cmp::Lt, 0.0).unwrap();
    let b = f.pred(1, Cmp::Lt, 2.0).unwrap();
    let cov = f.and(a, b).unwrap();
    let g = f.always(Interval::bounded(0, 2).unwrap(), cov).unwrap();
    let lhs = f.eventually(Interval::ALL, g).unwrap();
    let c = f.pred(2, Cmp::Lt, 0.0).unwrap();
    let d = f.pred(1, Cmp::Lt, 1.5).unwrap();
    let goal = f.and(c, d).unwrap();
    let gg = f.always(Interval::ALL, goal).unwrap();
    let rhs = f.eventually(Interval::ALL, gg).unwrap();
    let u = f.until(Interval::ALL, lhs, rhs).unwrap();
    let o = f.pred(3, Cmp::Lt, 0.0).unwrap();
    let no = f.not(o).unwrap();
    let safe = f.always(Interval::ALL, no).unwrap();
    f.and(u, safe).unwrap();
    f
}

pub fn x0() -> [f32; NX] {
    [4.2, -2.6, 1.3, 1.2]
}

pub fn lstm_state(seed: u64) -> LstmState<NH> {
    let mut rng = Rng::new(seed);
    let mut s = LstmState::zeros();
    for v in s.h.iter_mut().chain(s.c.iter_mut()) {
        *v = rng.uniform_in(-0.5, 0.5);
    }
    s
}

pub fn disturbances(seed: u64) -> [[[f32; NU]; T]; M] {
    let mut rng = Rng::new(seed);
    let std = Bicycle::PAPER.disturbance_std();
    let mut w = [[[0.0; NU]; T]; M];
    for s in w.iter_mut() {
        for k in s.iter_mut() {
            for i in 0..NU {
                k[i] = std[i] * rng.gaussian();
            }
        }
    }
    w
}

/// Central differences of `f` over every element of every tensor of `p`, in f64 from f32
/// evaluations; also returns the one-sided differences so callers can skip kinks.
pub fn fd_params<P: ParamSet + Clone>(
    p: &P,
    h: f32,
    mut f: impl FnMut(&P) -> f64,
) -> Vec<Vec<(f64, f64, f64)>> {
    let mut q = p.clone();
    let f0 = f(p);
    (0..P::TENSORS)
        .map(|i| {
            (0..p.tensor(i).len())
                .map(|k| {
                    let v = p.tensor(i)[k];
                    q.tensor_mut(i)[k] = v + h;
                    let fp = f(&q);
                    q.tensor_mut(i)[k] = v - h;
                    let fm = f(&q);
                    q.tensor_mut(i)[k] = v;
                    let h = h as f64;
                    ((fp - fm) / (2.0 * h), (fp - f0) / h, (f0 - fm) / h)
                })
                .collect()
        })
        .collect()
}

/// A controller over `policy` and `formula` with the paper's bicycle, `M` disturbance samples.
pub fn controller<'a, 'w>(
    policy: &'a Policy<'w, NX, NU, NH>,
    formula: &'a Formula<CAP>,
    strategy: Strategy,
) -> Controller<'a, 'w, Bicycle, NX, NU, NH, CAP> {
    Controller {
        policy,
        dynamics: &Bicycle::PAPER,
        formula,
        strategy,
        adapt: AdaptConfig {
            samples: M as u16,
            ..Default::default()
        },
    }
}
