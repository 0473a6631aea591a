//! `tfstl rollout`: one closed-loop episode as CSV, then `rho,<value>`.

use crate::Outcome;
use crate::closed_loop::StrategyKind;
use crate::rollout::{
    Disturbance, EnvArg, EpisodeSource, RolloutOptions, parse_disturbance, parse_env_arg, parse_x0,
    rollout, write_csv,
};
use anyhow::Result;
use clap::Args;
use std::io::Write;
use std::path::PathBuf;

/// `tfstl rollout`.
#[derive(Args)]
#[command(
    after_help = "Every environment parameter must be given (--env NAME=VALUE; the \
    coverage task's is x_cov, e.g. --env x_cov=5), unless --trial draws it. Trial N of \
    `tfstl simulate --seed S` replays with --trial N --trial-seed S (any --strategy, the \
    baseline included): the same trajectory simulate recorded."
)]
pub struct RolloutArgs {
    /// The blob.
    #[arg(long, value_name = "W.tfw")]
    weights: PathBuf,
    /// Initial state (required unless --trial).
    #[arg(long, value_name = "X,Y,PSI,V", value_parser = parse_x0, allow_hyphen_values = true,
          required_unless_present = "trial", conflicts_with = "trial")]
    x0: Option<[f32; 4]>,
    /// Environment parameters, NAME=VALUE (repeat, or separate with commas); required: every
    /// parameter of the blob's environment (with --trial: fixes the environment instead of
    /// drawing it).
    #[arg(long, value_name = "NAME=VALUE", value_parser = parse_env_arg, allow_hyphen_values = true)]
    env: Vec<Vec<EnvArg>>,
    /// The CNN's input image: safetensors with a tensor `image` of shape `[channels, H, W]`, uint8 or float32.
    #[arg(long, value_name = "IMG.safetensors")]
    image: Option<PathBuf>,
    /// Task for environment names, images and trials when the blob's task is not built in.
    #[arg(long, value_name = "NAME|FILE")]
    task: Option<String>,
    /// open-loop, tf, tfstarN (up to N adaptation steps per step) or baseline (L-BFGS
    /// shooting).
    #[arg(long, default_value = "tf", value_parser = StrategyKind::parse)]
    strategy: StrategyKind,
    /// zero, seed=N (Gaussian, the bicycle's std) or file=W.csv (columns a, delta).
    #[arg(long, default_value = "zero", value_parser = parse_disturbance, conflicts_with = "trial")]
    disturbance: Disturbance,
    /// Steps to run (default: the blob's horizon).
    #[arg(long, value_name = "T")]
    steps: Option<usize>,
    /// Seed of the controller's own disturbance samples (TF*).
    #[arg(long, default_value_t = 0, conflicts_with = "trial")]
    seed: u64,
    /// Replay trial N of `tfstl simulate` (its environment, initial state, disturbance and
    /// controller seed).
    #[arg(long, value_name = "N")]
    trial: Option<usize>,
    /// The `--seed` of the simulation whose trial --trial replays.
    #[arg(long, value_name = "SEED", default_value_t = 0, requires = "trial")]
    trial_seed: u64,
}

/// Runs `tfstl rollout`.
pub fn run(a: RolloutArgs, out: &mut dyn Write) -> Result<Outcome> {
    let episode = match (a.trial, a.x0) {
        (Some(index), _) => EpisodeSource::Trial {
            index,
            seed: a.trial_seed,
        },
        (None, Some(x0)) => EpisodeSource::Given {
            x0,
            disturbance: a.disturbance,
            seed: a.seed,
        },
        // clap makes --x0 required without --trial.
        (None, None) => anyhow::bail!("give --x0 X,Y,PSI,V or --trial N"),
    };
    let o = RolloutOptions {
        weights: a.weights,
        episode,
        env: a.env.into_iter().flatten().collect(),
        image: a.image,
        task: a.task,
        strategy: a.strategy,
        steps: a.steps,
    };
    let e = rollout(&o)?;
    write_csv(&e, out)?;
    Ok(Outcome::Pass)
}
