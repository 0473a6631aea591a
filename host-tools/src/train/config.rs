//! The training configuration (`tfstl train --config FILE.toml`): every key optional except
//! `[model]`, defaults are the paper's (the paper's and the authors' published hyper-parameters),
//! unknown keys are rejected.
//!
//! ```toml
//! task = "coverage"            # built-in name or path (relative to this file)
//! seed = 1
//! created = "2026-05-01"       # stored in the blob's provenance (no clock: same bytes per seed)
//!
//! [model]
//! encoder = "mlp"              # "mlp" over the environment parameters, or "cnn" over the image
//! nh = 32                      # LSTM hidden size
//! code = 16                    # MLP code size (the CNN's follows from `image`)
//! image = 480                  # CNN image side
//!
//! [demos]
//! dir = "demos"                # a demonstration folder (relative to this file), or
//! generate = 32                # generate this many with the scripted driver
//! generate_seed = 0
//!
//! [data]
//! envs = 16                    # environments in the initial training set
//! per_env = 8                  # initial states per environment (N_train = envs · per_env)
//! batch = 8                    # samples per minibatch (whole environment groups)
//! demos_per_batch = 1          # demonstrations in each minibatch's imitation term
//! valid_envs = 32              # fixed validation set: robustness quantiles after each phase
//! valid_per_env = 4
//!
//! [optim]
//! lr = 1e-3
//! weight_decay = 0.05          # L2 added to the gradient, as torch.optim.Adam
//! clip_norm = 0.0              # clip the global gradient norm (0: off)
//! encoder_lr_scale = 1.0       # step-size multiplier for the encoder's tensors
//! # lr_adv = { start = 1e-3, end = 1e-4 }  # step size in the rounds (default: lr)
//!
//! [schedule]
//! full_epochs = 200            # N_full
//! rounds = 5                   # K adversarial rounds
//! round_epochs = 20            # N_mini
//!
//! [adversarial]
//! n_adv = 128                  # violating samples added per round
//! envs = 16                    # candidate environments per round
//! per_env = 64                 # candidate initial states per candidate environment
//! passes = 4                   # at most this many passes of envs × per_env candidates
//!
//! [loss]
//! gamma_imit = 0.5             # control term of the imitation loss
//! beta = { start = 0.1, end = 50.0 }   # smooth-robustness temperature, full phase
//! beta_adv = { start = 20.0, end = 50.0 }
//! gamma = { start = 14.0, end = 1.4 }  # imitation weight γ
//! gamma_adv = { start = 0.93, end = 0.93 }
//! p_own = { start = 0.1, end = 1.0 }   # scheduled sampling: P(feed back own prediction)
//! p_own_adv = { start = 0.8, end = 1.0 }
//! open_loop = 0.0              # weight of the blind-plan loss (0: off, the paper's recipe)
//!
//! [adapt]                      # the blob's online-adaptation defaults (TF*-n)
//! samples = 4                  # M disturbance samples
//! lr = 1e-3                    # Adam step size on the head
//!
//! [eval]                       # closed-loop evaluation after training
//! episodes = 100
//! seed = 12345
//! strategies = ["tf", "tf*3"]
//! plot = 12                    # episodes drawn in the PNG
//! ```

use super::TrainError;
use super::schedule::Schedule;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use tfstl::controller::Strategy;

/// Which environment encoder.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EncoderKind {
    /// MLP over the environment parameter vector.
    Mlp,
    /// The paper's CNN over the rendered environment image.
    Cnn,
}

/// `[model]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSection {
    /// Encoder kind.
    pub encoder: EncoderKind,
    /// LSTM hidden size.
    pub nh: usize,
    /// MLP code size.
    #[serde(default = "default_code")]
    pub code: usize,
    /// CNN image side.
    #[serde(default = "default_image")]
    pub image: usize,
}

fn default_code() -> usize {
    16
}
fn default_image() -> usize {
    480
}

/// `[demos]`: a folder, or generated runs.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DemosSection {
    /// Demonstration folder (with `index.json`), relative to the config file.
    pub dir: Option<PathBuf>,
    /// Number of runs to generate instead.
    pub generate: Option<usize>,
    /// Seed of the generated runs.
    #[serde(default)]
    pub generate_seed: u64,
}

/// `[data]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DataSection {
    /// Environments in the initial training set.
    pub envs: usize,
    /// Initial states per environment.
    pub per_env: usize,
    /// Samples per minibatch (filled with whole environment groups).
    pub batch: usize,
    /// Demonstrations per minibatch.
    pub demos_per_batch: usize,
    /// Environments of the fixed validation set (robustness quantiles after each phase).
    pub valid_envs: usize,
    /// Initial states per validation environment.
    pub valid_per_env: usize,
}

impl Default for DataSection {
    fn default() -> Self {
        DataSection {
            envs: 16,
            per_env: 8,
            batch: 8,
            demos_per_batch: 1,
            valid_envs: 32,
            valid_per_env: 4,
        }
    }
}

/// `[optim]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OptimSection {
    /// Adam step size.
    pub lr: f32,
    /// L2 weight decay (trainable tensors only).
    pub weight_decay: f32,
    /// Clip the global gradient norm to this (0: off).
    pub clip_norm: f32,
    /// Step size during each round's epochs (default: `lr` throughout, as the paper).
    pub lr_adv: Option<Schedule>,
    /// Multiplier of the step size for the environment encoder's tensors.
    pub encoder_lr_scale: f32,
}

impl Default for OptimSection {
    fn default() -> Self {
        OptimSection {
            lr: 1e-3,
            weight_decay: 0.05,
            clip_norm: 0.0,
            lr_adv: None,
            encoder_lr_scale: 1.0,
        }
    }
}

/// `[schedule]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScheduleSection {
    /// Epochs before the adversarial rounds (N_full).
    pub full_epochs: usize,
    /// Adversarial rounds (K).
    pub rounds: usize,
    /// Epochs after each round's search (N_mini).
    pub round_epochs: usize,
}

impl Default for ScheduleSection {
    fn default() -> Self {
        ScheduleSection {
            full_epochs: 200,
            rounds: 5,
            round_epochs: 20,
        }
    }
}

/// `[adversarial]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdversarialSection {
    /// Violating samples to add per round (at most).
    pub n_adv: usize,
    /// Candidate environments drawn per round.
    pub envs: usize,
    /// Candidate initial states per candidate environment.
    pub per_env: usize,
    /// Passes of `envs × per_env` candidates at most, until `n_adv` are found.
    pub passes: usize,
}

impl Default for AdversarialSection {
    fn default() -> Self {
        AdversarialSection {
            n_adv: 128,
            envs: 16,
            per_env: 64,
            passes: 4,
        }
    }
}

/// `[loss]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LossSection {
    /// Weight of the control term in the imitation loss.
    pub gamma_imit: f32,
    /// β in the full phase.
    pub beta: Schedule,
    /// β in each adversarial round's epochs.
    pub beta_adv: Schedule,
    /// Imitation weight γ in the full phase.
    pub gamma: Schedule,
    /// γ in the rounds.
    pub gamma_adv: Schedule,
    /// Scheduled sampling: probability of feeding back the model's own prediction.
    pub p_own: Schedule,
    /// The same in the rounds.
    pub p_own_adv: Schedule,
    /// Weight of the open-loop loss (each STL sample's plan, made at t = 0, executed blind
    /// under the same disturbance), relative to the STL loss; 0: off (the paper's recipe).
    pub open_loop: f32,
}

impl Default for LossSection {
    fn default() -> Self {
        LossSection {
            gamma_imit: 0.5,
            beta: Schedule::new(0.1, 50.0),
            beta_adv: Schedule::new(20.0, 50.0),
            gamma: Schedule::new(14.0, 1.4),
            gamma_adv: Schedule::new(0.93, 0.93),
            p_own: Schedule::new(0.1, 1.0),
            p_own_adv: Schedule::new(0.8, 1.0),
            open_loop: 0.0,
        }
    }
}

/// `[adapt]`: the adaptation defaults written into the blob.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdaptSection {
    /// Disturbance samples M per estimate.
    pub samples: u16,
    /// Adam step size of the online optimiser.
    pub lr: f32,
}

impl Default for AdaptSection {
    fn default() -> Self {
        AdaptSection {
            samples: 4,
            lr: 1e-3,
        }
    }
}

/// `[eval]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalSection {
    /// Episodes per strategy (0: no evaluation).
    pub episodes: usize,
    /// Seed of the episodes (environments, initial states, plant disturbance).
    pub seed: u64,
    /// Strategies: `tf`, `open-loop`, `tf*N`.
    pub strategies: Vec<String>,
    /// TF episodes drawn in the PNG (0: none).
    pub plot: usize,
}

impl Default for EvalSection {
    fn default() -> Self {
        EvalSection {
            episodes: 100,
            seed: 12345,
            strategies: vec!["tf".into(), "tf*3".into()],
            plot: 12,
        }
    }
}

/// A whole training configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Task: built-in name or TOML path (relative to the config file).
    #[serde(default = "default_task")]
    pub task: String,
    /// Master seed.
    #[serde(default)]
    pub seed: u64,
    /// Creation date stored in the blob.
    #[serde(default = "default_created")]
    pub created: String,
    /// Model shape.
    pub model: ModelSection,
    /// Demonstrations.
    #[serde(default)]
    pub demos: DemosSection,
    /// Training set and minibatches.
    #[serde(default)]
    pub data: DataSection,
    /// Optimiser.
    #[serde(default)]
    pub optim: OptimSection,
    /// Epochs and rounds.
    #[serde(default)]
    pub schedule: ScheduleSection,
    /// Adversarial search.
    #[serde(default)]
    pub adversarial: AdversarialSection,
    /// Loss weights and annealing.
    #[serde(default)]
    pub loss: LossSection,
    /// Adaptation defaults.
    #[serde(default)]
    pub adapt: AdaptSection,
    /// Evaluation.
    #[serde(default)]
    pub eval: EvalSection,
}

fn default_task() -> String {
    "coverage".into()
}
fn default_created() -> String {
    "unspecified".into()
}

/// Parses `tf`, `open-loop`, `tf*N` (N in 1..=255).
pub fn parse_strategy(s: &str) -> Option<Strategy> {
    match s {
        "tf" => Some(Strategy::Tf),
        "open-loop" => Some(Strategy::OpenLoop),
        _ => s
            .strip_prefix("tf*")
            .and_then(|n| n.parse::<u8>().ok())
            .filter(|&n| n > 0)
            .map(Strategy::TfStar),
    }
}

/// The name of a strategy as [`parse_strategy`] reads it.
pub fn strategy_name(s: Strategy) -> String {
    match s {
        Strategy::Tf => "tf".into(),
        Strategy::OpenLoop => "open-loop".into(),
        Strategy::TfStar(n) => format!("tf*{n}"),
    }
}

impl TrainConfig {
    /// Parses and checks config TOML; `source` names it in errors.
    pub fn from_toml(src: &str, source: &str) -> Result<TrainConfig, TrainError> {
        let cfg: TrainConfig = toml::from_str(src).map_err(|e| {
            let at = e.span().map(|s| crate::spec::line_col(src, s.start));
            let msg = e
                .message()
                .lines()
                .map(str::trim)
                .filter(|l| !l.is_empty())
                .collect::<Vec<_>>()
                .join(" ");
            // Quote the offending line: the reader's messages do not always name the key.
            let line = at
                .and_then(|(l, _)| src.lines().nth(l - 1))
                .map(str::trim)
                .filter(|l| !l.is_empty());
            let msg = match line {
                Some(l) => format!("{msg} (in `{l}`)"),
                None => msg,
            };
            TrainError::config(source, at, msg)
        })?;
        cfg.check(source)?;
        Ok(cfg)
    }

    /// Reads and checks the config file at `path`.
    pub fn from_path(path: &Path) -> Result<TrainConfig, TrainError> {
        let source = path.display().to_string();
        let src = std::fs::read_to_string(path)
            .map_err(|e| TrainError::config(&source, None, format!("cannot read: {e}")))?;
        TrainConfig::from_toml(&src, &source)
    }

    /// Reads the config file at `path` with `overrides` applied to its fields (in order), then
    /// checks it as [`TrainConfig::from_toml`] does.
    pub fn from_path_with(
        path: &Path,
        overrides: &[super::overrides::Override],
    ) -> Result<TrainConfig, TrainError> {
        if overrides.is_empty() {
            return TrainConfig::from_path(path);
        }
        let source = path.display().to_string();
        let src = std::fs::read_to_string(path)
            .map_err(|e| TrainError::config(&source, None, format!("cannot read: {e}")))?;
        // A file that does not parse is reported as without overrides (with its line).
        let Ok(mut table) = toml::from_str::<toml::Table>(&src) else {
            return TrainConfig::from_toml(&src, &source);
        };
        super::overrides::apply(&mut table, overrides)
            .map_err(|e| TrainError::config(&source, None, e))?;
        let keys = overrides
            .iter()
            .map(|o| o.key.as_str())
            .collect::<Vec<_>>()
            .join(", ");
        let cfg: TrainConfig =
            toml::Value::Table(table)
                .try_into()
                .map_err(|e: toml::de::Error| {
                    TrainError::config(
                        &source,
                        None,
                        format!(
                            "with --set {keys}: {}",
                            e.message()
                                .lines()
                                .map(str::trim)
                                .filter(|l| !l.is_empty())
                                .collect::<Vec<_>>()
                                .join(" ")
                        ),
                    )
                })?;
        cfg.check(&source)?;
        Ok(cfg)
    }

    /// The config as TOML (parses back to an equal config).
    pub fn to_toml(&self) -> String {
        // Plain data with string keys: serialising cannot fail.
        toml::to_string(self).expect("config TOML")
    }

    /// The strategies of `[eval]`.
    pub fn strategies(&self) -> Vec<Strategy> {
        self.eval
            .strategies
            .iter()
            .filter_map(|s| parse_strategy(s))
            .collect()
    }

    /// Epochs in all: `full_epochs + rounds · round_epochs`.
    pub fn total_epochs(&self) -> usize {
        self.schedule.full_epochs + self.schedule.rounds * self.schedule.round_epochs
    }

    fn check(&self, source: &str) -> Result<(), TrainError> {
        let bad =
            |key: &str, msg: &str| Err(TrainError::config(source, None, format!("{key}: {msg}")));
        let pos = |v: f32| v.is_finite() && v > 0.0;
        let nonneg = |v: f32| v.is_finite() && v >= 0.0;
        if self.model.nh == 0 {
            return bad("model.nh", "must be > 0");
        }
        match (&self.demos.dir, self.demos.generate) {
            (Some(_), Some(_)) => return bad("demos", "give either `dir` or `generate`, not both"),
            (None, None) => return bad("demos", "give `dir` (a folder) or `generate` (a count)"),
            (None, Some(0)) => return bad("demos.generate", "must be > 0"),
            _ => {}
        }
        let d = &self.data;
        if d.envs == 0 || d.per_env == 0 || d.batch == 0 {
            return bad("data", "envs, per_env and batch must be > 0");
        }
        if !pos(self.optim.lr)
            || !nonneg(self.optim.weight_decay)
            || !nonneg(self.optim.clip_norm)
            || !pos(self.optim.encoder_lr_scale)
        {
            return bad(
                "optim",
                "lr and encoder_lr_scale must be > 0, weight_decay and clip_norm >= 0 (finite)",
            );
        }
        if self.schedule.rounds > 0 && self.schedule.round_epochs == 0 {
            return bad("schedule.round_epochs", "must be > 0 when there are rounds");
        }
        if self.total_epochs() == 0 {
            return bad("schedule", "no epochs to train");
        }
        if let Some(l) = &self.optim.lr_adv {
            l.check("optim.lr_adv", source, |v| v > 0.0, "> 0")?;
        }
        let a = &self.adversarial;
        if self.schedule.rounds > 0
            && (a.n_adv == 0 || a.envs == 0 || a.per_env == 0 || a.passes == 0)
        {
            return bad("adversarial", "n_adv, envs, per_env and passes must be > 0");
        }
        let l = &self.loss;
        if !nonneg(l.gamma_imit) {
            return bad("loss.gamma_imit", "must be finite and >= 0");
        }
        if !nonneg(l.open_loop) {
            return bad("loss.open_loop", "must be finite and >= 0");
        }
        for (k, s) in [("loss.beta", &l.beta), ("loss.beta_adv", &l.beta_adv)] {
            s.check(k, source, |v| v > 0.0, "> 0")?;
        }
        for (k, s) in [("loss.gamma", &l.gamma), ("loss.gamma_adv", &l.gamma_adv)] {
            s.check(k, source, |v| v >= 0.0, ">= 0")?;
        }
        for (k, s) in [("loss.p_own", &l.p_own), ("loss.p_own_adv", &l.p_own_adv)] {
            s.check(k, source, |v| (0.0..=1.0).contains(&v), "in [0, 1]")?;
        }
        if self.adapt.samples == 0 || self.adapt.samples as usize > crate::caps::MAX_SAMPLES {
            return bad(
                "adapt.samples",
                &format!("must be in 1..={}", crate::caps::MAX_SAMPLES),
            );
        }
        if !pos(self.adapt.lr) {
            return bad("adapt.lr", "must be finite and > 0");
        }
        for s in &self.eval.strategies {
            if parse_strategy(s).is_none() {
                return bad(
                    "eval.strategies",
                    &format!("unknown strategy `{s}` (tf, open-loop, tf*N)"),
                );
            }
        }
        Ok(())
    }
}
