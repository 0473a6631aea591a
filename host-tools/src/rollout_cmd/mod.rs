//! `tfstl rollout`: one closed-loop episode of a blob's controller on the blob's bicycle, as
//! CSV (`t,x,y,psi,V,a,delta`, the last row without controls) and a final `rho,<value>`
//! line — the exact robustness of the whole trajectory under the blob's spec in the given
//! environment.
//!
//! The loop is the firmware's: [`tfstl::model::Model::controller`], [`tfstl::model::Model::reset`],
//! then per step [`tfstl::controller::Controller::step`] and the plant
//! `x' = step(x, actuate(u, w))` with `w` the disturbance of that step.

mod inputs;
mod run;

pub use inputs::{
    EncoderInput, EnvArg, EnvInfo, encoder_input, env_info, env_values, parse_env_arg,
};
pub use run::MAX_SAMPLES;

use crate::tfw::{TfwFile, WeightsError};
use std::io::Write;
use std::path::PathBuf;
use tfstl::controller::Strategy;

/// The disturbance on the controls.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Disturbance {
    /// None.
    Zero,
    /// `w_t = σ ⊙ N(0, I)` from `tfstl::rng::Rng::new(seed)`, σ the bicycle's disturbance std;
    /// per step the `a` sample, then the `δ` sample.
    Seed(u64),
    /// Recorded: a CSV file with columns `a` and `delta`, one row per step.
    File(PathBuf),
}

/// `zero`, `seed=N` or `file=PATH`.
pub fn parse_disturbance(s: &str) -> Result<Disturbance, String> {
    if s == "zero" {
        return Ok(Disturbance::Zero);
    }
    if let Some(n) = s.strip_prefix("seed=") {
        return n
            .parse()
            .map(Disturbance::Seed)
            .map_err(|_| format!("`{n}` is not a seed (a non-negative integer)"));
    }
    if let Some(p) = s.strip_prefix("file=").filter(|p| !p.is_empty()) {
        return Ok(Disturbance::File(PathBuf::from(p)));
    }
    Err(format!("expected zero, seed=N or file=PATH, found `{s}`"))
}

/// `open-loop`, `tf` or `tfstarN` (e.g. `tfstar1`, `tfstar3`).
pub fn parse_strategy(s: &str) -> Result<Strategy, String> {
    match s {
        "open-loop" => Ok(Strategy::OpenLoop),
        "tf" => Ok(Strategy::Tf),
        _ => s
            .strip_prefix("tfstar")
            .and_then(|n| n.parse::<u8>().ok())
            .filter(|&n| n > 0)
            .map(Strategy::TfStar)
            .ok_or_else(|| format!("expected open-loop, tf or tfstarN (N ≥ 1), found `{s}`")),
    }
}

/// `X,Y,PSI,V`.
pub fn parse_x0(s: &str) -> Result<[f32; 4], String> {
    let v: Vec<&str> = s.split(',').map(str::trim).collect();
    let nums: Result<Vec<f32>, _> = v.iter().map(|x| x.parse::<f32>()).collect();
    match nums {
        Ok(n) if n.len() == 4 && n.iter().all(|x| x.is_finite()) => Ok([n[0], n[1], n[2], n[3]]),
        _ => Err(format!(
            "expected four finite numbers X,Y,PSI,V, found `{s}`"
        )),
    }
}

/// Options of `tfstl rollout`.
#[derive(Clone, Debug)]
pub struct RolloutOptions {
    /// The blob.
    pub weights: PathBuf,
    /// Initial state.
    pub x0: [f32; 4],
    /// `--env` values.
    pub env: Vec<EnvArg>,
    /// `--image`: the CNN's input instead of a rendered one.
    pub image: Option<PathBuf>,
    /// `--task`: where environment names and images come from when the blob's task is not
    /// built in.
    pub task: Option<String>,
    /// Strategy.
    pub strategy: Strategy,
    /// Disturbance.
    pub disturbance: Disturbance,
    /// Steps (default: the blob's horizon).
    pub steps: Option<usize>,
    /// Seed of the controller's own disturbance samples (TF*).
    pub seed: u64,
}

/// A closed-loop episode.
#[derive(Clone, Debug, PartialEq)]
pub struct Episode {
    /// `x_0 ..= x_K`.
    pub states: Vec<[f32; 4]>,
    /// `u_0 .. u_{K-1}` as the controller commanded them (before the disturbance).
    pub controls: Vec<[f32; 2]>,
    /// Exact robustness ρ(0) of the states.
    pub rho: f32,
}

/// Runs the episode.
pub fn rollout(o: &RolloutOptions) -> Result<Episode, WeightsError> {
    let f = TfwFile::read(&o.weights)?;
    let info = inputs::env_info(&f, o.task.as_deref())?;
    let env = inputs::env_values(&info, &o.env)?;
    let horizon = f.config.horizon as usize;
    let steps = o.steps.unwrap_or(horizon);
    if steps == 0 || steps > horizon {
        return Err(WeightsError(format!(
            "--steps {steps}: must be between 1 and the blob's horizon {horizon}"
        )));
    }
    let w = inputs::disturbances(&o.disturbance, &f.config.dynamics, steps)?;
    let input = inputs::encoder_input(&f, &info, &env, o.image.as_deref())?;
    run::run(
        &f,
        &run::Episode {
            x0: o.x0,
            env: &env,
            input: &input,
            w: &w,
            strategy: o.strategy,
            seed: o.seed,
        },
    )
}

/// Writes the episode as CSV plus the `rho` line.
pub fn write_csv(e: &Episode, out: &mut dyn Write) -> std::io::Result<()> {
    writeln!(out, "t,x,y,psi,V,a,delta")?;
    for (t, x) in e.states.iter().enumerate() {
        write!(out, "{t},{},{},{},{}", x[0], x[1], x[2], x[3])?;
        match e.controls.get(t) {
            Some(u) => writeln!(out, ",{},{}", u[0], u[1])?,
            None => writeln!(out, ",,")?,
        }
    }
    writeln!(out, "rho,{}", e.rho)
}
