//! Host latency: the controller's step loop over N closed-loop episodes per strategy,
//! threads pinned to at most `cores` cores, wall-clock time of every `Controller::step`.

use super::{LatencyError, Percentiles};
use crate::task::Task;
use crate::tfw::{HOST_TAPES, lstm_pack, packed};
use serde::Serialize;
use std::fmt::Write as _;
use std::hint::black_box;
use std::path::{Path, PathBuf};

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;
use tfstl::controller::{ControllerState, Strategy};
use tfstl::encoder::{MlpEncoder, MlpEncoderTape, PaperCnn, PaperCnnScratch};
use tfstl::model::{EnvEncoder, Model, NU, NX};
use tfstl::rng::Rng;
use tfstl::weights::{AlignedBlob, BlobEncoder, Header, decode, encoder_kind};
use tfstl_episodes::{Episode, Probe, StepInfo, StrategyName, run_episode};

/// Formula capacity of the host's decoder.
pub const CAP: usize = 32;
/// Signal capacity.
pub const NS: usize = 8;
/// Template-term capacity.
pub const NT: usize = 8;
/// Largest `--samples`.
pub const MAX_SAMPLES: usize = 16;
const T: usize = 55;
const N: usize = T + 1;

/// What to run.
#[derive(Clone, Debug)]
pub struct HostOptions {
    /// The blob.
    pub weights: PathBuf,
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
            "verify-latency host: {} (NH {}, NE {}, {}), {} episodes x {T} steps per strategy, \
             workers pinned to cores {:?}, load on {:?}",
            self.weights,
            self.nh,
            self.ne,
            self.encoder,
            self.episodes,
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

/// `n` random coverage episodes with strategy `s`: environments and initial states drawn as
/// the task does (the same ones for every strategy, given the seed).
pub fn random_episodes(n: usize, s: Strategy, samples: u16, seed: u64) -> Vec<Episode> {
    let task = Task::coverage();
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|i| Episode {
            x_cov: task
                .sample_env(&mut rng)
                .params()
                .first()
                .copied()
                .unwrap_or(0.0),
            x0: task.sample_x0(&mut rng),
            strategy: s,
            samples,
            seed: seed.wrapping_add(1000 + i as u64),
            plant_seed: seed.wrapping_add(2000 + i as u64),
            steps: T as u16,
        })
        .collect()
}

struct Timer {
    start: Instant,
    ns: Vec<f64>,
    max_adapt: u8,
    full: usize,
    n: u8,
}

impl Probe for Timer {
    fn before_step(&mut self, _: u16) {
        self.start = Instant::now();
    }

    fn after_step(&mut self, info: &StepInfo) {
        let dt = self.start.elapsed();
        self.ns.push(dt.as_nanos() as f64);
        let a = info.report.adapt.map_or(0, |a| a.steps);
        self.max_adapt = self.max_adapt.max(a);
        self.full += usize::from(self.n > 0 && a == self.n);
    }
}

type HostState<const NH: usize> =
    ControllerState<NX, NU, NH, T, N, MAX_SAMPLES, NS, CAP, 0, N, HOST_TAPES, HOST_TAPES>;

/// Runs `episodes` on `workers` threads pinned to `cores`; returns the step times in ns.
fn run_all<E, const NH: usize, const NE: usize>(
    model: &Model<'_, E, NH, NE, CAP, NS, NT>,
    input: &(dyn Fn(&Episode) -> Box<E::Input> + Sync),
    scratch: &(dyn Fn() -> Box<E::Scratch> + Sync),
    episodes: &[Episode],
    cores: &[core_affinity::CoreId],
) -> Result<Timer, LatencyError>
where
    E: EnvEncoder<NE> + Sync,
    E::Scratch: Send,
{
    let n = match episodes.first().map(|e| e.strategy) {
        Some(Strategy::TfStar(n)) => n,
        _ => 0,
    };
    let workers = cores.len().max(1).min(episodes.len().max(1));
    let results = std::thread::scope(|s| {
        let handles: Vec<_> = (0..workers)
            .map(|w| {
                let core = cores.get(w).copied();
                // Big stacks: controller states and CNN inputs are built before boxing.
                std::thread::Builder::new()
                    .stack_size(64 << 20)
                    .spawn_scoped(s, move || {
                        if let Some(c) = core {
                            core_affinity::set_for_current(c);
                        }
                        let mut st: Box<HostState<NH>> = Box::new(ControllerState::new());
                        let mut sc = scratch();
                        let mut timer = Timer {
                            start: Instant::now(),
                            ns: Vec::new(),
                            max_adapt: 0,
                            full: 0,
                            n,
                        };
                        for ep in episodes.iter().skip(w).step_by(workers) {
                            let inp = input(ep);
                            run_episode(model, ep, &inp, &mut sc, &mut st, &mut timer)
                                .map_err(|e| e.to_string())?;
                        }
                        Ok::<Timer, String>(timer)
                    })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| match h {
                Ok(h) => h.join().unwrap_or_else(|_| Err("worker panicked".into())),
                Err(e) => Err(format!("cannot start a worker thread: {e}")),
            })
            .collect::<Vec<_>>()
    });
    let mut all = Timer {
        start: Instant::now(),
        ns: Vec::new(),
        max_adapt: 0,
        full: 0,
        n,
    };
    for r in results {
        let t = r.map_err(|e| LatencyError::Weights(format!("episode failed: {e}")))?;
        all.ns.extend(t.ns);
        all.max_adapt = all.max_adapt.max(t.max_adapt);
        all.full += t.full;
    }
    Ok(all)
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

fn measure<E, const NH: usize, const NE: usize>(
    model: &Model<'_, E, NH, NE, CAP, NS, NT>,
    input: &(dyn Fn(&Episode) -> Box<E::Input> + Sync),
    scratch: &(dyn Fn() -> Box<E::Scratch> + Sync),
    opts: &HostOptions,
    report: &mut HostReport,
) -> Result<(), LatencyError>
where
    E: EnvEncoder<NE> + Sync,
    E::Scratch: Send,
{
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
    let samples = opts.samples.unwrap_or(model.config.adapt.samples);
    if samples == 0 || samples as usize > MAX_SAMPLES {
        return Err(LatencyError::Usage(format!(
            "--samples must be 1..={MAX_SAMPLES}, got {samples}"
        )));
    }
    std::thread::scope(|s| {
        if opts.load {
            if rest.is_empty() {
                report
                    .notes
                    .push("--load: no core left outside the workers' cores".into());
            }
            for c in &rest {
                let c = *c;
                let stop = &stop;
                report.load_cores.push(c.id);
                s.spawn(move || {
                    core_affinity::set_for_current(c);
                    spin(stop);
                });
            }
        }
        let out = (|| {
            for &st in &opts.strategies {
                let m = if matches!(st, Strategy::TfStar(_)) {
                    samples
                } else {
                    0
                };
                let eps = random_episodes(opts.episodes, st, m.max(1), opts.seed);
                let t = run_all(model, input, scratch, &eps, &workers)?;
                let mut us: Vec<f64> = t.ns.iter().map(|ns| ns / 1e3).collect();
                let Some(p) = Percentiles::of(&mut us) else {
                    return Err(LatencyError::Usage(
                        "no steps were run (--episodes 0?)".into(),
                    ));
                };
                report.strategies.push(StrategyLatency {
                    strategy: StrategyName(st).to_string(),
                    samples: m,
                    step_us: p,
                    max_adapt: t.max_adapt,
                    full_adapt_steps: t.full,
                });
            }
            Ok(())
        })();
        stop.store(true, Ordering::Relaxed);
        out
    })?;
    report.deadline_ms = opts
        .deadline_s
        .unwrap_or(f64::from(model.config.dynamics.dt))
        * 1e3;
    report.worst_ms = report
        .strategies
        .iter()
        .map(|r| r.step_us.max / 1e3)
        .fold(0.0, f64::max);
    report.pass = report.worst_ms <= report.deadline_ms;
    Ok(())
}

fn mlp<const NH: usize, const NE: usize>(
    blob: &AlignedBlob,
    opts: &HostOptions,
    report: &mut HostReport,
) -> Result<(), LatencyError> {
    let model = decode_as::<MlpEncoder<'_, 1, NE>, NH, NE>(blob, &opts.weights)?;
    let pack = lstm_pack(&model);
    let model = packed(&model, &pack);
    let input = |ep: &Episode| Box::new([ep.x_cov]);
    let scratch = || Box::new(MlpEncoderTape::<NE>::zeros());
    measure(&model, &input, &scratch, opts, report)
}

fn cnn<const NH: usize>(
    blob: &AlignedBlob,
    opts: &HostOptions,
    report: &mut HostReport,
) -> Result<(), LatencyError> {
    let model = decode_as::<PaperCnn<'_>, NH, 64>(blob, &opts.weights)?;
    let pack = lstm_pack(&model);
    let model = packed(&model, &pack);
    report.notes.push(
        "CNN encoder: every episode resets with a blank (all-free) 4x480x480 image; the \
         encoder runs in reset, outside the timed step"
            .into(),
    );
    let input = |_: &Episode| -> Box<[[[f32; 480]; 480]; 4]> {
        let v = vec![[[1.0f32; 480]; 480]; 4].into_boxed_slice();
        v.try_into()
            .unwrap_or_else(|_| unreachable!("four channels"))
    };
    let scratch = || Box::new(PaperCnnScratch::zeros());
    measure(&model, &input, &scratch, opts, report)
}

/// Runs the host measurement.
pub fn run(opts: &HostOptions) -> Result<HostReport, LatencyError> {
    let (blob, header) = read_blob(&opts.weights)?;
    let k = header.key;
    let mut report = HostReport {
        mode: "host",
        weights: opts.weights.display().to_string(),
        nh: k.nh,
        ne: k.code,
        encoder: if k.encoder == encoder_kind::CNN {
            "cnn"
        } else {
            "mlp"
        },
        episodes: opts.episodes,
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
    let unsupported = || {
        LatencyError::Weights(format!(
            "{}: no host build for NH {}, NE {}, encoder {} (supported: MLP with NH 16/32/64/128 \
             and NE 16/32/64 over one environment parameter; the paper CNN with NH 128)",
            opts.weights.display(),
            k.nh,
            k.code,
            report.encoder
        ))
    };
    match (k.encoder, k.env_in, k.nh, k.code) {
        (encoder_kind::MLP, 1, nh, ne) => {
            macro_rules! by_ne {
                ($nh:literal) => {
                    match ne {
                        16 => mlp::<$nh, 16>(&blob, opts, &mut report),
                        32 => mlp::<$nh, 32>(&blob, opts, &mut report),
                        64 => mlp::<$nh, 64>(&blob, opts, &mut report),
                        _ => Err(unsupported()),
                    }
                };
            }
            match nh {
                16 => by_ne!(16),
                32 => by_ne!(32),
                64 => by_ne!(64),
                128 => by_ne!(128),
                _ => Err(unsupported()),
            }
        }
        (encoder_kind::CNN, 4, 128, 64) if k.image == 480 => cnn::<128>(&blob, opts, &mut report),
        _ => Err(unsupported()),
    }?;
    Ok(report)
}

fn decode_as<'a, E: BlobEncoder<'a, NE>, const NH: usize, const NE: usize>(
    blob: &'a AlignedBlob,
    path: &Path,
) -> Result<Model<'a, E, NH, NE, CAP, NS, NT>, LatencyError> {
    decode::<E, NH, NE, CAP, NS, NT>(blob.bytes())
        .map(|d| d.model)
        .map_err(|e| LatencyError::Weights(format!("{}: {e}", path.display())))
}
