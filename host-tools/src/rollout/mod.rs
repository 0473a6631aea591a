//! `tfstl rollout`: one closed-loop episode of a blob's controller on the blob's bicycle, as
//! CSV (`t,x,y,psi,V,a,delta`, the last row without controls) and a final `rho,<value>`
//! line — the exact robustness of the whole trajectory under the blob's spec in the given
//! environment.
//!
//! The episode is either given (`--x0`, `--env`, `--disturbance`, `--seed`) or trial `N` of
//! `tfstl simulate --seed S` (`--trial N --trial-seed S`: its environment, initial state,
//! disturbance and controller seed), for any strategy `simulate` runs, the baseline included.
//! Both run through [`crate::closed_loop`], the loop `simulate` runs, so a replayed trial is
//! the trajectory `simulate` recorded, bit for bit.

mod inputs;

pub use inputs::{EnvArg, EnvInfo, encoder_input, env_info, env_values, parse_env_arg};

use crate::closed_loop::{NoProbe, Start, StrategyKind, check_samples, on_worker_stack};
use crate::registry::{
    EncoderInput, HorizonVisitor, HostModel, HostView, ModelVisitor, with_horizon, with_model,
};
use crate::simulate::{TrialSpec, check_task, sample_trial};
use crate::tfw::{TfwFile, WeightsError};
use std::io::Write;
use std::path::PathBuf;
use tfstl::model::{NU, NX};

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

/// Which episode to run.
#[derive(Clone, Debug, PartialEq)]
pub enum EpisodeSource {
    /// Given: initial state, disturbance and the controller's seed (the environment is
    /// [`RolloutOptions::env`]).
    Given {
        /// Initial state.
        x0: [f32; NX],
        /// Disturbance.
        disturbance: Disturbance,
        /// Seed of the controller's own disturbance samples (TF*).
        seed: u64,
    },
    /// Trial `index` of `tfstl simulate --seed seed`; [`RolloutOptions::env`], when given,
    /// fixes the environment as `simulate --x-cov` does.
    Trial {
        /// Trial index.
        index: usize,
        /// The simulation's seed.
        seed: u64,
    },
}

/// Options of `tfstl rollout`.
#[derive(Clone, Debug)]
pub struct RolloutOptions {
    /// The blob.
    pub weights: PathBuf,
    /// The episode.
    pub episode: EpisodeSource,
    /// `--env` values.
    pub env: Vec<EnvArg>,
    /// `--image`: the CNN's input instead of a rendered one.
    pub image: Option<PathBuf>,
    /// `--task`: where environment names, images and trials come from when the blob's task is
    /// not built in.
    pub task: Option<String>,
    /// Strategy.
    pub strategy: StrategyKind,
    /// Steps (default: the blob's horizon).
    pub steps: Option<usize>,
}

/// A closed-loop episode.
#[derive(Clone, Debug, PartialEq)]
pub struct Episode {
    /// `x_0 ..= x_K`.
    pub states: Vec<[f32; NX]>,
    /// `u_0 .. u_{K-1}` as the controller commanded them (before the disturbance).
    pub controls: Vec<[f32; NU]>,
    /// Exact robustness ρ(0) of the states.
    pub rho: f32,
    /// FNV-1a of the bits of `x_0, u_0, …, x_K` (what `simulate --json` reports as `hash`).
    pub hash: u64,
}

/// What the typed run needs.
struct Plan {
    x0: [f32; NX],
    env: Vec<f32>,
    input: EncoderInput,
    w: Vec<[f32; NU]>,
    seed: u64,
    strategy: StrategyKind,
}

/// Runs the episode.
pub fn rollout(o: &RolloutOptions) -> Result<Episode, WeightsError> {
    let f = TfwFile::read(&o.weights)?;
    check_samples(f.config.adapt.samples).map_err(WeightsError)?;
    let info = inputs::env_info(&f, o.task.as_deref())?;
    let horizon = f.config.horizon as usize;
    let steps = o.steps.unwrap_or(horizon);
    if steps == 0 || steps > horizon {
        return Err(WeightsError(format!(
            "--steps {steps}: must be between 1 and the blob's horizon {horizon}"
        )));
    }
    let (x0, env, w, seed) = match &o.episode {
        EpisodeSource::Given {
            x0,
            disturbance,
            seed,
        } => {
            let env = inputs::env_values(&info, &o.env)?;
            let w = inputs::disturbances(disturbance, &f.config.dynamics, steps)?;
            (*x0, env, w, *seed)
        }
        EpisodeSource::Trial { index, seed } => {
            let task = info.task.as_ref().ok_or_else(|| {
                WeightsError(
                    "--trial draws the trial from the blob's task, which is not built in: pass --task FILE.toml".into(),
                )
            })?;
            check_task(&f, task).map_err(|e| WeightsError(e.0))?;
            let env = if o.env.is_empty() {
                None
            } else {
                let v = inputs::env_values(&info, &o.env)?;
                Some(
                    task.env(&v)
                        .map_err(|e| WeightsError(format!("--env: {e}")))?,
                )
            };
            let spec = TrialSpec {
                trials: index.saturating_add(1),
                seed: *seed,
                env,
                disturbance: true,
            };
            let t = sample_trial(task, &spec, horizon, *index);
            (t.x0, t.env.params().to_vec(), t.w[..steps].to_vec(), t.seed)
        }
    };
    let input = inputs::encoder_input(&f, &info, &env, o.image.as_deref())?;
    let plan = Plan {
        x0,
        env,
        input,
        w,
        seed,
        strategy: o.strategy,
    };
    on_worker_stack(|| with_model(&f, Replay(&plan)))
        .map_err(WeightsError)??
        .map_err(WeightsError)
}

struct Replay<'a>(&'a Plan);

type Out = Result<Episode, String>;

impl ModelVisitor for Replay<'_> {
    type Output = Out;

    fn visit<V: HostView<NE>, const NE: usize, const NH: usize>(
        self,
        model: &HostModel<'_, V, NH, NE>,
    ) -> Out {
        let h = model.config.horizon as usize;
        with_horizon(
            h,
            Loop {
                model,
                plan: self.0,
            },
        )
        .map_err(|e| e.0)?
    }
}

struct Loop<'m, 'a, V, const NH: usize, const NE: usize> {
    model: &'m HostModel<'a, V, NH, NE>,
    plan: &'m Plan,
}

impl<V: HostView<NE>, const NH: usize, const NE: usize> HorizonVisitor for Loop<'_, '_, V, NH, NE> {
    type Output = Out;

    fn run<const T: usize, const N: usize>(self) -> Out {
        let p = self.plan;
        let input = V::input(&p.input)?;
        let mut scratch = V::scratch();
        let start = Start::new(self.model, &p.env, &input, p.x0, &mut scratch)
            .map_err(|e| format!("cannot start the episode: {e}"))?;
        let e = start.run::<T, N>(p.strategy, None, &p.w, p.seed, &mut NoProbe)?;
        Ok(Episode {
            states: e.states,
            controls: e.controls,
            rho: e.rho,
            hash: e.hash,
        })
    }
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
