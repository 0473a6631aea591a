//! Expert demonstrations: human-like scripted runs, their files, import and plots.
//!
//! The paper's 32 human teleoperation runs were never published, so `tfstl demos generate`
//! drives the task the way a person with a joystick would ([`driver`]), checks that every run
//! satisfies the spec (exact ρ > 0), and writes one CSV per run plus an `index.json`.
//! `tfstl demos import` validates and canonicalises runs recorded elsewhere; `tfstl demos plot`
//! draws them. Training reads a folder with [`load`].
//!
//! # Files (format v1)
//!
//! A demonstration folder holds `demo-000.csv`, `demo-001.csv`, … and `index.json`.
//!
//! Each CSV (UTF-8, `\n` line ends) is:
//!
//! ```text
//! # tfstl-demo v1 task=coverage x_cov=5.2370415 rho=0.41234
//! t,x,y,psi,V,a,delta
//! 0,4.1,-3.2,1.4,0.8,0.35,0.012
//! …
//! 55,5.02,13.1,1.61,0,,
//! ```
//!
//! * line 1, the comment: format and version, the task name, one `NAME=VALUE` per environment
//!   parameter of the task (in `[env].names` order), and `rho=` the exact robustness of the
//!   run (written for people; readers recompute it, and on import it may be left out);
//! * line 2, the header `t,x,y,psi,V,a,delta`: state `[x, y, ψ, V]` and control `[a, δ]`;
//! * one row per state `t = 0 ..= T` (T = 55 for coverage: 56 rows). Row `t` holds `x_t` and
//!   the control `u_t` applied from it, so `x_{t+1} = step(x_t, u_t)` exactly for generated
//!   runs; the last row leaves `a` and `delta` empty.
//!
//! Numbers are `f32` written in Rust's shortest round-trip form (`{}`), so reading a file gives
//! back the same bits. Readers accept blank lines (ignored), spaces around fields and `\r\n`;
//! every other deviation is an error naming the file, the line and what is wrong.
//!
//! `index.json` lists the runs in order — `{"file", "env", "rho", "source"}` per run — with the
//! format, task, environment names, horizon, where the runs came from (seed and count for
//! generated runs, the original paths for imported ones) and the per-component mean and
//! standard deviation of `[x, y, ψ, V, a, δ]` over all samples ([`Standardisation`]).

pub mod csv;
pub mod driver;
pub mod index;
pub mod path;
pub mod plot;

use crate::task::{Env, NU, NX, Task, TaskError};
use std::fmt;
use std::path::Path;
use tfstl::dynamics::Dynamics;
use tfstl::rng::Rng;

/// Names of the six standardised components: state `[x, y, ψ, V]` then control `[a, δ]`.
pub const COMPONENTS: [&str; NX + NU] = ["x", "y", "psi", "V", "a", "delta"];

/// One demonstration: states `x_0 ..= x_T`, controls `u_0 .. u_{T−1}`, its environment and ρ.
#[derive(Clone, Debug, PartialEq)]
pub struct Demo {
    /// The environment it was driven in.
    pub env: Env,
    /// `T + 1` states.
    pub states: Vec<[f32; NX]>,
    /// `T` controls (`controls[t]` applied at `states[t]`).
    pub controls: Vec<[f32; NU]>,
    /// Exact robustness of `states` in `env`.
    pub rho: f32,
}

/// Per-component mean and standard deviation of `[x, y, ψ, V, a, δ]` over all samples of a set
/// of demonstrations (states over all `T + 1` samples, controls over all `T`), accumulated in
/// `f64`; `std` is the population standard deviation (divide by the count). The LSTM reads
/// `(x − mean) / std`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Standardisation {
    /// Means.
    pub mean: [f32; NX + NU],
    /// Standard deviations.
    pub std: [f32; NX + NU],
}

/// Demonstrations in memory, with their standardisation.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoSet {
    /// The runs, in index order.
    pub demos: Vec<Demo>,
    /// Mean and std over all of them.
    pub stats: Standardisation,
}

/// Why demonstrations could not be made, read or written. Displays as one line.
#[derive(Clone, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum DemoError {
    /// A malformed demonstration file: `FILE:LINE: message`.
    Csv {
        /// The file, as named.
        file: String,
        /// 1-based line, where one applies.
        line: Option<usize>,
        /// What is wrong.
        message: String,
    },
    /// A folder or file that cannot be read or written, or a bad `index.json`.
    File {
        /// The path.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// The task.
    Task(TaskError),
    /// The generator found no satisfying run, or cannot drive the task.
    Generate(String),
    /// Drawing failed.
    Plot(String),
}

impl fmt::Display for DemoError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DemoError::Csv {
                file,
                line: Some(l),
                message,
            } => write!(f, "{file}:{l}: {message}"),
            DemoError::Csv {
                file,
                line: None,
                message,
            } => write!(f, "{file}: {message}"),
            DemoError::File { path, message } => write!(f, "{path}: {message}"),
            DemoError::Task(e) => write!(f, "{e}"),
            DemoError::Generate(m) => write!(f, "generate: {m}"),
            DemoError::Plot(m) => write!(f, "plot: {m}"),
        }
    }
}

impl std::error::Error for DemoError {}

impl From<TaskError> for DemoError {
    fn from(e: TaskError) -> Self {
        DemoError::Task(e)
    }
}

/// How `generate` draws runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GenerateOptions {
    /// The scripted driver's version.
    pub driver: driver::DriverVersion,
    /// Number of demonstrations.
    pub count: usize,
    /// Seed: the same seed gives the same runs (and byte-identical files).
    pub seed: u64,
    /// Driving styles tried from one initial state before a new initial state is drawn.
    pub styles_per_start: usize,
    /// Driving styles tried per demonstration in all before giving up.
    pub max_attempts: usize,
}

impl Default for GenerateOptions {
    fn default() -> Self {
        GenerateOptions {
            driver: driver::DriverVersion::default(),
            count: 32,
            seed: 0,
            styles_per_start: 16,
            max_attempts: 256,
        }
    }
}

/// Generated demonstrations and what it took to get each.
#[derive(Clone, Debug, PartialEq)]
pub struct Generated {
    /// The runs.
    pub demos: Vec<Demo>,
    /// Per run: driving styles tried (1 = the first one was accepted).
    pub tries: Vec<usize>,
    /// Per run: initial states drawn (1 = the first one).
    pub starts: Vec<usize>,
}

/// The seed of demonstration `i`'s own stream, so demonstration `i` does not depend on how
/// many tries the ones before it needed (and `--count 40` extends `--count 32`).
fn demo_seed(seed: u64, i: usize) -> u64 {
    seed ^ (i as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15)
}

/// Generates `opts.count` human-like demonstrations of `task` (which needs a `[driver]`).
///
/// Demonstration `i` draws, from its own seeded stream, an environment (the task's sampling)
/// and an initial state (the initial set), then driving styles until a run is accepted: it
/// satisfies the spec (exact ρ > 0) and passes the avoid disc on the natural side. Like a
/// person who restarts a botched trial, after `opts.styles_per_start` rejected styles it
/// draws a new initial state (the environment stays); after `opts.max_attempts` styles in all
/// it fails with a message naming the case.
pub fn generate(task: &Task, opts: &GenerateOptions) -> Result<Generated, DemoError> {
    let roles = *task.driver().ok_or_else(|| {
        DemoError::Generate(format!(
            "task `{}` has no [driver] section (which regions to cover, avoid, stop in)",
            task.name()
        ))
    })?;
    let per_start = opts.styles_per_start.max(1);
    let mut out = Generated {
        demos: Vec::with_capacity(opts.count),
        tries: Vec::with_capacity(opts.count),
        starts: Vec::with_capacity(opts.count),
    };
    for i in 0..opts.count {
        let mut rng = Rng::new(demo_seed(opts.seed, i));
        let env = task.sample_env(&mut rng);
        let scene = driver::Scene::new(task, &roles, &env).map_err(|e| DemoError::Generate(e.0))?;
        let side = scene.natural_side();
        let mut x0 = task.sample_x0(&mut rng);
        let mut starts = 1;
        let mut best = f32::NEG_INFINITY;
        let mut found = None;
        for attempt in 0..opts.max_attempts {
            if attempt > 0 && attempt.is_multiple_of(per_start) {
                x0 = task.sample_x0(&mut rng);
                starts += 1;
            }
            let style = driver::Style::sample(&mut rng, opts.driver);
            let run = driver::drive(task, &roles, &env, x0, &style, &mut rng)
                .map_err(|e| DemoError::Generate(e.0))?;
            let rho = task.robustness(&env, &run.states)?;
            if rho > 0.0 && scene.passed_side(&run.states) == Some(side) {
                found = Some((
                    Demo {
                        env: env.clone(),
                        states: run.states,
                        controls: run.controls,
                        rho,
                    },
                    attempt + 1,
                ));
                break;
            }
            best = best.max(rho);
        }
        let (demo, tries) = found.ok_or_else(|| {
            DemoError::Generate(format!(
                "demonstration {i}: no accepted run in {} tries from {starts} initial states \
                 (environment {:?}, best rho {best})",
                opts.max_attempts,
                env.params()
            ))
        })?;
        out.demos.push(demo);
        out.tries.push(tries);
        out.starts.push(starts);
    }
    Ok(out)
}

/// Largest `|x_{t+1} − step(x_t, u_t)|` over a run (0 for generated runs).
pub fn model_residual(task: &Task, d: &Demo) -> f32 {
    let bike = task.dynamics();
    let mut worst = 0.0f32;
    for (t, u) in d.controls.iter().enumerate() {
        let next = bike.step(&d.states[t], u);
        for i in 0..NX {
            let e = (next[i] - d.states[t + 1][i]).abs();
            if e > worst || e.is_nan() {
                worst = e;
            }
        }
    }
    worst
}

/// Mean and population standard deviation of `[x, y, ψ, V, a, δ]` over all samples.
pub fn stats(demos: &[Demo]) -> Standardisation {
    let mut sum = [0.0f64; NX + NU];
    let mut sq = [0.0f64; NX + NU];
    let mut n = [0usize; NX + NU];
    for d in demos {
        for s in &d.states {
            for i in 0..NX {
                let v = s[i] as f64;
                sum[i] += v;
                sq[i] += v * v;
                n[i] += 1;
            }
        }
        for u in &d.controls {
            for j in 0..NU {
                let v = u[j] as f64;
                sum[NX + j] += v;
                sq[NX + j] += v * v;
                n[NX + j] += 1;
            }
        }
    }
    let mut mean = [0.0f32; NX + NU];
    let mut std = [0.0f32; NX + NU];
    for i in 0..NX + NU {
        if n[i] > 0 {
            let m = sum[i] / n[i] as f64;
            mean[i] = m as f32;
            std[i] = (sq[i] / n[i] as f64 - m * m).max(0.0).sqrt() as f32;
        }
    }
    Standardisation { mean, std }
}

/// Reads a demonstration folder (its `index.json` and every file it lists) for `task`,
/// recomputing each run's ρ; returns the runs and their standardisation.
pub fn load(dir: &Path, task: &Task) -> Result<DemoSet, DemoError> {
    let demos = index::read_dir(dir, task)?;
    let stats = stats(&demos);
    Ok(DemoSet { demos, stats })
}
