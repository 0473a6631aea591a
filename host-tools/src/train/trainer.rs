//! The training loop of Algorithm 1 for one model shape: `full_epochs` epochs, then `rounds`
//! times an adversarial search followed by `round_epochs` epochs; Adam with L2 weight decay on
//! the trainable tensors after every minibatch; a checkpoint after every epoch.

use super::batch::{self, Buffers, EnvData, EnvJobs, Job, T, Weights};
use super::checkpoint::{self, Meta, State};
use super::data::{TrainSet, derive, epoch_batches, stream};
use super::objective::Execution;
use super::report::{EpochRecord, Report, RoundRecord};
use super::setup::Setup;
use super::{TrainError, TrainOptions};
use crate::init::pytorch_default;
use crate::registry::Encoder;
use crate::stats::Quantiles;
use crate::task::{Env, NU, NX};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use std::time::Instant;
use tfstl::dynamics::Dynamics;
use tfstl::encoder::InitStateParams;
use tfstl::model::ModelParams;
use tfstl::nn::{DenseParams, LstmParams, ParamSet};
use tfstl::optim::Adam;
use tfstl::rng::Rng;

/// Weights of a model with encoder `E`.
pub type Params<E, const NH: usize, const NE: usize> =
    ModelParams<<E as Encoder<NE>>::Params, NH, NE>;

/// Zero weights on the heap.
pub fn zeros<E: Encoder<NE>, const NH: usize, const NE: usize>() -> Box<Params<E, NH, NE>> {
    Box::new(ModelParams {
        encoder: E::zeros(),
        init: InitStateParams::zeros(),
        lstm: LstmParams::zeros(),
        head: DenseParams::zeros(),
    })
}

/// A disturbance sequence of `T` steps with standard deviations `std`.
pub fn disturbance(rng: &mut Rng, std: [f32; NU]) -> Vec<[f32; NU]> {
    (0..T)
        .map(|_| [std[0] * rng.gaussian(), std[1] * rng.gaussian()])
        .collect()
}

type Samples = Vec<([f32; NX], Vec<[f32; NU]>)>;

/// The state of one training run.
pub struct Trainer<'s, E: Encoder<NE>, const NH: usize, const NE: usize> {
    s: &'s Setup,
    /// Weights and Adam moments.
    pub state: State<Params<E, NH, NE>>,
    grad: Box<Params<E, NH, NE>>,
    step: u32,
    /// Epochs completed.
    pub epoch: usize,
    set: TrainSet,
    cache: Vec<EnvData<E::Input>>,
    demo_cache: Vec<EnvData<E::Input>>,
    valid: Vec<(EnvData<E::Input>, Samples)>,
    /// The report so far.
    pub report: Report,
    bufs: Buffers<E, NH, NE>,
}

fn env_data<E: Encoder<NE>, const NE: usize>(
    s: &Setup,
    env: &[f32],
) -> Result<EnvData<E::Input>, TrainError> {
    let env = Env::new(env.to_vec());
    Ok(EnvData {
        input: E::input(&s.task, &env)?,
        signals: s.task.signals(&env)?,
    })
}

fn caches<E: Encoder<NE>, const NE: usize>(
    s: &Setup,
    envs: &[&[f32]],
) -> Result<Vec<EnvData<E::Input>>, TrainError> {
    envs.par_iter().map(|e| env_data::<E, NE>(s, e)).collect()
}

impl<'s, E: Encoder<NE>, const NH: usize, const NE: usize> Trainer<'s, E, NH, NE> {
    /// A fresh run (PyTorch-default weights, the initial training set), or the checkpoint's
    /// state when `resume` names one.
    pub fn new(s: &'s Setup, resume: Option<&std::path::Path>) -> Result<Self, TrainError> {
        let cfg = &s.cfg;
        let mut state = State {
            params: zeros::<E, NH, NE>(),
            m: zeros::<E, NH, NE>(),
            v: zeros::<E, NH, NE>(),
        };
        let (set, epoch, step, report) = match resume {
            Some(path) => {
                let meta = checkpoint::load(path, &mut state)?;
                if meta.config != cfg.to_toml() {
                    return Err(TrainError::Checkpoint(format!(
                        "{} was written for a different config",
                        path.display()
                    )));
                }
                (meta.train_set, meta.epoch, meta.step, meta.report)
            }
            None => {
                pytorch_default(
                    &mut *state.params,
                    &mut Rng::new(derive(cfg.seed, &[stream::INIT])),
                );
                let mut rng = Rng::new(derive(cfg.seed, &[stream::TRAIN_SET]));
                let set = TrainSet::sample(&s.task, cfg.data.envs, cfg.data.per_env, &mut rng);
                let report = Report {
                    name: s.name.clone(),
                    config: cfg.to_toml(),
                    seed: cfg.seed,
                    parameters: state.params.num_params(),
                    demos: s.demos.demos.len(),
                    ..Report::default()
                };
                (set, 0, 0, report)
            }
        };
        let envs: Vec<&[f32]> = set.groups.iter().map(|g| g.env.as_slice()).collect();
        let cache = caches::<E, NE>(s, &envs)?;
        let demo_envs: Vec<&[f32]> = s.demos.demos.iter().map(|d| d.env.params()).collect();
        let demo_cache = caches::<E, NE>(s, &demo_envs)?;
        let mut rng = Rng::new(derive(cfg.seed, &[stream::VALID]));
        let std = s.task.dynamics().disturbance_std();
        let mut valid_envs = Vec::new();
        let mut valid_samples = Vec::new();
        for _ in 0..cfg.data.valid_envs {
            valid_envs.push(s.task.sample_env(&mut rng).params().to_vec());
            valid_samples.push(
                (0..cfg.data.valid_per_env)
                    .map(|_| (s.task.sample_x0(&mut rng), disturbance(&mut rng, std)))
                    .collect::<Samples>(),
            );
        }
        let refs: Vec<&[f32]> = valid_envs.iter().map(|e| e.as_slice()).collect();
        let valid = caches::<E, NE>(s, &refs)?
            .into_iter()
            .zip(valid_samples)
            .collect();
        Ok(Trainer {
            s,
            state,
            grad: zeros::<E, NH, NE>(),
            step,
            epoch,
            set,
            cache,
            demo_cache,
            valid,
            report,
            bufs: Buffers::default(),
        })
    }

    /// `(round, epoch within the phase, epochs of the phase)` of epoch `e`.
    fn phase(&self, e: usize) -> (usize, usize, usize) {
        let sc = &self.s.cfg.schedule;
        if e < sc.full_epochs {
            (0, e, sc.full_epochs)
        } else {
            let k = e - sc.full_epochs;
            (
                k / sc.round_epochs + 1,
                k % sc.round_epochs,
                sc.round_epochs,
            )
        }
    }

    /// Exact robustness on the validation set under the current weights.
    fn validation(&self) -> Result<Quantiles, TrainError> {
        let envs: Vec<_> = self.valid.iter().map(|(d, s)| (d, s.clone())).collect();
        let rhos =
            batch::robustness_of::<E, NH, NE>(&self.state.params, &self.s.model_config, &envs)?;
        Ok(Quantiles::of(&rhos.concat()))
    }

    fn record_validation(&mut self, round: usize, when: &str) -> Result<(), TrainError> {
        let t = Instant::now();
        let validation = self.validation()?;
        self.report.timings.validation_s += t.elapsed().as_secs_f64();
        match self.report.rounds.last_mut() {
            Some(r) if r.round == round && r.when == "round" && when == "round" => {
                r.validation = validation;
                r.epoch = self.epoch;
            }
            _ => self.report.rounds.push(RoundRecord {
                round,
                when: when.into(),
                epoch: self.epoch,
                candidates: 0,
                found: 0,
                added: 0,
                added_envs: 0,
                search_s: 0.0,
                validation,
            }),
        }
        Ok(())
    }

    /// Adversarial round `round`: candidate environments × initial states (under a sampled
    /// disturbance) until `n_adv` violators (exact ρ ≤ 0) are found or `passes` passes are
    /// done; violators join the training set grouped by environment.
    fn search(&mut self, round: usize) -> Result<(), TrainError> {
        let t = Instant::now();
        let a = &self.s.cfg.adversarial;
        let std = self.s.task.dynamics().disturbance_std();
        let (mut candidates, mut found, mut added_envs) = (0, 0, 0);
        for pass in 0..a.passes {
            let mut envs = Vec::with_capacity(a.envs);
            let mut samples = Vec::with_capacity(a.envs);
            for c in 0..a.envs {
                let seed = derive(
                    self.s.cfg.seed,
                    &[stream::ADVERSARIAL, round as u64, pass as u64, c as u64],
                );
                let mut rng = Rng::new(seed);
                envs.push(self.s.task.sample_env(&mut rng).params().to_vec());
                samples.push(
                    (0..a.per_env)
                        .map(|_| (self.s.task.sample_x0(&mut rng), disturbance(&mut rng, std)))
                        .collect::<Samples>(),
                );
            }
            let refs: Vec<&[f32]> = envs.iter().map(|e| e.as_slice()).collect();
            let data = caches::<E, NE>(self.s, &refs)?;
            let list: Vec<_> = data.iter().zip(samples.iter().cloned()).collect();
            let rhos =
                batch::robustness_of::<E, NH, NE>(&self.state.params, &self.s.model_config, &list)?;
            candidates += a.envs * a.per_env;
            // Every violator of the pass, then (if there are more than still needed) a uniform
            // choice among them, so the additions follow the violation distribution rather
            // than the first candidate environments.
            let mut viol: Vec<(usize, usize)> = rhos
                .iter()
                .enumerate()
                .flat_map(|(c, r)| {
                    r.iter()
                        .enumerate()
                        .filter(|(_, rho)| **rho <= 0.0)
                        .map(move |(j, _)| (c, j))
                })
                .collect();
            let need = a.n_adv - found;
            if viol.len() > need {
                let seed = derive(
                    self.s.cfg.seed,
                    &[stream::ADVERSARIAL, round as u64, pass as u64, u64::MAX],
                );
                let order = super::data::permutation(viol.len(), &mut Rng::new(seed));
                let mut keep: Vec<(usize, usize)> =
                    order[..need].iter().map(|&k| viol[k]).collect();
                keep.sort_unstable();
                viol = keep;
            }
            let mut data: Vec<Option<EnvData<E::Input>>> = data.into_iter().map(Some).collect();
            for (c, (env, s)) in envs.into_iter().zip(samples).enumerate() {
                let x0s: Vec<[f32; NX]> = viol
                    .iter()
                    .filter(|(vc, _)| *vc == c)
                    .map(|&(_, j)| s[j].0)
                    .collect();
                if x0s.is_empty() {
                    continue;
                }
                found += x0s.len();
                added_envs += 1;
                self.set.groups.push(super::data::Group { env, x0s, round });
                if let Some(d) = data[c].take() {
                    self.cache.push(d);
                }
            }
            if found >= a.n_adv {
                break;
            }
        }
        let search_s = t.elapsed().as_secs_f64();
        self.report.timings.search_s += search_s;
        self.report.rounds.push(RoundRecord {
            round,
            when: "round".into(),
            epoch: self.epoch,
            candidates,
            found,
            added: found,
            added_envs,
            search_s,
            validation: Quantiles::default(),
        });
        Ok(())
    }

    /// One Adam step on the trainable tensors (skipped when the gradient is not finite).
    fn update(&mut self, lr: f32) -> bool {
        if !self.grad.all_finite() {
            return false;
        }
        let o = &self.s.cfg.optim;
        if o.clip_norm > 0.0 {
            let mut sq = 0.0f64;
            for i in 0..Params::<E, NH, NE>::TENSORS {
                if self.grad.trainable(i) {
                    sq += self
                        .grad
                        .tensor(i)
                        .iter()
                        .map(|&g| (g as f64) * (g as f64))
                        .sum::<f64>();
                }
            }
            let norm = sq.sqrt();
            if norm > o.clip_norm as f64 {
                self.grad.scale((o.clip_norm as f64 / norm) as f32);
            }
        }
        let adam = Adam {
            lr,
            weight_decay: o.weight_decay,
            ..Adam::default()
        };
        let enc = Adam {
            lr: lr * o.encoder_lr_scale,
            ..adam
        };
        self.step += 1;
        let st = &mut self.state;
        for i in 0..Params::<E, NH, NE>::TENSORS {
            if st.params.trainable(i) {
                let adam = if i < <E::Params as ParamSet>::TENSORS {
                    &enc
                } else {
                    &adam
                };
                adam.step(
                    self.step,
                    st.params.tensor_mut(i),
                    self.grad.tensor(i),
                    st.m.tensor_mut(i),
                    st.v.tensor_mut(i),
                );
            }
        }
        true
    }

    /// Trains epoch `self.epoch` and advances.
    pub fn epoch(&mut self) -> Result<&EpochRecord, TrainError> {
        let e = self.epoch;
        let start = Instant::now();
        let cfg = &self.s.cfg;
        let (round, i, n) = self.phase(e);
        let l = &cfg.loss;
        let (beta, gamma, p_own) = if round == 0 {
            (l.beta.value(i, n), l.gamma.value(i, n), l.p_own.value(i, n))
        } else {
            (
                l.beta_adv.value(i, n),
                l.gamma_adv.value(i, n),
                l.p_own_adv.value(i, n),
            )
        };
        let lr = match (&cfg.optim.lr_adv, round) {
            (Some(s), r) if r > 0 => s.value(i, n),
            _ => cfg.optim.lr,
        };
        let std = self.s.task.dynamics().disturbance_std();
        let n_demos = self.s.demos.demos.len();
        let mut rng = Rng::new(derive(cfg.seed, &[stream::EPOCH, e as u64]));
        let batches = epoch_batches(
            &self.set,
            cfg.data.batch,
            n_demos,
            cfg.data.demos_per_batch,
            &mut rng,
        );
        let mut stats = batch::BatchStats::default();
        let mut timing = batch::Timing::default();
        let mut update_s = 0.0;
        let mut skipped = 0;
        for (b, bt) in batches.iter().enumerate() {
            let mut rng = Rng::new(derive(cfg.seed, &[stream::BATCH, e as u64, b as u64]));
            let mut envs = Vec::with_capacity(bt.groups.len() + bt.demos.len());
            let mut n_stl = 0;
            for &g in &bt.groups {
                let mut jobs: Vec<Job> = self.set.groups[g]
                    .x0s
                    .iter()
                    .map(|x0| Job::Stl {
                        x0: *x0,
                        w: disturbance(&mut rng, std),
                        exec: Execution::ClosedLoop,
                    })
                    .collect();
                n_stl += jobs.len();
                if l.open_loop > 0.0 {
                    // The same initial states and disturbances, executed as blind plans.
                    let blind: Vec<Job> = jobs
                        .iter()
                        .filter_map(|j| match j {
                            Job::Stl { x0, w, .. } => Some(Job::Stl {
                                x0: *x0,
                                w: w.clone(),
                                exec: Execution::Blind,
                            }),
                            _ => None,
                        })
                        .collect();
                    jobs.extend(blind);
                }
                envs.push(EnvJobs {
                    env: &self.cache[g],
                    jobs,
                });
            }
            for &d in &bt.demos {
                let forced = (0..T).map(|_| rng.uniform() >= p_own).collect();
                envs.push(EnvJobs {
                    env: &self.demo_cache[d],
                    jobs: vec![Job::Imitation { demo: d, forced }],
                });
            }
            let nd = bt.demos.len();
            let w = Weights {
                stl: 1.0 / n_stl.max(1) as f32,
                open_loop: l.open_loop / n_stl.max(1) as f32,
                imitation: if nd > 0 { gamma / nd as f32 } else { 0.0 },
                beta,
                gamma_imit: l.gamma_imit,
            };
            let (s, t) = batch::gradient::<E, NH, NE>(
                &self.state.params,
                &self.s.model_config,
                &envs,
                &self.s.demos.demos,
                &w,
                &mut self.bufs,
                &mut self.grad,
            )?;
            drop(envs);
            stats.add(&s);
            timing.add(&t);
            let tu = Instant::now();
            if !self.update(lr) {
                skipped += 1;
            }
            update_s += tu.elapsed().as_secs_f64();
        }
        let nb = batches.len().max(1) as f64;
        let ns = stats.n_stl.max(1) as f64;
        let seconds = start.elapsed().as_secs_f64();
        self.report.timings.epochs_s += seconds;
        self.report.epochs.push(EpochRecord {
            epoch: e,
            round,
            beta,
            gamma,
            p_own,
            lr,
            samples: self.set.len(),
            batches: batches.len(),
            skipped,
            loss: stats.loss / nb,
            stl_loss: stats.stl_loss / ns,
            imitation: stats.imitation / stats.n_imitation.max(1) as f64,
            rho_smooth: stats.rho_smooth / ns,
            rho: stats.rho / ns,
            satisfied: stats.satisfied as f64 / ns,
            open_loop_satisfied: (stats.n_open_loop > 0)
                .then(|| stats.open_loop_satisfied as f64 / stats.n_open_loop as f64),
            seconds,
            encoder_forward_s: timing.encoder_forward.as_secs_f64(),
            encoder_backward_s: timing.encoder_backward.as_secs_f64(),
            objectives_s: timing.objectives.as_secs_f64(),
            update_s: update_s + timing.reduce.as_secs_f64(),
        });
        self.epoch += 1;
        Ok(self.report.epochs.last().expect("just pushed"))
    }

    /// Runs the schedule from `self.epoch`, checkpointing to `ckpt` after every epoch; stops
    /// early after `opts.stop_after` epochs. Returns whether the schedule is complete.
    pub fn run(&mut self, opts: &TrainOptions, ckpt: &std::path::Path) -> Result<bool, TrainError> {
        let total = self.s.cfg.total_epochs();
        let pb = if opts.progress {
            ProgressBar::new(total as u64)
        } else {
            ProgressBar::hidden()
        };
        pb.set_style(
            ProgressStyle::with_template(
                "{prefix} [{bar:30}] {pos}/{len} epochs {msg} ({elapsed_precise}, eta {eta})",
            )
            .map_err(|e| TrainError::Eval(e.to_string()))?
            .progress_chars("=> "),
        );
        pb.set_prefix(self.s.name.clone());
        pb.set_position(self.epoch as u64);
        let session = Instant::now();
        let base_s = self.report.timings.train_s;
        let full = self.s.cfg.schedule.full_epochs;
        if self.epoch == 0 {
            self.record_validation(0, "initial")?;
        }
        while self.epoch < total {
            let (round, i, _) = self.phase(self.epoch);
            if round > 0 && i == 0 {
                pb.set_message(format!("round {round}: adversarial search"));
                self.search(round)?;
            }
            let r = self.epoch()?;
            pb.set_message(format!(
                "loss {:.4} rho {:+.3} sat {:.0}% N={}",
                r.loss,
                r.rho,
                100.0 * r.satisfied,
                r.samples
            ));
            pb.inc(1);
            let (round_now, i_now, n_now) = self.phase(self.epoch - 1);
            if i_now + 1 == n_now {
                let when = if round_now == 0 && self.epoch == full {
                    "full"
                } else {
                    "round"
                };
                self.record_validation(round_now, when)?;
            }
            self.report.timings.train_s = base_s + session.elapsed().as_secs_f64();
            let meta = Meta {
                config: self.s.cfg.to_toml(),
                epoch: self.epoch,
                step: self.step,
                train_set: self.set.clone(),
                report: self.report.clone(),
            };
            checkpoint::save(ckpt, &meta, &self.state)?;
            if opts.stop_after.is_some_and(|s| self.epoch >= s) && self.epoch < total {
                pb.abandon_with_message("stopped (resume with --resume)");
                return Ok(false);
            }
        }
        self.report.timings.train_s = base_s + session.elapsed().as_secs_f64();
        pb.finish_with_message("done");
        Ok(true)
    }
}
