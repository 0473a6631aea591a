//! A typed closed loop for adaptation studies: the runtime controller's TF*-n step rebuilt from
//! the runtime's public parts (LSTM update, disturbance samples, [`Estimate`], [`adapt`]), so
//! the paper's adaptation can be swapped for a variant ([`Adaptation`]) and traced step by
//! step.
//!
//! With [`Adaptation::Runtime`] and the blob's adaptation settings an episode is bit for bit
//! the runtime controller's `TfStar(n)` episode (same disturbance samples in the same order,
//! same LSTM updates, same head steps), so its hash equals `tfstl simulate`'s; the tests hold
//! that, which makes every difference a variant shows its own.

use super::variant::{LineSearch, line_search};
use crate::caps::{HOST_CAP, HOST_NS, HOST_TAPES, MAX_SAMPLES};
use crate::registry::{
    EncoderInput, HorizonVisitor, HostModel, HostView, ModelVisitor, with_horizon, with_model,
};
use crate::simulate::Trial;
use crate::task::Task;
use crate::tfw::TfwFile;
use cpu_time::ThreadTime;
use rayon::prelude::*;
use tfstl::adapt::{AdaptBuffers, AdaptConfig, Estimate, HeadState, adapt};
use tfstl::dynamics::Dynamics;
use tfstl::encoder::InitStateTape;
use tfstl::model::{NU, NX};
use tfstl::nn::{DenseParams, LstmState, ParamSet};
use tfstl::rng::Rng;
use tfstl::robustness::{TrajectoryBuffers, robustness};
use tfstl::rollout::{Rollout, Start};
use tfstl::stl::{Mode, SignalSet};
use tfstl_episodes::Fnv1a;

/// The adaptation buffers of the study's loop: the host controller's (a tape and a gate tape
/// per sample up to [`HOST_TAPES`]).
pub type Buffers<const NH: usize, const T: usize, const N: usize> =
    AdaptBuffers<NX, NU, NH, T, N, HOST_NS, HOST_CAP, 0, N, HOST_TAPES, HOST_TAPES>;

/// How the head adapts before each control.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Adaptation {
    /// No adaptation (TF).
    None,
    /// The runtime's Algorithm 2 with these settings (`max_steps` is `n` of TF*-n); with the
    /// blob's own settings this is the shipped TF*-n.
    Runtime(AdaptConfig),
    /// The line-search variant ([`super::variant`]).
    LineSearch(LineSearch),
}

impl Adaptation {
    /// The shipped TF*-n with the blob's settings.
    pub fn paper(blob: &AdaptConfig, n: u8) -> Adaptation {
        Adaptation::Runtime(AdaptConfig {
            max_steps: n,
            ..*blob
        })
    }

    fn samples(&self) -> usize {
        match self {
            Adaptation::None => 0,
            Adaptation::Runtime(c) => c.samples as usize,
            Adaptation::LineSearch(l) => l.samples as usize,
        }
    }

    fn mode(&self) -> Mode {
        match self {
            Adaptation::None => Mode::Exact,
            Adaptation::Runtime(c) => c.mode,
            Adaptation::LineSearch(l) => l.mode,
        }
    }
}

/// One control step of an episode as the adaptation saw it.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct StepTrace {
    /// Time step.
    pub t: usize,
    /// E\[ρ\] of the predicted trajectory with the head on entry (NaN without adaptation).
    pub rho_before: f32,
    /// E\[ρ\] with the head on return.
    pub rho_after: f32,
    /// Head steps kept.
    pub steps: u8,
    /// Forward rollouts (one per sample per estimate, and those a gradient re-ran).
    pub forwards: u32,
    /// Backward passes.
    pub backwards: u32,
    /// ‖∇E\[ρ\]‖₂ at the head on entry (0 when no gradient was taken).
    pub grad_norm: f32,
    /// Fraction of the first sample's predicted control components within 1 % of a bound.
    pub saturated: f32,
}

/// One episode.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeRun {
    /// Exact ρ of the executed trajectory.
    pub rho: f32,
    /// Executed states `x_0 ..= x_T`.
    pub states: Vec<[f32; NX]>,
    /// Commanded controls.
    pub controls: Vec<[f32; NU]>,
    /// Steps that kept at least one head step.
    pub adapted_steps: usize,
    /// FNV-1a of the bits of `x_0, u_0, x_1, …, x_T` (as `tfstl simulate`'s).
    pub hash: u64,
    /// Per step (empty unless traced).
    pub trace: Vec<StepTrace>,
    /// The largest forward and backward counts of one step.
    pub worst: (u32, u32),
    /// The largest thread CPU time of one step's adaptation call, in nanoseconds
    /// (0 where the platform has no thread clock).
    pub worst_cpu_ns: u64,
}

/// Runs every adaptation on every trial (in parallel over trials on the current rayon pool);
/// `result[i][j]` is trial `i` under `adaptations[j]`.
pub fn run(
    file: &TfwFile,
    task: &Task,
    trials: &[Trial],
    adaptations: &[Adaptation],
    trace: bool,
) -> Result<Vec<Vec<EpisodeRun>>, String> {
    for a in adaptations {
        if a.samples() > MAX_SAMPLES {
            return Err(format!("{} samples: at most {MAX_SAMPLES}", a.samples()));
        }
    }
    with_model(
        file,
        V {
            file,
            task,
            trials,
            adaptations,
            trace,
        },
    )
    .map_err(|e| e.0)?
}

type Out = Result<Vec<Vec<EpisodeRun>>, String>;

struct V<'a> {
    file: &'a TfwFile,
    task: &'a Task,
    trials: &'a [Trial],
    adaptations: &'a [Adaptation],
    trace: bool,
}

impl ModelVisitor for V<'_> {
    type Output = Out;

    fn visit<E: HostView<NE>, const NE: usize, const NH: usize>(
        self,
        model: &HostModel<'_, E, NH, NE>,
    ) -> Out {
        with_horizon(model.config.horizon as usize, L { v: &self, model }).map_err(|e| e.0)?
    }
}

struct L<'m, 'a, E, const NH: usize, const NE: usize> {
    v: &'m V<'m>,
    model: &'m HostModel<'a, E, NH, NE>,
}

impl<E: HostView<NE>, const NH: usize, const NE: usize> HorizonVisitor for L<'_, '_, E, NH, NE> {
    type Output = Out;

    fn run<const T: usize, const N: usize>(self) -> Out {
        let task = self.v.task;
        let encoder = &self.v.file.shape.encoder;
        self.v
            .trials
            .par_iter()
            .map(|trial| {
                if trial.w.len() != T {
                    return Err(format!("trial {}: horizon is {T}", trial.index));
                }
                let input = EncoderInput::for_env(encoder, task, &trial.env)
                    .map_err(|e| format!("trial {}: {e}", trial.index))?;
                let inp = E::input(&input).map_err(|e| format!("trial {}: {e}", trial.index))?;
                let mut sc = E::scratch();
                let mut signals = SignalSet::new();
                self.model
                    .signals(trial.env.params(), &mut signals)
                    .map_err(|e| format!("trial {}: environment: {e}", trial.index))?;
                let mut tape = InitStateTape::zeros();
                let mut init = LstmState::zeros();
                self.model
                    .initial_state(&inp, &trial.x0, &mut sc, &mut tape, &mut init);
                self.v
                    .adaptations
                    .iter()
                    .map(|a| {
                        episode::<E, NH, NE, T, N>(
                            self.model,
                            trial,
                            &init,
                            &signals,
                            a,
                            self.v.trace,
                        )
                        .map_err(|e| format!("trial {}: {e}", trial.index))
                    })
                    .collect()
            })
            .collect()
    }
}

/// ‖g‖₂ over the head's tensors.
fn norm<const NH: usize>(g: &DenseParams<NH, NU>) -> f32 {
    let mut s = 0.0f32;
    for i in 0..<DenseParams<NH, NU> as ParamSet>::TENSORS {
        for v in g.tensor(i) {
            s += v * v;
        }
    }
    libm::sqrtf(s)
}

/// One episode of `trial` under adaptation `a`.
fn episode<E: HostView<NE>, const NH: usize, const NE: usize, const T: usize, const N: usize>(
    model: &HostModel<'_, E, NH, NE>,
    trial: &Trial,
    init: &LstmState<NH>,
    signals: &SignalSet<HOST_NS>,
    a: &Adaptation,
    trace: bool,
) -> Result<EpisodeRun, String> {
    let policy = &model.policy;
    let bike = &model.config.dynamics;
    let formula = &model.config.formula;
    let mut lstm = *init;
    let mut head: Box<HeadState<NH, NU>> = Box::new(HeadState::new());
    head.reset(policy.head);
    let mut ls_state = Box::new(super::variant::LineSearchState::<NH>::new());
    ls_state.reset(policy.head);
    let mut buf: Box<Buffers<NH, T, N>> = Box::new(AdaptBuffers::new());
    let mut w: Box<[[[f32; NU]; T]; MAX_SAMPLES]> = Box::new([[[0.0; NU]; T]; MAX_SAMPLES]);
    let mut gtmp: Box<DenseParams<NH, NU>> = Box::new(DenseParams::zeros());
    let mut history = vec![[0.0f32; NX]; N];
    let mut rng = Rng::new(trial.seed);
    let std = bike.disturbance_std();
    let m = a.samples();
    let mut hash = Fnv1a::new();
    hash.f32s(&trial.x0);
    let mut states = Vec::with_capacity(N);
    let mut controls = Vec::with_capacity(T);
    let mut tr = Vec::new();
    let mut adapted = 0;
    let mut worst = (0u32, 0u32);
    let mut worst_cpu = 0u64;
    let mut x = trial.x0;
    states.push(x);
    for t in 0..T {
        bike.check_state(&x)
            .map_err(|e| format!("step {t}: state: {e}"))?;
        let mut gates = [[0.0; NH]; 4];
        policy
            .lstm
            .step_in_place(&policy.input.apply(&x), &mut lstm, &mut gates);
        history[t] = x;
        let mut st = StepTrace {
            t,
            rho_before: f32::NAN,
            rho_after: f32::NAN,
            steps: 0,
            forwards: 0,
            backwards: 0,
            grad_norm: 0.0,
            saturated: 0.0,
        };
        if m > 0 {
            let steps = T - t;
            for wi in w[..m].iter_mut() {
                for wk in wi[..steps].iter_mut() {
                    for i in 0..NU {
                        wk[i] = std[i] * rng.gaussian();
                    }
                }
            }
            let est = Estimate {
                rollout: Rollout {
                    policy,
                    dynamics: bike,
                },
                formula,
                signals,
                start: Start::Cached { x, state: &lstm },
                history: &history[..t + 1],
                w: &w[..m],
                steps,
                mode: a.mode(),
            };
            if trace {
                let cur = match a {
                    Adaptation::LineSearch(_) => &ls_state.head,
                    _ => &head.head,
                };
                gtmp.zero();
                est.value_and_grad(cur.view(), &mut buf, None, &mut gtmp)
                    .map_err(|e| format!("step {t}: {e}"))?;
                st.grad_norm = norm(&gtmp);
                let (lo, hi) = (policy.u_lo, policy.u_hi);
                let mut sat = 0;
                for h in &buf.tapes[0].head[..steps] {
                    for i in 0..NU {
                        let tol = 0.01 * (hi[i] - lo[i]);
                        sat += usize::from(h.u[i] <= lo[i] + tol || h.u[i] >= hi[i] - tol);
                    }
                }
                st.saturated = sat as f32 / (steps * NU) as f32;
            }
            let clock = ThreadTime::try_now().ok();
            match a {
                Adaptation::None => {}
                Adaptation::Runtime(cfg) => {
                    let r = adapt(cfg, &est, &mut head, &mut buf).map_err(|e| e.to_string())?;
                    st.rho_before = r.rho_before;
                    st.rho_after = r.rho_after;
                    st.steps = r.steps;
                    // The host's buffers hold every sample's tape: one estimate, then per
                    // step a backward pass per sample and the new estimate.
                    st.forwards = (m * (1 + r.steps as usize)) as u32;
                    st.backwards = (m * r.steps as usize) as u32;
                }
                Adaptation::LineSearch(l) => {
                    let r = line_search(l, &est, &mut ls_state, &mut buf, &mut gtmp)
                        .map_err(|e| e.to_string())?;
                    st.rho_before = r.rho_before;
                    st.rho_after = r.rho_after;
                    st.steps = r.steps;
                    st.forwards = r.forwards;
                    st.backwards = r.backwards;
                }
            }
            let ns = clock
                .and_then(|c| c.try_elapsed().ok())
                .map_or(0, |d| d.as_nanos() as u64);
            worst_cpu = worst_cpu.max(ns);
        }
        let cur = match a {
            Adaptation::LineSearch(_) => &ls_state.head,
            _ => &head.head,
        };
        let u = policy.control(cur.view(), &lstm.h).u;
        if u.iter().any(|v| !v.is_finite()) {
            return Err(format!("step {t}: non-finite control"));
        }
        adapted += usize::from(st.steps > 0);
        worst = (worst.0.max(st.forwards), worst.1.max(st.backwards));
        if trace {
            tr.push(st);
        }
        x = bike.step(&x, &bike.actuate(&u, &trial.w[t]));
        hash.f32s(&u);
        hash.f32s(&x);
        controls.push(u);
        states.push(x);
    }
    let mut tb: Box<TrajectoryBuffers<NX, N, HOST_NS, HOST_CAP>> =
        Box::new(TrajectoryBuffers::new());
    let rho = robustness(formula, signals, &states, &[], Mode::Exact, &mut tb)
        .map_err(|e| format!("robustness: {e}"))?;
    Ok(EpisodeRun {
        rho,
        states,
        controls,
        adapted_steps: adapted,
        hash: hash.finish(),
        trace: tr,
        worst,
        worst_cpu_ns: worst_cpu,
    })
}
