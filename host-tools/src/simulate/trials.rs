//! The trials of a simulation: the blob's model decoded once, then per trial (in parallel over
//! trials) the encoder run once and every strategy played on the plant
//! ([`crate::closed_loop`]), each step call timed.

use super::{Run, RunOptions, SimError, StrategyKind, Trial, TrialResult};
use crate::closed_loop::{Probe, Start, WORKER_STACK, check_samples};
use crate::registry::{
    EncoderInput, HorizonVisitor, HostModel, HostView, ModelVisitor, with_horizon, with_model,
};
use crate::task::Task;
use crate::tfw::{EncoderShape, TfwFile};
use cpu_time::ThreadTime;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use std::time::Instant;

struct Ctx<'a> {
    task: &'a Task,
    encoder: EncoderShape,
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
    let total = (trials.len() * opts.strategies.len()) as u64;
    let bar = progress_bar(opts.progress, total);
    let out = run_with_bar(file, task, trials, opts, &bar);
    bar.finish_and_clear();
    out
}

/// A progress bar over `episodes` episodes with an ETA, hidden unless `show`.
pub(super) fn progress_bar(show: bool, episodes: u64) -> ProgressBar {
    let bar = if show {
        ProgressBar::new(episodes)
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
    bar
}

/// [`run`] advancing `bar` (one tick per episode) instead of a bar of its own.
pub(super) fn run_with_bar(
    file: &TfwFile,
    task: &Task,
    trials: &[Trial],
    opts: &RunOptions,
    bar: &ProgressBar,
) -> Result<Vec<TrialResult>, SimError> {
    if opts.strategies.is_empty() {
        return Err(SimError("no strategies to run".into()));
    }
    check_samples(file.config.adapt.samples).map_err(SimError)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads.max(1))
        .stack_size(WORKER_STACK)
        .build()
        .map_err(|e| SimError(format!("cannot start worker threads: {e}")))?;
    let ctx = Ctx {
        task,
        encoder: file.shape.encoder,
        trials,
        strategies: &opts.strategies,
        pool: &pool,
        bar,
    };
    with_model(file, Trials(&ctx))?.map_err(SimError)
}

type Out = Result<Vec<TrialResult>, String>;

struct Trials<'a>(&'a Ctx<'a>);

impl ModelVisitor for Trials<'_> {
    type Output = Out;

    fn visit<V: HostView<NE>, const NE: usize, const NH: usize>(
        self,
        model: &HostModel<'_, V, NH, NE>,
    ) -> Out {
        let h = model.config.horizon as usize;
        with_horizon(h, Loop { model, ctx: self.0 }).map_err(|e| e.0)?
    }
}

struct Loop<'m, 'a, V, const NH: usize, const NE: usize> {
    model: &'m HostModel<'a, V, NH, NE>,
    ctx: &'m Ctx<'m>,
}

impl<V: HostView<NE>, const NH: usize, const NE: usize> HorizonVisitor for Loop<'_, '_, V, NH, NE> {
    type Output = Out;

    fn run<const T: usize, const N: usize>(self) -> Out {
        let ctx = self.ctx;
        ctx.pool.install(|| {
            ctx.trials
                .par_iter()
                .map(|trial| self.trial::<T, N>(trial))
                .collect()
        })
    }
}

impl<V: HostView<NE>, const NH: usize, const NE: usize> Loop<'_, '_, V, NH, NE> {
    fn trial<const T: usize, const N: usize>(&self, trial: &Trial) -> Result<TrialResult, String> {
        let ctx = self.ctx;
        if trial.w.len() != T {
            return Err(format!(
                "trial {} has {} disturbance steps, the horizon is {T}",
                trial.index,
                trial.w.len()
            ));
        }
        let at = |m: String| format!("trial {}: {m}", trial.index);
        let input = EncoderInput::for_env(&ctx.encoder, ctx.task, &trial.env)
            .map_err(|e| e.to_string())
            .and_then(|i| V::input(&i))?;
        let mut scratch = V::scratch();
        let start = Start::new(
            self.model,
            trial.env.params(),
            &input,
            trial.x0,
            &mut scratch,
        )
        .map_err(|e| at(e.to_string()))?;
        let mut runs = Vec::with_capacity(ctx.strategies.len());
        for &s in ctx.strategies {
            let mut clock = Clock::default();
            let e = start
                .run::<T, N>(s, None, &trial.w, trial.seed, &mut clock)
                .map_err(|m| format!("trial {}, {}: {m}", trial.index, s.name()))?;
            runs.push(Run {
                strategy: s,
                rho: e.rho,
                states: e.states,
                controls: e.controls,
                step_ns: clock.wall,
                step_cpu_ns: clock.cpu,
                adapted_steps: e.adapted_steps,
                hash: e.hash,
            });
            ctx.bar.inc(1);
        }
        Ok(TrialResult {
            trial: trial.clone(),
            runs,
        })
    }
}

/// Wall-clock and thread-CPU nanoseconds of every step call.
#[derive(Default)]
struct Clock {
    started: Option<(Instant, Option<ThreadTime>)>,
    wall: Vec<u64>,
    cpu: Vec<u64>,
}

impl Probe for Clock {
    fn before_step(&mut self) {
        let cpu = ThreadTime::try_now().ok();
        self.started = Some((Instant::now(), cpu));
    }

    fn after_step(&mut self, _: u8, _: bool) {
        if let Some((wall, cpu)) = self.started.take() {
            let ns = wall.elapsed().as_nanos() as u64;
            let cpu = cpu
                .and_then(|c| c.try_elapsed().ok())
                .map_or(0, |d| d.as_nanos() as u64);
            self.wall.push(ns);
            self.cpu.push(cpu);
        }
    }
}
