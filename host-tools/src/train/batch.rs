//! One minibatch's loss and its exact gradient with respect to every trainable tensor, on all
//! cores, with results that do not depend on the number of threads.
//!
//! The batch is a list of environments, each with its jobs (STL samples, demonstrations):
//!
//! 1. the encoder runs once per environment (in parallel over environments);
//! 2. each environment's jobs are cut into fixed chunks of [`CHUNK`] jobs; chunks run in
//!    parallel, each accumulating (in job order) into its own gradient buffer and code adjoint;
//! 3. per environment, the chunks' code adjoints are summed in chunk order and the encoder's
//!    backward runs (in parallel over environments) into per-environment buffers;
//! 4. the buffers are summed in a fixed order (environments, then chunks).
//!
//! Every floating-point sum therefore has an order fixed by the batch alone, so a seed gives
//! the same bits on one thread or sixteen.

use super::TrainError;
use super::objective::{Core, CoreGrads, Execution, ObjectiveError, Scratch, StlSample};
use crate::caps::{TASK_CAP, TASK_NS, TASK_NT};
use crate::demos::Demo;
use crate::registry::Encoder;
use rayon::prelude::*;
use std::time::{Duration, Instant};
use tfstl::model::{ModelConfig, ModelParams, NU, NX};
use tfstl::nn::{LstmState, ParamSet};
use tfstl::robustness::{TrajectoryBuffers, robustness};
use tfstl::rollout::{GateTape, Rollout, Start, Tape};
use tfstl::stl::{Mode, SignalSet};

/// Control steps of the rollouts ([`crate::caps::TRAIN_HORIZON`]).
pub const T: usize = crate::caps::TRAIN_HORIZON;
/// States per rollout.
pub const N: usize = T + 1;
/// Jobs per parallel work item.
pub const CHUNK: usize = 4;

/// Per-thread objective buffers.
pub type TaskScratch<const NH: usize> = Scratch<NH, T, N, TASK_NS, TASK_CAP>;

/// What training keeps per environment: the encoder input and the spec's signals.
pub struct EnvData<I> {
    /// Encoder input (parameter vector or image).
    pub input: I,
    /// Signals of the spec in this environment.
    pub signals: SignalSet<TASK_NS>,
}

/// One unit of loss.
#[derive(Clone, Debug)]
pub enum Job {
    /// `LeakyReLU(−ρ_β)` of a rollout from `x0` under disturbance `w`, closed loop or the
    /// undisturbed rollout's plan executed blind.
    Stl {
        /// Initial state.
        x0: [f32; NX],
        /// Disturbance, one per step.
        w: Vec<[f32; NU]>,
        /// Closed loop or blind.
        exec: Execution,
    },
    /// Imitation of demonstration `demo` with teacher forcing where `forced[k]`.
    Imitation {
        /// Index into the demonstrations.
        demo: usize,
        /// Teacher forcing per step.
        forced: Vec<bool>,
    },
}

/// An environment of the batch and its jobs.
pub struct EnvJobs<'a, I> {
    /// The environment.
    pub env: &'a EnvData<I>,
    /// Its jobs.
    pub jobs: Vec<Job>,
}

/// Loss weights of one batch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Weights {
    /// Weight of each STL job (1 / number of STL jobs).
    pub stl: f32,
    /// Weight of each open-loop job.
    pub open_loop: f32,
    /// Weight of each imitation job (γ / number of imitation jobs).
    pub imitation: f32,
    /// Smooth-robustness temperature.
    pub beta: f32,
    /// Control term of the imitation loss.
    pub gamma_imit: f32,
}

/// Sums over one batch, in job order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BatchStats {
    /// Weighted loss.
    pub loss: f64,
    /// STL jobs.
    pub n_stl: usize,
    /// Sum of `LeakyReLU(−ρ_β)`.
    pub stl_loss: f64,
    /// Sum of `ρ_β`.
    pub rho_smooth: f64,
    /// Sum of exact ρ.
    pub rho: f64,
    /// STL jobs with exact ρ > 0.
    pub satisfied: usize,
    /// Open-loop jobs.
    pub n_open_loop: usize,
    /// Sum of their `LeakyReLU(−ρ_β)`.
    pub open_loop_loss: f64,
    /// Open-loop jobs with exact ρ > 0.
    pub open_loop_satisfied: usize,
    /// Imitation jobs.
    pub n_imitation: usize,
    /// Sum of imitation losses.
    pub imitation: f64,
}

impl BatchStats {
    /// Adds `o`.
    pub fn add(&mut self, o: &BatchStats) {
        self.loss += o.loss;
        self.n_stl += o.n_stl;
        self.stl_loss += o.stl_loss;
        self.rho_smooth += o.rho_smooth;
        self.rho += o.rho;
        self.satisfied += o.satisfied;
        self.n_open_loop += o.n_open_loop;
        self.open_loop_loss += o.open_loop_loss;
        self.open_loop_satisfied += o.open_loop_satisfied;
        self.n_imitation += o.n_imitation;
        self.imitation += o.imitation;
    }
}

/// Wall time per stage.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Timing {
    /// Encoder forward passes.
    pub encoder_forward: Duration,
    /// Objectives (rollouts, robustness, imitation, their backward passes).
    pub objectives: Duration,
    /// Encoder backward passes.
    pub encoder_backward: Duration,
    /// Gradient reduction.
    pub reduce: Duration,
}

impl Timing {
    /// Adds `o`.
    pub fn add(&mut self, o: &Timing) {
        self.encoder_forward += o.encoder_forward;
        self.objectives += o.objectives;
        self.encoder_backward += o.encoder_backward;
        self.reduce += o.reduce;
    }
}

/// Buffers reused from batch to batch.
pub struct Buffers<E: Encoder<NE>, const NH: usize, const NE: usize> {
    tapes: Vec<E::Tape>,
    enc_grads: Vec<E::Params>,
    item_grads: Vec<Box<CoreGrads<NH, NE>>>,
}

impl<E: Encoder<NE>, const NH: usize, const NE: usize> Default for Buffers<E, NH, NE> {
    fn default() -> Self {
        Buffers {
            tapes: Vec::new(),
            enc_grads: Vec::new(),
            item_grads: Vec::new(),
        }
    }
}

enum JobOut {
    Stl(StlSample, Execution),
    Imitation(f32),
}

struct ItemOut<const NE: usize> {
    dcode: [f32; NE],
    jobs: Vec<JobOut>,
}

/// Encoder codes of `envs` (in parallel), keeping each forward's tape in `tapes`.
fn codes<E: Encoder<NE>, const NE: usize>(
    enc: &E::Params,
    inputs: &[&E::Input],
    tapes: &mut Vec<E::Tape>,
) -> Vec<[f32; NE]> {
    while tapes.len() < inputs.len() {
        tapes.push(E::tape());
    }
    tapes[..inputs.len()]
        .par_iter_mut()
        .zip(inputs.par_iter())
        .map(|(tape, input)| E::forward(enc, input, tape))
        .collect()
}

/// The batch loss of `envs` and its gradient, written into `grad` (overwritten).
pub fn gradient<E: Encoder<NE>, const NH: usize, const NE: usize>(
    params: &ModelParams<E::Params, NH, NE>,
    config: &ModelConfig<TASK_CAP, TASK_NS, TASK_NT>,
    envs: &[EnvJobs<'_, E::Input>],
    demos: &[Demo],
    w: &Weights,
    bufs: &mut Buffers<E, NH, NE>,
    grad: &mut ModelParams<E::Params, NH, NE>,
) -> Result<(BatchStats, Timing), TrainError> {
    let mut timing = Timing::default();
    let model = E::model(params, config.clone());
    let core = Core::<NH, NE, TASK_CAP> {
        init: model.init,
        policy: &model.policy,
        dynamics: &model.config.dynamics,
        formula: &model.config.formula,
        controls: model.config.controls,
    };

    let t0 = Instant::now();
    let inputs: Vec<&E::Input> = envs.iter().map(|e| &e.env.input).collect();
    let codes = codes::<E, NE>(&params.encoder, &inputs, &mut bufs.tapes);
    timing.encoder_forward = t0.elapsed();

    let t1 = Instant::now();
    let items: Vec<(usize, usize, usize)> = envs
        .iter()
        .enumerate()
        .flat_map(|(e, ej)| {
            (0..ej.jobs.len())
                .step_by(CHUNK)
                .map(move |lo| (e, lo, (lo + CHUNK).min(ej.jobs.len())))
        })
        .collect();
    while bufs.item_grads.len() < items.len() {
        bufs.item_grads.push(CoreGrads::boxed());
    }
    let outs: Vec<Result<ItemOut<NE>, ObjectiveError>> = bufs.item_grads[..items.len()]
        .par_iter_mut()
        .zip(items.par_iter())
        .map_init(TaskScratch::<NH>::boxed, |s, (g, &(e, lo, hi))| {
            g.init.zero();
            g.lstm.zero();
            g.head.zero();
            let mut dcode = [0.0; NE];
            let mut jobs = Vec::with_capacity(hi - lo);
            for job in &envs[e].jobs[lo..hi] {
                jobs.push(match job {
                    &Job::Stl {
                        ref x0,
                        w: ref dist,
                        exec,
                    } => {
                        let weight = match exec {
                            Execution::ClosedLoop => w.stl,
                            Execution::Blind => w.open_loop,
                        };
                        let o = core.stl(
                            &envs[e].env.signals,
                            &codes[e],
                            x0,
                            dist,
                            exec,
                            w.beta,
                            weight,
                            s,
                            g,
                            &mut dcode,
                        )?;
                        JobOut::Stl(o, exec)
                    }
                    Job::Imitation { demo, forced } => {
                        let d = &demos[*demo];
                        JobOut::Imitation(core.imitation(
                            &codes[e],
                            &d.states,
                            &d.controls,
                            forced,
                            w.gamma_imit,
                            w.imitation,
                            s,
                            g,
                            &mut dcode,
                        )?)
                    }
                });
            }
            Ok(ItemOut { dcode, jobs })
        })
        .collect();
    let mut stats = BatchStats::default();
    let mut dcodes = vec![[0.0f32; NE]; envs.len()];
    for (&(e, _, _), out) in items.iter().zip(outs) {
        let out = out?;
        for (d, v) in dcodes[e].iter_mut().zip(out.dcode) {
            *d += v;
        }
        for j in out.jobs {
            match j {
                JobOut::Stl(o, Execution::ClosedLoop) => {
                    stats.n_stl += 1;
                    stats.loss += (w.stl * o.loss) as f64;
                    stats.stl_loss += o.loss as f64;
                    stats.rho_smooth += o.rho_smooth as f64;
                    stats.rho += o.rho as f64;
                    stats.satisfied += usize::from(o.rho > 0.0);
                }
                JobOut::Stl(o, Execution::Blind) => {
                    stats.n_open_loop += 1;
                    stats.loss += (w.open_loop * o.loss) as f64;
                    stats.open_loop_loss += o.loss as f64;
                    stats.open_loop_satisfied += usize::from(o.rho > 0.0);
                }
                JobOut::Imitation(l) => {
                    stats.n_imitation += 1;
                    stats.loss += (w.imitation * l) as f64;
                    stats.imitation += l as f64;
                }
            }
        }
    }
    timing.objectives = t1.elapsed();

    let t2 = Instant::now();
    while bufs.enc_grads.len() < envs.len() {
        bufs.enc_grads.push(E::zeros());
    }
    let enc = &params.encoder;
    bufs.enc_grads[..envs.len()]
        .par_iter_mut()
        .zip(bufs.tapes[..envs.len()].par_iter_mut())
        .zip(inputs.par_iter().zip(dcodes.par_iter()))
        .for_each(|((g, tape), (input, dcode))| {
            g.zero();
            E::backward(enc, input, tape, dcode, g);
        });
    timing.encoder_backward = t2.elapsed();

    let t3 = Instant::now();
    grad.zero();
    for g in &bufs.enc_grads[..envs.len()] {
        grad.encoder.add_scaled(1.0, g);
    }
    for g in &bufs.item_grads[..items.len()] {
        grad.init.add_scaled(1.0, &g.init);
        grad.lstm.add_scaled(1.0, &g.lstm);
        grad.head.add_scaled(1.0, &g.head);
    }
    timing.reduce = t3.elapsed();
    Ok((stats, timing))
}

/// Exact robustness of closed-loop rollouts (no gradients): for each environment, its
/// `(x0, disturbance)` samples; results in the same order. Parallel over environments.
pub fn robustness_of<E: Encoder<NE>, const NH: usize, const NE: usize>(
    params: &ModelParams<E::Params, NH, NE>,
    config: &ModelConfig<TASK_CAP, TASK_NS, TASK_NT>,
    envs: &[(&EnvData<E::Input>, Vec<([f32; NX], Vec<[f32; NU]>)>)],
) -> Result<Vec<Vec<f32>>, TrainError> {
    let model = E::model(params, config.clone());
    envs.par_iter()
        .map(|(env, samples)| {
            let mut tape = E::tape();
            let code = E::forward(&params.encoder, &env.input, &mut tape);
            let mut roll = Box::new(Tape::<NX, NU, NH, T, N>::new());
            let mut traj = Box::new(TrajectoryBuffers::<NX, N, TASK_NS, TASK_CAP>::new());
            let mut init_tape = tfstl::encoder::InitStateTape::zeros();
            let r = Rollout {
                policy: &model.policy,
                dynamics: &model.config.dynamics,
            };
            samples
                .iter()
                .map(|(x0, w)| {
                    let mut init = LstmState::zeros();
                    let xs = model.policy.input.apply(x0);
                    model.init.forward(&code, &xs, &mut init_tape, &mut init);
                    r.forward(
                        model.policy.head,
                        Start::Initial {
                            x: *x0,
                            init: &init,
                        },
                        w,
                        None,
                        &mut roll,
                        None::<&mut GateTape<NH, 0>>,
                    )
                    .map_err(ObjectiveError::from)?;
                    let rho = robustness(
                        &model.config.formula,
                        &env.signals,
                        &[*x0],
                        &roll.states()[1..],
                        Mode::Exact,
                        &mut traj,
                    )
                    .map_err(ObjectiveError::from)?;
                    Ok(rho)
                })
                .collect::<Result<Vec<f32>, TrainError>>()
        })
        .collect()
}
