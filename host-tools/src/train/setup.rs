//! What a training run reads before it knows its model's shape: the options, the config, the
//! task, the demonstrations and the blob's configuration.

use super::TrainError;
use super::config::{AdaptSection, TrainConfig};
use super::overrides::Override;
use crate::caps::{TASK_CAP, TASK_NS, TASK_NT, TRAIN_HORIZON};
use crate::demos::{self, DemoSet, GenerateOptions, Standardisation};
use crate::task::Task;
use std::path::{Path, PathBuf};
use tfstl::adapt::AdaptConfig;
use tfstl::model::ModelConfig;
use tfstl::optim::{Adam, Optimizer};
use tfstl::policy::Standardise;
use tfstl::stl::Mode;

/// Command-line options of `tfstl train`.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainOptions {
    /// The config file.
    pub config: PathBuf,
    /// Overrides of config fields, applied in order on top of the file.
    pub overrides: Vec<Override>,
    /// The run's name in every output file (default: the config file's stem).
    pub name: Option<String>,
    /// Output folder (default: the config file's folder).
    pub out_dir: Option<PathBuf>,
    /// Worker threads (default: every core).
    pub threads: Option<usize>,
    /// Continue from `NAME.ckpt` in the output folder.
    pub resume: bool,
    /// Stop (leaving the checkpoint) once this many epochs are done.
    pub stop_after: Option<usize>,
    /// Show a progress bar (on a terminal).
    pub progress: bool,
    /// Skip training: evaluate the existing blob under the config's `[adapt]` and `[eval]`
    /// (rewriting its adaptation defaults), write metrics and PNG.
    pub eval_only: bool,
}

/// Everything shape-independent a run needs.
pub struct Setup {
    /// Model name (config file stem).
    pub name: String,
    /// The config.
    pub cfg: TrainConfig,
    /// The task.
    pub task: Task,
    /// The demonstrations.
    pub demos: DemoSet,
    /// The blob's configuration (plant, standardisation from the demos, spec, adaptation).
    pub model_config: ModelConfig<TASK_CAP, TASK_NS, TASK_NT>,
    /// Output folder.
    pub out_dir: PathBuf,
    /// Write the config as trained, `NAME.toml`, beside the blob (when overrides changed it).
    pub write_config: bool,
}

fn relative(base: &Path, p: &Path) -> PathBuf {
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        base.join(p)
    }
}

/// Reads the config, task and demonstrations.
pub fn setup(opts: &TrainOptions) -> Result<Setup, TrainError> {
    let cfg = TrainConfig::from_path_with(&opts.config, &opts.overrides)?;
    let base = opts.config.parent().unwrap_or(Path::new("")).to_path_buf();
    let name = opts.name.clone().unwrap_or_else(|| {
        opts.config
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "model".into())
    });
    let task_arg = if cfg.task.ends_with(".toml") || cfg.task.contains('/') {
        relative(&base, Path::new(&cfg.task)).display().to_string()
    } else {
        cfg.task.clone()
    };
    let task = Task::load(&task_arg)?;
    if task.horizon() != TRAIN_HORIZON {
        return Err(TrainError::Unsupported(format!(
            "horizon {} (this build trains horizon {TRAIN_HORIZON})",
            task.horizon()
        )));
    }
    let demos = match (&cfg.demos.dir, cfg.demos.generate) {
        (Some(dir), _) => demos::load(&relative(&base, dir), &task)?,
        (None, Some(count)) => {
            let g = demos::generate(
                &task,
                &GenerateOptions {
                    count,
                    seed: cfg.demos.generate_seed,
                    ..GenerateOptions::default()
                },
            )?;
            let stats = demos::stats(&g.demos);
            DemoSet {
                demos: g.demos,
                stats,
            }
        }
        (None, None) => {
            return Err(TrainError::config(
                &opts.config.display().to_string(),
                None,
                "demos: give `dir` or `generate`",
            ));
        }
    };
    let model_config = model_config(&task, &demos.stats, &cfg.adapt)?;
    let out_dir = opts.out_dir.clone().unwrap_or(base);
    let write_config = !opts.overrides.is_empty() || opts.name.is_some();
    if write_config {
        let target = out_dir.join(format!("{name}.toml"));
        let same = match (target.canonicalize(), opts.config.canonicalize()) {
            (Ok(a), Ok(b)) => a == b,
            _ => false,
        };
        if same {
            return Err(TrainError::config(
                &opts.config.display().to_string(),
                None,
                format!(
                    "with overrides the config as trained is written to {}, which is this config file: give -o DIR",
                    target.display()
                ),
            ));
        }
    }
    Ok(Setup {
        name,
        cfg,
        task,
        demos,
        model_config,
        out_dir,
        write_config,
    })
}

/// The blob's configuration for `task`: the task's plant, horizon, spec and signals, the LSTM
/// input and control standardisation from the demonstrations' `stats`, and the adaptation
/// defaults `adapt` (`N_gd` = 3, Adam, exact robustness).
pub fn model_config(
    task: &Task,
    stats: &Standardisation,
    adapt: &AdaptSection,
) -> Result<ModelConfig<TASK_CAP, TASK_NS, TASK_NT>, TrainError> {
    let st = stats;
    let config = ModelConfig {
        dynamics: task.dynamics(),
        input: Standardise {
            mean: [st.mean[0], st.mean[1], st.mean[2], st.mean[3]],
            std: [st.std[0], st.std[1], st.std[2], st.std[3]],
        },
        controls: Standardise {
            mean: [st.mean[4], st.mean[5]],
            std: [st.std[4], st.std[5]],
        },
        horizon: task.horizon() as u16,
        env_dim: task.env_names().len() as u16,
        formula: task.formula(),
        signals: task.signals_template(),
        adapt: AdaptConfig {
            samples: adapt.samples,
            max_steps: 3,
            optimizer: Optimizer::Adam(Adam {
                lr: adapt.lr,
                ..Adam::default()
            }),
            mode: Mode::Exact,
        },
    };
    config.check().map_err(|e| {
        TrainError::Demos(demos::DemoError::Generate(format!(
            "the demonstrations give an unusable standardisation: {e}"
        )))
    })?;
    Ok(config)
}

/// An I/O error on `path`.
pub(crate) fn io_err(path: &Path, e: impl std::fmt::Display) -> TrainError {
    TrainError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}
