//! Closed-loop evaluation of a model: random environments and initial states from the task's
//! sampling, the plant under the task's disturbance, controls from `Model::controller` /
//! `Controller::step` (TF, TF*-n, open loop), success = exact ρ > 0 of the executed trajectory.
//!
//! Episode `i` of seed `s` draws its environment, initial state and plant disturbance from the
//! stream `derive(s, [EVAL, i])`, so every strategy meets the same episodes (paired) and any
//! tool can replay them. The controller's own sampling (TF*) is seeded with
//! `derive(s, [EVAL, i, 1])`.

use super::TaskModel;
use super::TrainError;
use super::batch::{N, T};
use super::data::{derive, stream};
use crate::caps::{HOST_TAPES, MAX_SAMPLES, TASK_CAP, TASK_NS, TASK_NT};
use crate::registry::Encoder;
use crate::stats::Quantiles;
use crate::task::{Env, NU, NX, Task};
use rayon::prelude::*;
use serde::Serialize;
use tfstl::controller::Strategy;
use tfstl::dynamics::Dynamics;
use tfstl::encoder::InitStateTape;
use tfstl::model::{LockStepState, ModelConfig, ModelParams};
use tfstl::nn::LstmState;
use tfstl::rng::Rng;

/// The controller state the evaluator uses.
pub type EvalState<const NH: usize> =
    LockStepState<NH, T, N, MAX_SAMPLES, TASK_NS, TASK_CAP, HOST_TAPES>;

/// One closed-loop episode.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Episode {
    /// Environment parameters.
    pub env: Vec<f32>,
    /// Executed states `x_0 ..= x_T`.
    pub states: Vec<[f32; NX]>,
    /// Commanded controls.
    pub controls: Vec<[f32; NU]>,
    /// Exact robustness of `states`.
    pub rho: f32,
    /// Adaptation steps taken over the episode (TF*).
    pub adapt_steps: u32,
}

/// Environment, initial state and plant-noise stream of episode `i` under seed `seed`.
pub fn episode_setup(task: &Task, seed: u64, i: usize) -> (Env, [f32; NX], Rng) {
    let mut rng = Rng::new(derive(seed, &[stream::EVAL, i as u64]));
    let env = task.sample_env(&mut rng);
    let x0 = task.sample_x0(&mut rng);
    (env, x0, rng)
}

/// Runs one episode of `model` (encoder weights `enc`) with `strategy`.
pub fn run_episode<E: Encoder<NE>, const NH: usize, const NE: usize>(
    task: &Task,
    enc: &E::Params,
    model: &TaskModel<'_, E, NH, NE>,
    strategy: Strategy,
    seed: u64,
    i: usize,
) -> Result<Episode, TrainError> {
    let (env, x0, mut plant) = episode_setup(task, seed, i);
    let input = E::input(task, &env)?;
    let mut tape = E::tape();
    let code = E::forward(enc, &input, &mut tape);
    let mut init = LstmState::zeros();
    let mut init_tape = InitStateTape::zeros();
    model.init.forward(
        &code,
        &model.policy.input.apply(&x0),
        &mut init_tape,
        &mut init,
    );
    let signals = task.signals(&env)?;
    let ctl = model.controller(strategy);
    let mut st = Box::new(EvalState::<NH>::new());
    ctl.reset(
        &mut st,
        &init,
        &signals,
        derive(seed, &[stream::EVAL, i as u64, 1]),
    );
    let bike = model.config.dynamics;
    let std = bike.disturbance_std();
    let mut x = x0;
    let mut states = vec![x0];
    let mut controls = Vec::with_capacity(T);
    let mut adapt_steps = 0u32;
    for t in 0..task.horizon() {
        let (u, rep) = ctl
            .step(&mut st, &x)
            .map_err(|e| TrainError::Eval(format!("episode {i}, step {t}: {e}")))?;
        adapt_steps += rep.adapt.map_or(0, |a| a.steps as u32);
        let w = [std[0] * plant.gaussian(), std[1] * plant.gaussian()];
        x = bike.step(&x, &bike.actuate(&u, &w));
        states.push(x);
        controls.push(u);
    }
    let rho = task.robustness(&env, &states)?;
    Ok(Episode {
        env: env.params().to_vec(),
        states,
        controls,
        rho,
        adapt_steps,
    })
}

/// Results of one strategy over the episodes.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Evaluation {
    /// Strategy name (`tf`, `tf*3`, …).
    pub strategy: String,
    /// Episodes run.
    pub episodes: usize,
    /// Episodes with ρ > 0.
    pub successes: usize,
    /// `successes / episodes`.
    pub success_rate: f64,
    /// Quantiles of ρ.
    pub rho: Quantiles,
    /// Mean adaptation steps per episode.
    pub mean_adapt_steps: f64,
    /// Every episode's ρ, in episode order.
    pub rhos: Vec<f32>,
}

/// Runs `episodes` episodes (in parallel) of the model with weights `params` and
/// configuration `config`; returns the summary and the episodes.
pub fn evaluate<E: Encoder<NE>, const NH: usize, const NE: usize>(
    task: &Task,
    params: &ModelParams<E::Params, NH, NE>,
    config: &ModelConfig<TASK_CAP, TASK_NS, TASK_NT>,
    strategy: Strategy,
    episodes: usize,
    seed: u64,
) -> Result<(Evaluation, Vec<Episode>), TrainError> {
    let model = E::model(params, config.clone());
    let eps: Vec<Episode> = (0..episodes)
        .into_par_iter()
        .map(|i| run_episode::<E, NH, NE>(task, &params.encoder, &model, strategy, seed, i))
        .collect::<Result<_, _>>()?;
    let rhos: Vec<f32> = eps.iter().map(|e| e.rho).collect();
    let successes = rhos.iter().filter(|&&r| r > 0.0).count();
    let adapt: u64 = eps.iter().map(|e| e.adapt_steps as u64).sum();
    Ok((
        Evaluation {
            strategy: super::config::strategy_name(strategy),
            episodes,
            successes,
            success_rate: successes as f64 / episodes.max(1) as f64,
            rho: Quantiles::of(&rhos),
            mean_adapt_steps: adapt as f64 / episodes.max(1) as f64,
            rhos,
        },
        eps,
    ))
}
