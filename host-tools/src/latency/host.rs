//! Host latency: the controller's step loop over N closed-loop episodes per strategy,
//! threads pinned to at most `cores` cores, wall-clock time of every `Controller::step`.

use super::{LatencyError, Percentiles};
use crate::closed_loop::{Probe, Start, StrategyKind, WORKER_STACK, check_samples};
use crate::registry::{
    EncoderInput, HorizonVisitor, HostModel, HostView, ModelVisitor, with_horizon, with_model,
};
use crate::task::Task;
use crate::tfw::{EncoderShape, TfwFile};
use serde::Serialize;
use std::fmt::Write as _;
use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;
use tfstl::controller::Strategy;
use tfstl::dynamics::Dynamics;
use tfstl::model::{NU, NX};
use tfstl::rng::Rng;
use tfstl::weights::{AlignedBlob, Header};
use tfstl_episodes::StrategyName;

/// What to run.
#[derive(Clone, Debug)]
pub struct HostOptions {
    /// The blob.
    pub weights: PathBuf,
    /// The task the episodes' environments and initial states are drawn from.
    pub task: String,
    /// Episodes per strategy.
    pub episodes: usize,
    /// Strategies.
    pub strategies: Vec<Strategy>,
    /// Disturbance samples `M` for TF* (default: the blob's).
    pub samples: Option<u16>,
    /// Most cores (and worker threads) to use.
    pub cores: usize,
    /// Keep the cores not used by workers busy.
    pub load: bool,
    /// Deadline in seconds (default: the blob's control period Δt).
    pub deadline_s: Option<f64>,
    /// Seed of the episodes (environments, initial states, disturbances).
    pub seed: u64,
}

/// Latency of one strategy.
#[derive(Clone, Debug, Serialize)]
pub struct StrategyLatency {
    /// `tf`, `tfstar3`, …
    pub strategy: String,
    /// `M` (TF* only; 0 otherwise).
    pub samples: u16,
    /// Step times in µs.
    pub step_us: Percentiles,
    /// Most adaptation steps at one control step.
    pub max_adapt: u8,
    /// Control steps that took every allowed adaptation step (the worst case).
    pub full_adapt_steps: usize,
}

/// The host report.
#[derive(Clone, Debug, Serialize)]
pub struct HostReport {
    /// `host`.
    pub mode: &'static str,
    /// The blob.
    pub weights: String,
    /// Hidden size.
    pub nh: u16,
    /// Code size.
    pub ne: u16,
    /// `mlp` or `cnn`.
    pub encoder: &'static str,
    /// Episodes per strategy.
    pub episodes: usize,
    /// Steps per episode (the blob's horizon).
    pub steps: usize,
    /// Cores the workers were pinned to.
    pub cores: Vec<usize>,
    /// Cores kept busy by `--load`.
    pub load_cores: Vec<usize>,
    /// Deadline in ms.
    pub deadline_ms: f64,
    /// Per strategy.
    pub strategies: Vec<StrategyLatency>,
    /// Largest step time over all strategies, ms.
    pub worst_ms: f64,
    /// Worst ≤ deadline.
    pub pass: bool,
    /// Remarks (e.g. the CNN's blank image).
    pub notes: Vec<String>,
}

impl HostReport {
    /// Human-readable table.
    pub fn render(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "verify-latency host: {} (NH {}, NE {}, {}), {} episodes x {} steps per strategy, \
             workers pinned to cores {:?}, load on {:?}",
            self.weights,
            self.nh,
            self.ne,
            self.encoder,
            self.episodes,
            self.steps,
            self.cores,
            self.load_cores
        );
        for n in &self.notes {
            let _ = writeln!(s, "note: {n}");
        }
        let _ = writeln!(
            s,
            "{:<10} {:>3} {:>7} {:>10} {:>10} {:>10} {:>10} {:>9}",
            "strategy", "M", "steps", "p50 us", "p99 us", "p99.9 us", "max us", "max adapt"
        );
        for r in &self.strategies {
            let _ = writeln!(
                s,
                "{:<10} {:>3} {:>7} {:>10.1} {:>10.1} {:>10.1} {:>10.1} {:>9}",
                r.strategy,
                r.samples,
                r.step_us.n,
                r.step_us.p50,
                r.step_us.p99,
                r.step_us.p999,
                r.step_us.max,
                r.max_adapt
            );
        }
        let _ = writeln!(
            s,
            "deadline {:.3} ms: {} (worst step {:.3} ms)",
            self.deadline_ms,
            if self.pass { "PASS" } else { "FAIL" },
            self.worst_ms
        );
        s
    }
}

/// Reads a blob into aligned memory.
pub fn read_blob(path: &Path) -> Result<(AlignedBlob, Header), LatencyError> {
    let bytes = std::fs::read(path)
        .map_err(|e| LatencyError::Io(format!("reading {}", path.display()), e))?;
    let header = Header::parse(&bytes)
        .map_err(|e| LatencyError::Weights(format!("{}: {e}", path.display())))?;
    Ok((AlignedBlob::new(&bytes), header))
}

/// One timed episode: what [`tfstl_episodes::run_episode`] runs on the firmware, drawn at
/// random.
#[derive(Clone, Debug, PartialEq)]
pub struct Episode {
    /// Environment parameters.
    pub env: Vec<f32>,
    /// Initial state.
    pub x0: [f32; NX],
    /// Seed of the controller's disturbance samples.
    pub seed: u64,
    /// Seed of the plant's disturbance.
    pub plant_seed: u64,
}

/// `n` random episodes of `task`: environments and initial states drawn as the task does, one
/// stream for all (the same episodes for every strategy, given the seed).
pub fn random_episodes(task: &Task, n: usize, seed: u64) -> Vec<Episode> {
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|i| Episode {
            env: task.sample_env(&mut rng).params().to_vec(),
            x0: task.sample_x0(&mut rng),
            seed: seed.wrapping_add(1000 + i as u64),
            plant_seed: seed.wrapping_add(2000 + i as u64),
        })
        .collect()
}

/// The plant disturbance of `steps` steps from `seed`: per step `σ ⊙ N(0, I)`, `a` then `δ`
/// (the firmware's order).
fn plant_noise(std: [f32; NU], seed: u64, steps: usize) -> Vec<[f32; NU]> {
    let mut rng = Rng::new(seed);
    (0..steps)
        .map(|_| core::array::from_fn(|i| std[i] * rng.gaussian()))
        .collect()
}

/// Wall-clock time of every step call, and how hard TF* adapted.
struct Timer {
    start: Option<Instant>,
    ns: Vec<f64>,
    max_adapt: u8,
    full: usize,
    n: u8,
}

impl Timer {
    fn new(n: u8) -> Self {
        Timer {
            start: None,
            ns: Vec::new(),
            max_adapt: 0,
            full: 0,
            n,
        }
    }

    fn merge(&mut self, t: Timer) {
        self.ns.extend(t.ns);
        self.max_adapt = self.max_adapt.max(t.max_adapt);
        self.full += t.full;
    }
}

impl Probe for Timer {
    fn before_step(&mut self) {
        self.start = Some(Instant::now());
    }

    fn after_step(&mut self, adapt_steps: u8, _: bool) {
        if let Some(t) = self.start.take() {
            self.ns.push(t.elapsed().as_nanos() as f64);
        }
        self.max_adapt = self.max_adapt.max(adapt_steps);
        self.full += usize::from(self.n > 0 && adapt_steps == self.n);
    }
}

fn spin(stop: &AtomicBool) {
    let mut x = 1.0f64;
    while !stop.load(Ordering::Relaxed) {
        for _ in 0..1000 {
            x = black_box(x * 1.000_000_1 + 1e-9);
        }
    }
    black_box(x);
}

/// What every worker shares.
struct Ctx<'a> {
    opts: &'a HostOptions,
    task: &'a Task,
    encoder: EncoderShape,
    workers: &'a [core_affinity::CoreId],
    report: &'a mut HostReport,
}

struct Measure<'a>(Ctx<'a>);

impl ModelVisitor for Measure<'_> {
    type Output = Result<(), LatencyError>;

    fn visit<V: HostView<NE>, const NE: usize, const NH: usize>(
        self,
        model: &HostModel<'_, V, NH, NE>,
    ) -> Self::Output {
        let h = model.config.horizon as usize;
        with_horizon(h, Loop { model, ctx: self.0 }).map_err(|e| LatencyError::Weights(e.0))?
    }
}

struct Loop<'m, 'a, 'c, V, const NH: usize, const NE: usize> {
    model: &'m HostModel<'a, V, NH, NE>,
    ctx: Ctx<'c>,
}

impl<V: HostView<NE>, const NH: usize, const NE: usize> HorizonVisitor
    for Loop<'_, '_, '_, V, NH, NE>
{
    type Output = Result<(), LatencyError>;

    fn run<const T: usize, const N: usize>(self) -> Self::Output {
        let model = self.model;
        let ctx = self.ctx;
        let opts = ctx.opts;
        let samples = opts.samples.unwrap_or(model.config.adapt.samples);
        if samples == 0 {
            return Err(LatencyError::Usage("--samples must be at least 1".into()));
        }
        check_samples(samples).map_err(LatencyError::Usage)?;
        ctx.report.steps = T;
        let eps = random_episodes(ctx.task, opts.episodes, opts.seed);
        let std = model.config.dynamics.disturbance_std();
        let noise: Vec<Vec<[f32; NU]>> = eps
            .iter()
            .map(|e| plant_noise(std, e.plant_seed, T))
            .collect();
        let inputs: Vec<EncoderInput> = eps
            .iter()
            .map(|e| blank_or_params(&ctx.encoder, &e.env))
            .collect();
        for &st in &opts.strategies {
            let m = if matches!(st, Strategy::TfStar(_)) {
                samples
            } else {
                0
            };
            let n = match st {
                Strategy::TfStar(n) => n,
                _ => 0,
            };
            let workers = ctx.workers.len().max(1).min(eps.len().max(1));
            let results: Vec<Result<Timer, String>> = std::thread::scope(|s| {
                let handles: Vec<_> = (0..workers)
                    .map(|w| {
                        let core = ctx.workers.get(w).copied();
                        let (eps, noise, inputs) = (&eps, &noise, &inputs);
                        std::thread::Builder::new()
                            .stack_size(WORKER_STACK)
                            .spawn_scoped(s, move || {
                                if let Some(c) = core {
                                    core_affinity::set_for_current(c);
                                }
                                let mut timer = Timer::new(n);
                                let mut scratch = V::scratch();
                                for i in (w..eps.len()).step_by(workers) {
                                    let ep = &eps[i];
                                    let input = V::input(&inputs[i])?;
                                    let start =
                                        Start::new(model, &ep.env, &input, ep.x0, &mut scratch)
                                            .map_err(|e| format!("reset: {e}"))?;
                                    start.run::<T, N>(
                                        StrategyKind::Runtime(st),
                                        Some(m.max(1)),
                                        &noise[i],
                                        ep.seed,
                                        &mut timer,
                                    )?;
                                }
                                Ok(timer)
                            })
                    })
                    .collect();
                handles
                    .into_iter()
                    .map(|h| match h {
                        Ok(h) => h.join().unwrap_or_else(|_| Err("worker panicked".into())),
                        Err(e) => Err(format!("cannot start a worker thread: {e}")),
                    })
                    .collect()
            });
            let mut all = Timer::new(n);
            for r in results {
                all.merge(r.map_err(|e| LatencyError::Weights(format!("episode failed: {e}")))?);
            }
            let mut us: Vec<f64> = all.ns.iter().map(|ns| ns / 1e3).collect();
            let Some(p) = Percentiles::of(&mut us) else {
                return Err(LatencyError::Usage(
                    "no steps were run (--episodes 0?)".into(),
                ));
            };
            ctx.report.strategies.push(StrategyLatency {
                strategy: StrategyName(st).to_string(),
                samples: m,
                step_us: p,
                max_adapt: all.max_adapt,
                full_adapt_steps: all.full,
            });
        }
        ctx.report.deadline_ms = opts
            .deadline_s
            .unwrap_or(f64::from(model.config.dynamics.dt))
            * 1e3;
        Ok(())
    }
}

/// The encoder's input for an episode: the environment parameters for the MLP; for the CNN a
/// blank image (every pixel free), since the encoder runs in reset, outside the timed step.
fn blank_or_params(encoder: &EncoderShape, env: &[f32]) -> EncoderInput {
    match *encoder {
        EncoderShape::Mlp { .. } => EncoderInput::Params(env.to_vec()),
        EncoderShape::Cnn { channels, side, .. } => EncoderInput::Image {
            channels,
            data: vec![1.0; channels * side * side],
        },
    }
}

/// Runs the host measurement.
pub fn run(opts: &HostOptions) -> Result<HostReport, LatencyError> {
    let (_, header) = read_blob(&opts.weights)?;
    let k = header.key;
    let file = TfwFile::read(&opts.weights).map_err(|e| LatencyError::Weights(e.0))?;
    let task = Task::load(&opts.task).map_err(|e| LatencyError::Usage(format!("--task: {e}")))?;
    let mut report = HostReport {
        mode: "host",
        weights: opts.weights.display().to_string(),
        nh: k.nh,
        ne: k.code,
        encoder: match file.shape.encoder {
            EncoderShape::Cnn { .. } => "cnn",
            EncoderShape::Mlp { .. } => "mlp",
        },
        episodes: opts.episodes,
        steps: file.config.horizon as usize,
        cores: Vec::new(),
        load_cores: Vec::new(),
        deadline_ms: 0.0,
        strategies: Vec::new(),
        worst_ms: 0.0,
        pass: false,
        notes: Vec::new(),
    };
    if opts.episodes == 0 {
        return Err(LatencyError::Usage("--episodes must be at least 1".into()));
    }
    if let EncoderShape::Cnn { channels, side, .. } = file.shape.encoder {
        report.notes.push(format!(
            "CNN encoder: every episode resets with a blank (all-free) {channels}x{side}x{side} \
             image; the encoder runs in reset, outside the timed step"
        ));
    }
    let ids = core_affinity::get_core_ids().unwrap_or_default();
    let workers: Vec<_> = ids.iter().copied().take(opts.cores.max(1)).collect();
    let rest: Vec<_> = ids.iter().copied().skip(workers.len()).collect();
    report.cores = workers.iter().map(|c| c.id).collect();
    if workers.is_empty() {
        report
            .notes
            .push("could not read the CPU set: threads are not pinned".into());
    }
    let stop = AtomicBool::new(false);
    let mut load_cores = Vec::new();
    if opts.load && rest.is_empty() {
        report
            .notes
            .push("--load: no core left outside the workers' cores".into());
    }
    std::thread::scope(|s| {
        if opts.load {
            for c in &rest {
                let c = *c;
                let stop = &stop;
                load_cores.push(c.id);
                s.spawn(move || {
                    core_affinity::set_for_current(c);
                    spin(stop);
                });
            }
        }
        let ctx = Ctx {
            opts,
            task: &task,
            encoder: file.shape.encoder,
            workers: &workers,
            report: &mut report,
        };
        let out = with_model(&file, Measure(ctx));
        stop.store(true, Ordering::Relaxed);
        out
    })
    .map_err(|e| LatencyError::Weights(format!("{}: {}", opts.weights.display(), e.0)))??;
    report.load_cores = load_cores;
    report.worst_ms = report
        .strategies
        .iter()
        .map(|r| r.step_us.max / 1e3)
        .fold(0.0, f64::max);
    report.pass = report.worst_ms <= report.deadline_ms;
    Ok(report)
}
