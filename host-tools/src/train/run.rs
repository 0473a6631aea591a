//! `tfstl train`: read the config, task and demonstrations, pick the model shape, train
//! (resuming from a checkpoint if asked), then write the blob, the report, the closed-loop
//! metrics and a PNG of TF trajectories.
//!
//! Files in the output folder, named after the config file's stem `NAME`: `NAME.tfw` (the
//! blob), `NAME.report.json` (curves, timings, config echo), `NAME.metrics.json` (closed-loop
//! success and robustness), `NAME.png`, and `NAME.ckpt` while training (removed when done).

use super::arch::{CnnEnc, Mlp, TrainEncoder};
use super::config::{EncoderKind, TrainConfig};
use super::eval::evaluate;
use super::report::load_average;
use super::trainer::Trainer;
use super::{TrainError, plot};
use crate::Outcome;
use crate::demos::{self, DemoSet, GenerateOptions};
use crate::task::{COVERAGE_HORIZON, TASK_CAP, TASK_NS, TASK_NT, Task};
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;
use tfstl::adapt::AdaptConfig;
use tfstl::model::ModelConfig;
use tfstl::optim::{Adam, Optimizer};
use tfstl::policy::Standardise;
use tfstl::stl::Mode;
use tfstl::weights::{AlignedBlob, Provenance, encode};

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
    let st = demos.stats;
    let model_config = ModelConfig {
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
            samples: cfg.adapt.samples,
            max_steps: 3,
            optimizer: Optimizer::Adam(Adam {
                lr: cfg.adapt.lr,
                ..Adam::default()
            }),
            mode: Mode::Exact,
        },
    };
    model_config.check().map_err(|e| {
        TrainError::Demos(demos::DemoError::Generate(format!(
            "the demonstrations give an unusable standardisation: {e}"
        )))
    })?;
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

fn io_err(path: &Path, e: impl std::fmt::Display) -> TrainError {
    TrainError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), TrainError> {
    std::fs::write(path, bytes).map_err(|e| io_err(path, e))
}

/// The closed-loop metrics file beside a blob.
#[derive(Serialize)]
struct Metrics<'a> {
    name: &'a str,
    blob: String,
    episodes: usize,
    eval_seed: u64,
    disturbance_std: [f32; 2],
    adapt: AdaptConfig,
    results: Vec<MetricRow<'a>>,
    train_s: f64,
    threads: usize,
    load_start: Option<[f64; 3]>,
    load_end: Option<[f64; 3]>,
}

#[derive(Serialize)]
struct MetricRow<'a> {
    strategy: &'a str,
    successes: usize,
    success_rate: f64,
    rho: &'a super::report::Quantiles,
    mean_adapt_steps: f64,
}

fn run<E: TrainEncoder<NE>, const NH: usize, const NE: usize>(
    s: &Setup,
    opts: &TrainOptions,
    out: &mut dyn Write,
) -> Result<Outcome, TrainError> {
    std::fs::create_dir_all(&s.out_dir).map_err(|e| io_err(&s.out_dir, e))?;
    let file = |ext: &str| s.out_dir.join(format!("{}.{ext}", s.name));
    let ckpt = file("ckpt");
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
    let say = |out: &mut dyn Write, line: String| {
        writeln!(out, "{line}").map_err(|e| io_err(Path::new("stdout"), e))
    };
    if !done {
        say(
            out,
            format!(
                "stopped after {} epochs; checkpoint {}",
                tr.epoch,
                ckpt.display()
            ),
        )?;
        return Ok(Outcome::Pass);
    }
    let cfg = &s.cfg;
    let note = format!(
        "{} encoder, NH {NH}, NE {NE}; {} initial samples ({} envs), {} + {} x {} epochs, {} demos",
        match cfg.model.encoder {
            EncoderKind::Mlp => "MLP",
            EncoderKind::Cnn => "CNN",
        },
        cfg.data.envs * cfg.data.per_env,
        cfg.data.envs,
        cfg.schedule.full_epochs,
        cfg.schedule.rounds,
        cfg.schedule.round_epochs,
        s.demos.demos.len()
    );
    let producer = format!("tfstl-tools {} train", env!("CARGO_PKG_VERSION"));
    let source = format!("{}.toml", s.name);
    let prov = Provenance {
        producer: &producer,
        source: &source,
        seed: cfg.seed,
        created: &cfg.created,
        note: &note,
    };
    let blob = encode(&*tr.state.params, &s.model_config, &prov, E::IMAGE)?;
    let aligned = AlignedBlob::new(&blob);
    tfstl::weights::decode::<E::View<'_>, NH, NE, TASK_CAP, TASK_NS, TASK_NT>(aligned.bytes())?;
    let blob_path = file("tfw");
    write_file(&blob_path, &blob)?;
    tr.report.blob = Some((blob_path.display().to_string(), blob.len()));
    say(
        out,
        format!("wrote {} ({} bytes)", blob_path.display(), blob.len()),
    )?;

    let t = Instant::now();
    let mut plotted = false;
    for strategy in cfg.strategies() {
        if cfg.eval.episodes == 0 {
            break;
        }
        let (ev, eps) = evaluate::<E, NH, NE>(
            &s.task,
            &tr.state.params,
            &s.model_config,
            strategy,
            cfg.eval.episodes,
            cfg.eval.seed,
        )?;
        say(
            out,
            format!(
                "{}: {}/{} satisfied ({:.0}%), rho median {:+.3}, min {:+.3}",
                ev.strategy,
                ev.successes,
                ev.episodes,
                100.0 * ev.success_rate,
                ev.rho.q[4],
                ev.rho.q[0]
            ),
        )?;
        if !plotted && cfg.eval.plot > 0 {
            let n = cfg.eval.plot.min(eps.len());
            let title = format!(
                "{}: {} closed-loop runs ({}), disturbance std {:?}; {} of {} satisfied",
                s.name,
                n,
                ev.strategy,
                s.task.dynamics().disturbance_std,
                eps[..n].iter().filter(|e| e.rho > 0.0).count(),
                n
            );
            plot::episodes(&s.task, &eps[..n], &title, &file("png"))?;
            plotted = true;
        }
        tr.report.eval.push(ev);
    }
    tr.report.timings.eval_s = t.elapsed().as_secs_f64();
    tr.report.timings.load_end = load_average();
    if !tr.report.eval.is_empty() {
        let metrics = Metrics {
            name: &s.name,
            blob: format!("{}.tfw", s.name),
            episodes: cfg.eval.episodes,
            eval_seed: cfg.eval.seed,
            disturbance_std: s.task.dynamics().disturbance_std,
            adapt: s.model_config.adapt,
            results: tr
                .report
                .eval
                .iter()
                .map(|e| MetricRow {
                    strategy: &e.strategy,
                    successes: e.successes,
                    success_rate: e.success_rate,
                    rho: &e.rho,
                    mean_adapt_steps: e.mean_adapt_steps,
                })
                .collect(),
            train_s: tr.report.timings.train_s,
            threads: tr.report.timings.threads,
            load_start: tr.report.timings.load_start,
            load_end: tr.report.timings.load_end,
        };
        let json =
            serde_json::to_string_pretty(&metrics).map_err(|e| io_err(&file("metrics.json"), e))?;
        write_file(&file("metrics.json"), format!("{json}\n").as_bytes())?;
    }
    let json =
        serde_json::to_string_pretty(&tr.report).map_err(|e| io_err(&file("report.json"), e))?;
    write_file(&file("report.json"), format!("{json}\n").as_bytes())?;
    say(
        out,
        format!(
            "trained {} epochs in {:.1} s on {} threads; report {}",
            tr.epoch,
            tr.report.timings.train_s,
            tr.report.timings.threads,
            file("report.json").display()
        ),
    )?;
    std::fs::remove_file(&ckpt).map_err(|e| io_err(&ckpt, e))?;
    Ok(Outcome::Pass)
}
