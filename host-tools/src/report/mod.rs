//! `tfstl report --out DIR [--quick]`: the paper's experiments, each a figure and a table with
//! the paper's number beside ours, written to `DIR/report.md` with the PNGs beside it.
//!
//! 1. γ ablation ([`ablation`]): controllers trained with γ ∈ {0, 0.35, 0.7, 1.4, 2.8};
//!    robustness of 512 closed-loop TF runs each, and which side of the obstacle they pass;
//! 2. K ablation: K ∈ {0, …, 5} adversarial rounds at γ = 1.4;
//! 3. out of distribution ([`ood`]): all five strategies at `x_cov = 11`;
//! 4. 100 random trials ([`trials`]): success, robustness and per-step compute time of every
//!    strategy with the main controller (default: the shipped paper-size model).
//!
//! `--quick` trains tiny ablation models (seconds) and runs a few trials of each experiment:
//! the whole path, fast enough for CI; its numbers mean nothing.

pub mod ablation;
pub mod models;
pub mod ood;
pub mod trials;

use crate::closed_loop::StrategyKind;
use crate::simulate::{self, RunOptions, Trial, TrialResult};
use crate::task::Task;
use crate::tfw::TfwFile;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Why the report could not be made: one line.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ReportError(pub String);

impl std::fmt::Display for ReportError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ReportError {}

impl From<simulate::SimError> for ReportError {
    fn from(e: simulate::SimError) -> Self {
        ReportError(e.0)
    }
}

impl From<crate::figure::FigureError> for ReportError {
    fn from(e: crate::figure::FigureError) -> Self {
        ReportError(e.0)
    }
}

impl From<crate::tfw::WeightsError> for ReportError {
    fn from(e: crate::tfw::WeightsError) -> Self {
        ReportError(e.0)
    }
}

/// Where the shipped ablation models live, relative to the repository root.
pub const ABLATION_DIR: &str = "weights/ablation";

/// Options of `tfstl report`.
#[derive(Clone, Debug, PartialEq)]
pub struct ReportOptions {
    /// Output folder.
    pub out: PathBuf,
    /// Reduced run (CI).
    pub quick: bool,
    /// Main controller of experiments 3 and 4 (default: the shipped paper-size model; with
    /// `--quick`, or when that is not shipped, the γ = 1.4, K = 5 ablation model).
    pub weights: Option<PathBuf>,
    /// Folder of shipped ablation models (read unless `quick`).
    pub ablation_dir: PathBuf,
    /// Worker threads for training and for the experiments that do not time steps.
    pub threads: usize,
    /// Seed of every experiment's trials.
    pub seed: u64,
}

/// Sizes of the experiments.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sizes {
    /// Closed-loop runs per ablation model (robustness distribution).
    pub ablation_samples: usize,
    /// Trajectories per environment in the ablation trajectory figure.
    pub ablation_paths: usize,
    /// Initial states at `x_cov = 11`.
    pub ood_trials: usize,
    /// Random trials of experiment 4.
    pub trials: usize,
}

impl Sizes {
    /// The paper's sizes, or the quick ones.
    pub fn new(quick: bool) -> Self {
        if quick {
            Sizes {
                ablation_samples: 16,
                ablation_paths: 2,
                ood_trials: 3,
                trials: 3,
            }
        } else {
            Sizes {
                ablation_samples: 512,
                ablation_paths: 8,
                ood_trials: 100,
                trials: 100,
            }
        }
    }
}

/// One experiment's part of `report.md`.
#[derive(Clone, Debug, PartialEq)]
pub struct Section {
    /// Heading.
    pub title: String,
    /// Markdown body (tables, figure links, notes).
    pub body: String,
    /// Figures written.
    pub figures: Vec<PathBuf>,
    /// Wall-clock seconds.
    pub seconds: f64,
}

/// What the report wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct ReportSummary {
    /// `DIR/report.md`.
    pub markdown: PathBuf,
    /// Every figure.
    pub figures: Vec<PathBuf>,
    /// Total seconds.
    pub seconds: f64,
}

/// Runs every strategy of `strategies` on `trials` with the blob at `blob`.
pub fn evaluate(
    blob: &Path,
    task: &Task,
    trials: &[Trial],
    strategies: &[StrategyKind],
    threads: usize,
) -> Result<Vec<TrialResult>, ReportError> {
    let file = TfwFile::read(blob)?;
    simulate::check_task(&file, task)?;
    Ok(simulate::run_trials(
        &file,
        task,
        trials,
        &RunOptions {
            strategies: strategies.to_vec(),
            threads,
            progress: false,
        },
    )?)
}

/// A path relative to `base` for links in the markdown (falls back to the full path).
pub fn link(base: &Path, p: &Path) -> String {
    p.strip_prefix(base)
        .unwrap_or(p)
        .display()
        .to_string()
        .replace('\\', "/")
}

/// `{v:+.3}`, or `–` when not finite.
pub fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v:+.3}")
    } else {
        "–".into()
    }
}

/// Runs the whole report; progress lines go to `log`.
pub fn run(o: &ReportOptions, log: &mut dyn Write) -> Result<ReportSummary, ReportError> {
    let started = Instant::now();
    let load_start = crate::train::report::load_average();
    let sizes = Sizes::new(o.quick);
    let task = Task::coverage();
    std::fs::create_dir_all(&o.out)
        .map_err(|e| ReportError(format!("{}: cannot create: {e}", o.out.display())))?;
    let say = |log: &mut dyn Write, s: String| {
        let _ = writeln!(log, "{s}");
    };
    let threads = o.threads.max(1);
    // Check the main controller before hours of work.
    // Without --weights: the shipped paper-size model, or (quick, or not shipped) the γ = 1.4,
    // K = 5 ablation model.
    let default = simulate::resolve_weights(Path::new(simulate::DEFAULT_WEIGHTS));
    let given = match &o.weights {
        Some(p) => Some(simulate::resolve_weights(p)),
        None if o.quick || !default.exists() => None,
        None => Some(default),
    };
    if let Some(p) = &given {
        let f = TfwFile::read(p)?;
        simulate::check_task(&f, &task)?;
    }
    let work = o.out.join("models");
    let shipped = simulate::resolve_weights(&o.ablation_dir);
    say(log, "γ and K ablations: obtaining models".into());
    let models = ablation::obtain_models(o.quick, &shipped, &work, threads, &mut |m| {
        let how = match m.origin {
            models::Origin::Shipped => "read".to_string(),
            models::Origin::Trained(s) => format!("trained in {s:.1} s"),
        };
        let _ = writeln!(log, "  {} {how}", m.spec.name());
    })?;
    let mut sections = Vec::new();
    // Both ablations run on the same samples.
    let samples = ablation::samples(&task, o, &sizes);
    say(log, "γ ablation".into());
    sections.push(ablation::gamma_section(
        &task, &models, &samples, &sizes, o, threads,
    )?);
    say(log, "K ablation".into());
    sections.push(ablation::k_section(&task, &models, &samples, o, threads)?);
    let main = match given {
        Some(p) => p,
        None => models
            .iter()
            .find(|m| {
                m.spec.gamma == models::GAMMA_DEFAULT && m.spec.rounds == models::ROUNDS_DEFAULT
            })
            .or_else(|| {
                models
                    .iter()
                    .find(|m| m.spec.gamma == models::GAMMA_DEFAULT)
            })
            .map(|m| m.blob.clone())
            .ok_or_else(|| ReportError("no γ = 1.4 model".into()))?,
    };
    say(
        log,
        format!("out of distribution (x_cov = 11) with {}", main.display()),
    );
    sections.push(ood::section(&task, &main, &sizes, o, threads)?);
    say(
        log,
        format!("{} random trials with {}", sizes.trials, main.display()),
    );
    sections.push(trials::section(&task, &main, &sizes, o)?);
    let seconds = started.elapsed().as_secs_f64();
    let load = [load_start, crate::train::report::load_average()];
    let md = markdown(o, &main, &models, &sections, &sizes, seconds, load);
    let path = o.out.join("report.md");
    std::fs::write(&path, md).map_err(|e| ReportError(format!("{}: {e}", path.display())))?;
    Ok(ReportSummary {
        markdown: path,
        figures: sections.iter().flat_map(|s| s.figures.clone()).collect(),
        seconds,
    })
}

fn markdown(
    o: &ReportOptions,
    main: &Path,
    models: &[models::AblationModel],
    sections: &[Section],
    sizes: &Sizes,
    seconds: f64,
    load: [Option<[f64; 3]>; 2],
) -> String {
    use crate::table::Table;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let trained: Vec<&models::AblationModel> = models
        .iter()
        .filter(|m| matches!(m.origin, models::Origin::Trained(_)))
        .collect();
    let mut s = String::new();
    s.push_str("# tfstl: the paper's experiments\n\n");
    s.push_str(&format!(
        "Made by `tfstl report --out {}{}` in {:.0} s on {cores} core(s) ({} worker thread(s) for training and the untimed experiments; step times are measured on one thread).\n\n",
        o.out.display(),
        if o.quick { " --quick" } else { "" },
        seconds,
        o.threads
    ));
    if let [Some(a), Some(b)] = load {
        s.push_str(&format!(
            "Load average (1 min) {:.1} at the start, {:.1} at the end: on a busy machine the wall-clock step times include waiting for a core, the thread CPU times do not.\n\n",
            a[0], b[0]
        ));
    }
    if o.quick {
        s.push_str("**Quick mode**: tiny ablation models trained for a few epochs on a handful of samples, and a few trials per experiment. It exercises the pipeline; its numbers say nothing about the method.\n\n");
    }
    s.push_str(&format!(
        "Main controller (experiments 3 and 4): `{}`. Ablation models (experiments 1 and 2): NH = 32 LSTM with the MLP encoder over `x_cov` (code 16), not the paper's NH = 128 + CNN — ten paper-size trainings do not fit the two cores this report is made on; {} of {} trained by this run{}, the rest read from `{}`. Each model's training config is the `.toml` beside its blob.\n\n",
        main.display(),
        trained.len(),
        models.len(),
        if trained.is_empty() {
            String::new()
        } else {
            format!(
                " into `{}` ({:.0} s of training)",
                link(&o.out, &o.out.join("models")),
                trained
                    .iter()
                    .map(|m| match m.origin {
                        models::Origin::Trained(t) => t,
                        models::Origin::Shipped => 0.0,
                    })
                    .sum::<f64>()
            )
        },
        o.ablation_dir.display()
    ));
    for (i, sec) in sections.iter().enumerate() {
        s.push_str(&format!("## {}. {}\n\n{}\n", i + 1, sec.title, sec.body));
    }
    s.push_str("## Run time\n\n");
    let mut t = Table::new(["experiment", "seconds"]);
    if !trained.is_empty() {
        let train_s: f64 = trained
            .iter()
            .map(|m| match m.origin {
                models::Origin::Trained(t) => t,
                models::Origin::Shipped => 0.0,
            })
            .sum();
        t.push([
            "training the ablation models".to_string(),
            format!("{train_s:.1}"),
        ]);
    }
    for sec in sections {
        t.push([sec.title.clone(), format!("{:.1}", sec.seconds)]);
    }
    t.push(["total".to_string(), format!("{seconds:.1}")]);
    s.push_str(&t.to_markdown());
    s.push_str("\n## Commands\n\n```sh\n");
    s.push_str(&format!(
        "tfstl report --out {}{}\n",
        o.out.display(),
        if o.quick { " --quick" } else { "" }
    ));
    s.push_str(&format!(
        "tfstl simulate --weights {} --seed {}    # experiment 4's trials\n",
        main.display(),
        o.seed
    ));
    s.push_str(&format!(
        "tfstl simulate --weights {} --x-cov 11 --seed {} --trials {}    # experiment 3's draws (its trial 0 starts at the centre)\n",
        main.display(),
        o.seed + ood::SEED_OFFSET,
        sizes.ood_trials + 1
    ));
    s.push_str("```\n");
    s
}
