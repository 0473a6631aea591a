//! One closed-loop episode of a decoded model, run the same way by `simulate`, `rollout` and
//! `verify-latency`, so a trajectory one command shows, the others reproduce bit for bit.
//!
//! [`Start::new`] checks the initial state, instantiates the spec's signals for the
//! environment and runs the encoder and init nets once; [`Start::run`] then plays one strategy
//! from there: per step the strategy's control `u_t` for the observed state `x_t`, and the
//! plant `x_{t+1} = step(x_t, actuate(u_t, w_t))` with the given disturbance `w_t`. The
//! runtime's strategies go through [`tfstl::controller::Controller::step`]; the shooting
//! baseline through [`Baseline::step`]. A [`Probe`] brackets every step call (and nothing
//! else), which is where the callers put their clocks.

pub mod baseline;
pub mod lbfgs;

use crate::caps::{HOST_CAP, HOST_NS, HOST_TAPES, MAX_SAMPLES};
use crate::registry::{HostModel, HostView};
use baseline::{Baseline, BaselineState, baseline_options};
use std::fmt;
use tfstl::controller::Strategy;
use tfstl::dynamics::Dynamics;
use tfstl::encoder::InitStateTape;
use tfstl::model::{LockStepState, NU, NX, ResetError};
use tfstl::nn::LstmState;
use tfstl::robustness::{TrajectoryBuffers, robustness};
use tfstl::rollout::Rollout;
use tfstl::stl::{Mode, SignalSet};
use tfstl_episodes::Fnv1a;

/// The controller state the host's closed loop steps a model with: horizon `T`, `N = T + 1`,
/// up to [`MAX_SAMPLES`] disturbance samples, the host capacities and [`HOST_TAPES`] tapes.
pub type HostState<const NH: usize, const T: usize, const N: usize> =
    LockStepState<NH, T, N, MAX_SAMPLES, HOST_NS, HOST_CAP, HOST_TAPES>;

/// Stack of a thread that builds host controller states (they are built on the stack before
/// they are boxed).
pub const WORKER_STACK: usize = 64 << 20;

/// Refuses a blob (or `--samples`) asking for more disturbance samples than a host controller
/// state holds, since TF* would silently estimate with fewer.
pub fn check_samples(samples: u16) -> Result<(), String> {
    if samples as usize > MAX_SAMPLES {
        return Err(format!(
            "the blob asks for {samples} adaptation samples, this build holds at most {MAX_SAMPLES}"
        ));
    }
    Ok(())
}

/// A way of choosing controls: one of the runtime's strategies, or the shooting baseline.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StrategyKind {
    /// Open-loop, TF or TF*-n through [`tfstl::controller::Controller`].
    Runtime(Strategy),
    /// The L-BFGS shooting method ([`baseline`]).
    Baseline,
}

/// The paper's five strategies, in the order of its table.
pub const ALL_STRATEGIES: [StrategyKind; 5] = [
    StrategyKind::Runtime(Strategy::OpenLoop),
    StrategyKind::Runtime(Strategy::Tf),
    StrategyKind::Runtime(Strategy::TfStar(1)),
    StrategyKind::Runtime(Strategy::TfStar(3)),
    StrategyKind::Baseline,
];

/// `open-loop`, `tf` or `tfstarN` (e.g. `tfstar1`, `tfstar3`).
pub fn parse_strategy(s: &str) -> Result<Strategy, String> {
    match s {
        "open-loop" => Ok(Strategy::OpenLoop),
        "tf" => Ok(Strategy::Tf),
        _ => s
            .strip_prefix("tfstar")
            .and_then(|n| n.parse::<u8>().ok())
            .filter(|&n| n > 0)
            .map(Strategy::TfStar)
            .ok_or_else(|| format!("expected open-loop, tf or tfstarN (N ≥ 1), found `{s}`")),
    }
}

impl StrategyKind {
    /// `open-loop`, `tf`, `tfstarN` or `baseline`.
    pub fn name(&self) -> String {
        match self {
            StrategyKind::Runtime(Strategy::OpenLoop) => "open-loop".into(),
            StrategyKind::Runtime(Strategy::Tf) => "tf".into(),
            StrategyKind::Runtime(Strategy::TfStar(n)) => format!("tfstar{n}"),
            StrategyKind::Baseline => "baseline".into(),
        }
    }

    /// The paper's label: open-loop, TF, TF*-1, TF*-3, baseline.
    pub fn label(&self) -> String {
        match self {
            StrategyKind::Runtime(Strategy::OpenLoop) => "open-loop".into(),
            StrategyKind::Runtime(Strategy::Tf) => "TF".into(),
            StrategyKind::Runtime(Strategy::TfStar(n)) => format!("TF*-{n}"),
            StrategyKind::Baseline => "baseline".into(),
        }
    }

    /// Parses one name (see [`StrategyKind::name`]).
    pub fn parse(s: &str) -> Result<StrategyKind, String> {
        if s == "baseline" {
            return Ok(StrategyKind::Baseline);
        }
        parse_strategy(s)
            .map(StrategyKind::Runtime)
            .map_err(|_| format!("unknown strategy `{s}` (open-loop, tf, tfstarN, baseline)"))
    }

    /// Parses a comma-separated list; duplicates and an empty list are errors.
    pub fn parse_list(s: &str) -> Result<Vec<StrategyKind>, String> {
        let mut out: Vec<StrategyKind> = Vec::new();
        for item in s.split(',').map(str::trim) {
            let k = StrategyKind::parse(item)?;
            if out.contains(&k) {
                return Err(format!("strategy `{item}` given twice"));
            }
            out.push(k);
        }
        if out.is_empty() {
            return Err("no strategies given".into());
        }
        Ok(out)
    }
}

impl fmt::Display for StrategyKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.name())
    }
}

/// Brackets every step call of an episode: `before_step` right before it, `after_step` right
/// after it returns (read a clock first).
pub trait Probe {
    /// The step is about to run.
    fn before_step(&mut self) {}
    /// It ran; `adapt_steps` is how many gradient steps TF* took (0 otherwise), `adapted`
    /// whether the step adapted (TF*: at least one gradient step; baseline: the optimiser ran).
    fn after_step(&mut self, adapt_steps: u8, adapted: bool) {
        let _ = (adapt_steps, adapted);
    }
}

/// A probe that does nothing.
pub struct NoProbe;

impl Probe for NoProbe {}

/// An executed episode.
#[derive(Clone, Debug, PartialEq)]
pub struct Episode {
    /// States `x_0 ..= x_K`.
    pub states: Vec<[f32; NX]>,
    /// Commanded controls `u_0 .. u_{K−1}` (before the disturbance).
    pub controls: Vec<[f32; NU]>,
    /// Exact robustness ρ(0) of `states`.
    pub rho: f32,
    /// Steps that adapted (TF*: ≥ 1 gradient step; baseline: the optimiser ran).
    pub adapted_steps: usize,
    /// FNV-1a of the bits of `x_0, u_0, x_1, …, x_K` (the firmware's trajectory hash).
    pub hash: u64,
}

/// States, controls and hash as an episode runs.
struct Recorder {
    states: Vec<[f32; NX]>,
    controls: Vec<[f32; NU]>,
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
            adapted: 0,
            hash,
        }
    }

    fn record(&mut self, u: [f32; NU], adapted: bool, next: [f32; NX]) {
        self.hash.f32s(&u);
        self.hash.f32s(&next);
        self.controls.push(u);
        self.adapted += usize::from(adapted);
        self.states.push(next);
    }
}

/// A model reset to an environment and an initial state, ready to run any strategy.
pub struct Start<'m, 'a, V, const NH: usize, const NE: usize> {
    model: &'m HostModel<'a, V, NH, NE>,
    x0: [f32; NX],
    init: LstmState<NH>,
    signals: SignalSet<HOST_NS>,
}

impl<'m, 'a, V: HostView<NE>, const NH: usize, const NE: usize> Start<'m, 'a, V, NH, NE> {
    /// Checks `x0`, instantiates the signals for `env` and runs the encoder (on `input`) and
    /// the init nets: what [`tfstl::model::Model::reset`] does, done once for every strategy.
    pub fn new(
        model: &'m HostModel<'a, V, NH, NE>,
        env: &[f32],
        input: &V::Input,
        x0: [f32; NX],
        scratch: &mut V::Scratch,
    ) -> Result<Self, ResetError> {
        model
            .config
            .dynamics
            .check_state(&x0)
            .map_err(ResetError::State)?;
        let mut signals = SignalSet::new();
        model
            .signals(env, &mut signals)
            .map_err(ResetError::Environment)?;
        let mut tape = InitStateTape::zeros();
        let mut init = LstmState::zeros();
        model.initial_state(input, &x0, scratch, &mut tape, &mut init);
        if init.h.iter().chain(init.c.iter()).any(|v| !v.is_finite()) {
            return Err(ResetError::NonFinite);
        }
        Ok(Start {
            model,
            x0,
            init,
            signals,
        })
    }

    /// Runs `strategy` for `w.len()` steps (at most `T`) under the disturbances `w`; `seed`
    /// seeds TF*'s own disturbance samples, `samples` overrides the blob's sample count `M`.
    pub fn run<const T: usize, const N: usize>(
        &self,
        strategy: StrategyKind,
        samples: Option<u16>,
        w: &[[f32; NU]],
        seed: u64,
        probe: &mut dyn Probe,
    ) -> Result<Episode, String> {
        if w.len() > T {
            return Err(format!("{} disturbance steps, the horizon is {T}", w.len()));
        }
        let rec = match strategy {
            StrategyKind::Runtime(s) => self.runtime::<T, N>(s, samples, w, seed, probe)?,
            StrategyKind::Baseline => self.baseline::<T, N>(w, probe)?,
        };
        let mut buf: Box<TrajectoryBuffers<NX, N, HOST_NS, HOST_CAP>> =
            Box::new(TrajectoryBuffers::new());
        let rho = robustness(
            &self.model.config.formula,
            &self.signals,
            &rec.states,
            &[],
            Mode::Exact,
            &mut buf,
        )
        .map_err(|e| format!("robustness: {e}"))?;
        Ok(Episode {
            states: rec.states,
            controls: rec.controls,
            rho,
            adapted_steps: rec.adapted,
            hash: rec.hash.finish(),
        })
    }

    fn runtime<const T: usize, const N: usize>(
        &self,
        strategy: Strategy,
        samples: Option<u16>,
        w: &[[f32; NU]],
        seed: u64,
        probe: &mut dyn Probe,
    ) -> Result<Recorder, String> {
        let model = self.model;
        let mut ctl = model.controller(strategy);
        if let Some(m) = samples {
            ctl.adapt.samples = m;
        }
        let mut st: Box<HostState<NH, T, N>> = Box::new(HostState::new());
        ctl.reset(&mut st, &self.init, &self.signals, seed);
        let bike = &model.config.dynamics;
        let mut rec = Recorder::new(self.x0, w.len());
        let mut x = self.x0;
        for (t, wt) in w.iter().enumerate() {
            probe.before_step();
            let step = ctl.step(&mut st, &x);
            let (u, report) = match step {
                Ok(s) => s,
                Err(e) => {
                    probe.after_step(0, false);
                    return Err(format!("step {t}: {e}"));
                }
            };
            let steps = report.adapt.map_or(0, |a| a.steps);
            probe.after_step(steps, steps > 0);
            x = bike.step(&x, &bike.actuate(&u, wt));
            rec.record(u, steps > 0, x);
        }
        Ok(rec)
    }

    fn baseline<const T: usize, const N: usize>(
        &self,
        w: &[[f32; NU]],
        probe: &mut dyn Probe,
    ) -> Result<Recorder, String> {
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
        let mut rec = Recorder::new(self.x0, w.len());
        let mut x = self.x0;
        for (t, wt) in w.iter().enumerate() {
            probe.before_step();
            let step = b.step(&mut st, &x);
            let (u, report) = match step {
                Ok(s) => s,
                Err(e) => {
                    probe.after_step(0, false);
                    return Err(format!("step {t}: {e}"));
                }
            };
            probe.after_step(0, report.iterations > 0);
            x = bike.step(&x, &bike.actuate(&u, wt));
            rec.record(u, report.iterations > 0, x);
        }
        Ok(rec)
    }
}

/// Runs `f` on a thread with a [`WORKER_STACK`] stack (host controller states are built on
/// the stack before they are boxed) and returns what it returns.
pub fn on_worker_stack<R: Send>(f: impl FnOnce() -> R + Send) -> Result<R, String> {
    std::thread::scope(|s| {
        std::thread::Builder::new()
            .stack_size(WORKER_STACK)
            .spawn_scoped(s, f)
            .map_err(|e| format!("cannot start a worker thread: {e}"))?
            .join()
            .map_err(|_| "worker thread panicked".to_string())
    })
}
