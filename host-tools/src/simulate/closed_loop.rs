//! The typed closed loop: decode the blob at its const generics, then per trial (in parallel
//! over trials) encode the environment once and run every strategy on the plant.

use super::baseline::{Baseline, BaselineState, baseline_options};
use super::{Run, RunOptions, SimError, StrategyKind, Trial, TrialResult};
use crate::task::{Task, planes};
use crate::tfw::dispatch::{
    CNN_C, CNN_C1, HorizonVisitor, HostCnn, ModelVisitor, dispatch, with_horizon,
};
use crate::tfw::{HOST_CAP, HOST_NS, HOST_NT, HostState, TfwFile, lstm_pack, packed};
use cpu_time::ThreadTime;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use std::time::Instant;
use tfstl::controller::Strategy;
use tfstl::dynamics::Dynamics;
use tfstl::encoder::{CnnScratch, InitStateTape, MlpEncoder, MlpEncoderTape};
use tfstl::model::{EnvEncoder, Model, NU, NX};
use tfstl::nn::LstmState;
use tfstl::robustness::{TrajectoryBuffers, robustness};
use tfstl::rollout::Rollout;
use tfstl::stl::{Mode, SignalSet};
use tfstl::weights::{AlignedBlob, decode};
use tfstl_episodes::Fnv1a;

/// Disturbance samples a controller state holds; a blob asking for more is rejected.
pub const MAX_SAMPLES: usize = 64;
/// Stack of each worker thread (the controller state is built on the stack before boxing).
const WORKER_STACK: usize = 32 << 20;

type HostModel<'a, E, const NH: usize, const NE: usize> =
    Model<'a, E, NH, NE, HOST_CAP, HOST_NS, HOST_NT>;

struct Ctx<'a> {
    task: &'a Task,
    trials: &'a [Trial],
    strategies: &'a [StrategyKind],
    pool: &'a rayon::ThreadPool,
    bar: &'a ProgressBar,
}

pub(super) fn run(
    file: &TfwFile,
    task: &Task,
    trials: &[Trial],
    opts: &RunOptions,
) -> Result<Vec<TrialResult>, SimError> {
    if opts.strategies.is_empty() {
        return Err(SimError("no strategies to run".into()));
    }
    if file.config.adapt.samples as usize > MAX_SAMPLES {
        return Err(SimError(format!(
            "the blob asks for {} adaptation samples, this build holds at most {MAX_SAMPLES}",
            file.config.adapt.samples
        )));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads.max(1))
        .stack_size(WORKER_STACK)
        .build()
        .map_err(|e| SimError(format!("cannot start worker threads: {e}")))?;
    let total = (trials.len() * opts.strategies.len()) as u64;
    let bar = if opts.progress {
        ProgressBar::new(total)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} episodes, eta {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    let blob = AlignedBlob::new(&file.bytes);
    let ctx = Ctx {
        task,
        trials,
        strategies: &opts.strategies,
        pool: &pool,
        bar: &bar,
    };
    let out = dispatch(
        &file.shape,
        V {
            blob: blob.bytes(),
            ctx: &ctx,
        },
    )?
    .map_err(SimError);
    bar.finish_and_clear();
    out
}

type Out = Result<Vec<TrialResult>, String>;

struct V<'a> {
    blob: &'a [u8],
    ctx: &'a Ctx<'a>,
}

impl ModelVisitor for V<'_> {
    type Output = Out;

    fn mlp<const NP: usize, const NE: usize, const NH: usize>(self) -> Out {
        let d = decode::<MlpEncoder<NP, NE>, NH, NE, HOST_CAP, HOST_NS, HOST_NT>(self.blob)
            .map_err(|e| e.to_string())?;
        let task = self.ctx.task;
        let input = |t: &Trial| -> Result<Box<[f32; NP]>, String> {
            let p = task.env_params(&t.env);
            let a: [f32; NP] = p[..].try_into().map_err(|_| {
                format!(
                    "the blob's MLP encoder reads {NP} parameters, the environment has {}",
                    p.len()
                )
            })?;
            Ok(Box::new(a))
        };
        let scratch = || Box::new(MlpEncoderTape::<NE>::zeros());
        let pack = lstm_pack(&d.model);
        run_model(&packed(&d.model, &pack), &input, &scratch, self.ctx)
    }

    fn cnn<
        const S: usize,
        const S1: usize,
        const SP: usize,
        const S2: usize,
        const NE: usize,
        const NH: usize,
    >(
        self,
    ) -> Out {
        let d = decode::<HostCnn<S, S1, SP, S2, NE>, NH, NE, HOST_CAP, HOST_NS, HOST_NT>(self.blob)
            .map_err(|e| e.to_string())?;
        let task = self.ctx.task;
        let input = |t: &Trial| -> Result<Box<[[[f32; S]; S]; CNN_C]>, String> {
            let img = task.render(&t.env, S).map_err(|e| e.to_string())?;
            if img.channels != CNN_C {
                return Err(format!(
                    "the task renders {} image channels, the blob's CNN reads {CNN_C}",
                    img.channels
                ));
            }
            planes::<_, CNN_C, S>(&img.data, f32::from).ok_or_else(|| "image planes".to_string())
        };
        let scratch = || Box::new(CnnScratch::<CNN_C1, S1, SP>::zeros());
        let pack = lstm_pack(&d.model);
        run_model(&packed(&d.model, &pack), &input, &scratch, self.ctx)
    }
}

fn run_model<E, const NH: usize, const NE: usize>(
    model: &HostModel<'_, E, NH, NE>,
    input: &(dyn Fn(&Trial) -> Result<Box<E::Input>, String> + Sync),
    scratch: &(dyn Fn() -> Box<E::Scratch> + Sync),
    ctx: &Ctx<'_>,
) -> Out
where
    E: EnvEncoder<NE> + Sync,
{
    let l = Loop {
        model,
        input,
        scratch,
        ctx,
    };
    with_horizon(model.config.horizon as usize, l).map_err(|e| e.0)?
}

struct Loop<'m, 'a, E: EnvEncoder<NE>, const NH: usize, const NE: usize> {
    model: &'m HostModel<'a, E, NH, NE>,
    input: &'m (dyn Fn(&Trial) -> Result<Box<E::Input>, String> + Sync),
    scratch: &'m (dyn Fn() -> Box<E::Scratch> + Sync),
    ctx: &'m Ctx<'m>,
}

impl<E: EnvEncoder<NE> + Sync, const NH: usize, const NE: usize> HorizonVisitor
    for Loop<'_, '_, E, NH, NE>
{
    type Output = Out;

    fn run<const T: usize, const N: usize>(self) -> Out {
        let ctx = self.ctx;
        ctx.pool.install(|| {
            ctx.trials
                .par_iter()
                .map(|trial| {
                    if trial.w.len() != T {
                        return Err(format!(
                            "trial {} has {} disturbance steps, the horizon is {T}",
                            trial.index,
                            trial.w.len()
                        ));
                    }
                    let inp = (self.input)(trial)?;
                    let mut sc = (self.scratch)();
                    let e = Episode::<E, NH, NE>::start(self.model, trial, &inp, &mut sc)?;
                    let mut runs = Vec::with_capacity(ctx.strategies.len());
                    for &s in ctx.strategies {
                        let run = match s {
                            StrategyKind::Runtime(st) => e.runtime::<T, N>(st),
                            StrategyKind::Baseline => e.baseline::<T, N>(),
                        }
                        .map_err(|m| format!("trial {}, {}: {m}", trial.index, s.name()))?;
                        runs.push(run);
                        ctx.bar.inc(1);
                    }
                    Ok(TrialResult {
                        trial: trial.clone(),
                        runs,
                    })
                })
                .collect()
        })
    }
}

/// One trial with its encoder output, ready to run strategies.
struct Episode<'m, 'a, E, const NH: usize, const NE: usize> {
    model: &'m HostModel<'a, E, NH, NE>,
    trial: &'m Trial,
    init: LstmState<NH>,
    signals: SignalSet<HOST_NS>,
}

/// Wall-clock and thread-CPU time around one step call.
struct Clock {
    cpu: Option<ThreadTime>,
    wall: Instant,
}

impl Clock {
    fn start() -> Clock {
        let cpu = ThreadTime::try_now().ok();
        Clock {
            cpu,
            wall: Instant::now(),
        }
    }

    /// `(wall, cpu)` nanoseconds (cpu 0 where the platform has no thread clock).
    fn stop(self) -> (u64, u64) {
        let wall = self.wall.elapsed().as_nanos() as u64;
        let cpu = self
            .cpu
            .and_then(|c| c.try_elapsed().ok())
            .map_or(0, |d| d.as_nanos() as u64);
        (wall, cpu)
    }
}

/// Records one episode: states, controls, step times, hash.
struct Recorder {
    states: Vec<[f32; NX]>,
    controls: Vec<[f32; NU]>,
    step_ns: Vec<u64>,
    step_cpu_ns: Vec<u64>,
    adapted: usize,
    hash: Fnv1a,
}

impl Recorder {
    fn new(x0: [f32; NX], steps: usize) -> Self {
        let mut hash = Fnv1a::new();
        hash.f32s(&x0);
        let mut states = Vec::with_capacity(steps + 1);
        states.push(x0);
        Recorder {
            states,
            controls: Vec::with_capacity(steps),
            step_ns: Vec::with_capacity(steps),
            step_cpu_ns: Vec::with_capacity(steps),
            adapted: 0,
            hash,
        }
    }

    fn record(&mut self, u: [f32; NU], (ns, cpu): (u64, u64), adapted: bool, next: [f32; NX]) {
        self.hash.f32s(&u);
        self.hash.f32s(&next);
        self.controls.push(u);
        self.step_ns.push(ns);
        self.step_cpu_ns.push(cpu);
        self.adapted += usize::from(adapted);
        self.states.push(next);
    }
}

impl<'m, 'a, E: EnvEncoder<NE>, const NH: usize, const NE: usize> Episode<'m, 'a, E, NH, NE> {
    fn start(
        model: &'m HostModel<'a, E, NH, NE>,
        trial: &'m Trial,
        input: &E::Input,
        scratch: &mut E::Scratch,
    ) -> Result<Self, String> {
        let at = |m: String| format!("trial {}: {m}", trial.index);
        model
            .config
            .dynamics
            .check_state(&trial.x0)
            .map_err(|e| at(format!("initial state: {e}")))?;
        let mut signals = SignalSet::new();
        model
            .signals(trial.env.params(), &mut signals)
            .map_err(|e| at(format!("environment: {e}")))?;
        let mut tape = InitStateTape::zeros();
        let mut init = LstmState::zeros();
        model.initial_state(input, &trial.x0, scratch, &mut tape, &mut init);
        if init.h.iter().chain(init.c.iter()).any(|v| !v.is_finite()) {
            return Err(at("the encoder produced a non-finite initial state".into()));
        }
        Ok(Episode {
            model,
            trial,
            init,
            signals,
        })
    }

    fn finish<const N: usize>(&self, strategy: StrategyKind, r: Recorder) -> Result<Run, String> {
        let mut buf: Box<TrajectoryBuffers<NX, N, HOST_NS, HOST_CAP>> =
            Box::new(TrajectoryBuffers::new());
        let rho = robustness(
            &self.model.config.formula,
            &self.signals,
            &r.states,
            &[],
            Mode::Exact,
            &mut buf,
        )
        .map_err(|e| format!("robustness: {e}"))?;
        Ok(Run {
            strategy,
            rho,
            states: r.states,
            controls: r.controls,
            step_ns: r.step_ns,
            step_cpu_ns: r.step_cpu_ns,
            adapted_steps: r.adapted,
            hash: r.hash.finish(),
        })
    }

    fn runtime<const T: usize, const N: usize>(&self, strategy: Strategy) -> Result<Run, String> {
        let model = self.model;
        let ctl = model.controller(strategy);
        let mut st: Box<HostState<NH, T, N, MAX_SAMPLES>> = Box::new(HostState::new());
        ctl.reset(&mut st, &self.init, &self.signals, self.trial.seed);
        let bike = &model.config.dynamics;
        let mut rec = Recorder::new(self.trial.x0, T);
        let mut x = self.trial.x0;
        for t in 0..T {
            let clock = Clock::start();
            let step = ctl.step(&mut st, &x);
            let ns = clock.stop();
            let (u, report) = step.map_err(|e| format!("step {t}: {e}"))?;
            x = bike.step(&x, &bike.actuate(&u, &self.trial.w[t]));
            let adapted = report.adapt.is_some_and(|a| a.steps > 0);
            rec.record(u, ns, adapted, x);
        }
        self.finish::<N>(StrategyKind::Runtime(strategy), rec)
    }

    fn baseline<const T: usize, const N: usize>(&self) -> Result<Run, String> {
        let model = self.model;
        let bike = &model.config.dynamics;
        let b = Baseline {
            rollout: Rollout {
                policy: &model.policy,
                dynamics: bike,
            },
            formula: &model.config.formula,
            signals: &self.signals,
            options: baseline_options(),
        };
        let mut st: BaselineState<NH, T, N, HOST_NS, HOST_CAP> = BaselineState::new();
        b.reset(&mut st, &self.init);
        let mut rec = Recorder::new(self.trial.x0, T);
        let mut x = self.trial.x0;
        for t in 0..T {
            let clock = Clock::start();
            let step = b.step(&mut st, &x);
            let ns = clock.stop();
            let (u, report) = step.map_err(|e| format!("step {t}: {e}"))?;
            x = bike.step(&x, &bike.actuate(&u, &self.trial.w[t]));
            rec.record(u, ns, report.iterations > 0, x);
        }
        self.finish::<N>(StrategyKind::Baseline, rec)
    }
}
