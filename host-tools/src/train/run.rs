//! `tfstl train`: read the config, task and demonstrations, pick the model shape, train
//! (resuming from a checkpoint if asked), then write the blob, the report, the closed-loop
//! metrics and a PNG of TF trajectories.
//!
//! Files in the output folder, named after the config file's stem `NAME`: `NAME.tfw` (the
//! blob), `NAME.report.json` (curves, timings, config echo), `NAME.metrics.json` (closed-loop
//! success and robustness), `NAME.png`, and `NAME.ckpt` while training (removed when done).

use super::arch::{CnnEnc, Mlp, TrainEncoder};
use super::config::{AdaptSection, EncoderKind, TrainConfig};
use super::report::Report;
use super::report::load_average;
use super::trainer::Trainer;
use super::{TrainError, finish};
use crate::Outcome;
use crate::demos::{self, DemoSet, GenerateOptions, Standardisation};
use crate::task::{COVERAGE_HORIZON, TASK_CAP, TASK_NS, TASK_NT, Task};
use std::io::Write;
use std::path::{Path, PathBuf};
use tfstl::adapt::AdaptConfig;
use tfstl::model::ModelConfig;
use tfstl::optim::{Adam, Optimizer};
use tfstl::policy::Standardise;
use tfstl::stl::Mode;

/// Command-line options of `tfstl train`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TrainOptions {
    /// The config file.
    pub config: PathBuf,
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
    let cfg = TrainConfig::from_path(&opts.config)?;
    let base = opts.config.parent().unwrap_or(Path::new("")).to_path_buf();
    let name = opts
        .config
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "model".into());
    let task_arg = if cfg.task.ends_with(".toml") || cfg.task.contains('/') {
        relative(&base, Path::new(&cfg.task)).display().to_string()
    } else {
        cfg.task.clone()
    };
    let task = Task::load(&task_arg)?;
    if task.horizon() != COVERAGE_HORIZON {
        return Err(TrainError::Unsupported(format!(
            "horizon {} (this build trains horizon {COVERAGE_HORIZON})",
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
    Ok(Setup {
        name,
        cfg,
        task,
        demos,
        model_config,
        out_dir,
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

/// Model shapes this build trains: `(encoder, NH, MLP code size or CNN image side)`.
pub const SHAPES: &[(EncoderKind, usize, usize)] = &[
    (EncoderKind::Mlp, 8, 4),
    (EncoderKind::Mlp, 32, 16),
    (EncoderKind::Mlp, 128, 16),
    (EncoderKind::Cnn, 8, 64),
    (EncoderKind::Cnn, 128, 480),
];

/// `tfstl train`.
pub fn train(opts: &TrainOptions, out: &mut dyn Write) -> Result<Outcome, TrainError> {
    let s = setup(opts)?;
    let m = &s.cfg.model;
    let key = match m.encoder {
        EncoderKind::Mlp => m.code,
        EncoderKind::Cnn => m.image,
    };
    let mut builder = rayon::ThreadPoolBuilder::new().stack_size(32 << 20);
    if let Some(n) = opts.threads {
        builder = builder.num_threads(n.max(1));
    }
    let pool = builder
        .build()
        .map_err(|e| TrainError::Unsupported(format!("thread pool: {e}")))?;
    // The pool's threads cannot hold `out`: collect the summary lines and print them after.
    let mut lines = Vec::new();
    let buf: &mut Vec<u8> = &mut lines;
    let result = pool.install(|| match (m.encoder, m.nh, key) {
        (EncoderKind::Mlp, 8, 4) => run::<Mlp<4>, 8, 4>(&s, opts, buf),
        (EncoderKind::Mlp, 32, 16) => run::<Mlp<16>, 32, 16>(&s, opts, buf),
        (EncoderKind::Mlp, 128, 16) => run::<Mlp<16>, 128, 16>(&s, opts, buf),
        (EncoderKind::Cnn, 8, 64) => run::<CnnEnc<64, 17, 4, 2>, 8, 4>(&s, opts, buf),
        (EncoderKind::Cnn, 128, 480) => run::<CnnEnc<480, 121, 30, 8>, 128, 64>(&s, opts, buf),
        _ => {
            let list: Vec<String> = SHAPES
                .iter()
                .map(|(e, nh, k)| match e {
                    EncoderKind::Mlp => format!("mlp nh={nh} code={k}"),
                    EncoderKind::Cnn => format!("cnn nh={nh} image={k}"),
                })
                .collect();
            Err(TrainError::Unsupported(format!(
                "model {:?} nh={} {}={key} (this build trains: {})",
                m.encoder,
                m.nh,
                if m.encoder == EncoderKind::Mlp {
                    "code"
                } else {
                    "image"
                },
                list.join("; ")
            )))
        }
    });
    out.write_all(&lines)
        .map_err(|e| io_err(Path::new("stdout"), e))?;
    result
}

pub(crate) fn io_err(path: &Path, e: impl std::fmt::Display) -> TrainError {
    TrainError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

fn run<E: TrainEncoder<NE>, const NH: usize, const NE: usize>(
    s: &Setup,
    opts: &TrainOptions,
    out: &mut dyn Write,
) -> Result<Outcome, TrainError> {
    std::fs::create_dir_all(&s.out_dir).map_err(|e| io_err(&s.out_dir, e))?;
    let file = |ext: &str| s.out_dir.join(format!("{}.{ext}", s.name));
    let ckpt = file("ckpt");
    if opts.eval_only {
        let params = finish::params_from_blob::<E, NH, NE>(&file("tfw"), &s.model_config)?;
        let mut report = match std::fs::read(file("report.json")) {
            Ok(bytes) => {
                serde_json::from_slice(&bytes).map_err(|e| io_err(&file("report.json"), e))?
            }
            Err(_) => Report::default(),
        };
        report.eval.clear();
        return finish::outputs::<E, NH, NE>(s, &params, &mut report, out);
    }
    if opts.resume && !ckpt.exists() {
        return Err(TrainError::Checkpoint(format!(
            "{}: nothing to resume",
            ckpt.display()
        )));
    }
    let mut tr = Trainer::<E, NH, NE>::new(s, opts.resume.then_some(ckpt.as_path()))?;
    tr.report.timings.threads = rayon::current_num_threads();
    tr.report.timings.load_start = load_average();
    let done = tr.run(opts, &ckpt)?;
    if !done {
        writeln!(
            out,
            "stopped after {} epochs; checkpoint {}",
            tr.epoch,
            ckpt.display()
        )
        .map_err(|e| io_err(Path::new("stdout"), e))?;
        return Ok(Outcome::Pass);
    }
    let outcome = finish::outputs::<E, NH, NE>(s, &tr.state.params, &mut tr.report, out)?;
    std::fs::remove_file(&ckpt).map_err(|e| io_err(&ckpt, e))?;
    Ok(outcome)
}
