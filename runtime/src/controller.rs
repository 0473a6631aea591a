//! The public face: `reset` once per episode, `step` once per control period.
//!
//! Each real step consumes the new state with one LSTM update (the LSTM state after the
//! observed history is cached, never replayed), then, depending on the [`Strategy`]:
//!
//! - [`Strategy::OpenLoop`]: at `t = 0` plans the whole horizon with π_θ under zero
//!   disturbance and afterwards replays the plan blind;
//! - [`Strategy::Tf`]: the trajectory-feedback policy, `u_t = head(h_t)`;
//! - [`Strategy::TfStar`]: TF with online adaptation — Algorithm 2 ([`crate::adapt`]) on the
//!   head before computing `u_t`; adaptations persist for the rest of the episode.
//!
//! A non-finite or out-of-range state is an error, never a NaN control; for that case
//! [`Controller::fallback`] is a safe control chosen by the integrator (for the bicycle:
//! full brake, wheel straight, see [`brake_straight`]).

use crate::adapt::{
    AdaptBuffers, AdaptConfig, AdaptError, AdaptReport, Estimate, HeadState, adapt,
    adapt_buffers_bytes, head_state_bytes,
};
use crate::dynamics::{Dynamics, StateError};
use crate::footprint::{Abi, Shape, floats, mul, record};
use crate::nn::{Lstm, LstmState, lstm_state_bytes};
use crate::policy::Policy;
use crate::rng::Rng;
use crate::robustness::{RobustnessError, robustness};
use crate::rollout::{GateTape, Rollout, Start};
use crate::stl::{Formula, Mode, SignalSet, signal_set_bytes};
use core::fmt;

/// How controls are chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Strategy {
    /// Plan once at `t = 0`, then execute blind.
    OpenLoop,
    /// Trajectory feedback without adaptation.
    Tf,
    /// Trajectory feedback with up to `n` adaptation steps per control step (TF*-n).
    TfStar(u8),
}

/// What a step did.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct StepReport {
    /// Index of the state that was consumed.
    pub t: u16,
    /// The adaptation, for [`Strategy::TfStar`].
    pub adapt: Option<AdaptReport>,
}

/// Why a step produced no control.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum StepError {
    /// The state is non-finite or out of range.
    State(StateError),
    /// `step` before `reset`.
    NotReset,
    /// The episode already has `T` controls.
    EpisodeOver,
    /// The policy produced a non-finite control (corrupt weights or initial state).
    NonFiniteControl,
    /// Adaptation failed.
    Adapt(AdaptError),
}

impl fmt::Display for StepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StepError::State(e) => write!(f, "bad state: {e}"),
            StepError::NotReset => f.write_str("controller used before reset"),
            StepError::EpisodeOver => f.write_str("episode horizon reached"),
            StepError::NonFiniteControl => f.write_str("policy produced a non-finite control"),
            StepError::Adapt(e) => write!(f, "adaptation: {e}"),
        }
    }
}

impl core::error::Error for StepError {}

/// The fallback for a bicycle-like control `[a, δ, …]`: first component at its lower bound
/// (full brake), the others at 0 clamped into their box (wheel straight).
pub fn brake_straight<const NU: usize>(lo: &[f32; NU], hi: &[f32; NU]) -> [f32; NU] {
    core::array::from_fn(|i| {
        if i == 0 {
            lo[0]
        } else if 0.0 < lo[i] {
            lo[i]
        } else if 0.0 > hi[i] {
            hi[i]
        } else {
            0.0
        }
    })
}

/// The disturbance-sample generator of a [`ControllerState`], seeded by `reset`.
///
/// An explicit tag with `Unseeded = 0` rather than `Option<Rng>`: the `None` of that option is
/// a non-zero niche value, so `ControllerState::new()` would have one non-zero byte and a
/// `static` state would move from `.bss` to `.data` — flash as large as the whole state.
#[derive(Clone, PartialEq)]
#[repr(u8)]
enum RngSlot {
    Unseeded = 0,
    Seeded(Rng) = 1,
}

/// Mutable controller state, caller-owned (`static`-friendly): `T` steps per episode,
/// `N = T + 1` states, up to `M` disturbance samples, `NS` signals, formulas of `CAP` nodes;
/// the adaptation buffers' tape checkpoints `S`, `L`, tapes `MT` and gate tapes `G` of `W`
/// steps (see [`AdaptBuffers`]: more tapes trade RAM for forward passes, never for different
/// bits).
#[derive(Clone)]
pub struct ControllerState<
    const NX: usize,
    const NU: usize,
    const NH: usize,
    const T: usize,
    const N: usize,
    const M: usize,
    const NS: usize,
    const CAP: usize,
    const S: usize = 0,
    const L: usize = N,
    const MT: usize = 1,
    const G: usize = 0,
    const W: usize = T,
> {
    ready: bool,
    t: usize,
    init: LstmState<NH>,
    lstm: LstmState<NH>,
    history: [[f32; NX]; N],
    signals: SignalSet<NS>,
    head: HeadState<NH, NU>,
    w: [[[f32; NU]; T]; M],
    rng: RngSlot,
    buf: AdaptBuffers<NX, NU, NH, T, N, NS, CAP, S, L, MT, G, W>,
}

impl<
    const NX: usize,
    const NU: usize,
    const NH: usize,
    const T: usize,
    const N: usize,
    const M: usize,
    const NS: usize,
    const CAP: usize,
    const S: usize,
    const L: usize,
    const MT: usize,
    const G: usize,
    const W: usize,
> ControllerState<NX, NU, NH, T, N, M, NS, CAP, S, L, MT, G, W>
{
    const SHAPE_OK: () = assert!(N == T + 1 && T > 0 && M > 0, "need T > 0, N = T + 1, M > 0");

    /// The const generics as values (for [`controller_state_bytes`]).
    pub const SHAPE: Shape = Shape {
        nx: NX,
        nu: NU,
        nh: NH,
        t: T,
        n: N,
        m: M,
        ns: NS,
        cap: CAP,
        s: S,
        l: L,
        mt: MT,
        g: G,
        w: W,
    };

    /// A state that must be [`Controller::reset`] before use (usable in a `static`).
    pub const fn new() -> Self {
        let () = Self::SHAPE_OK;
        ControllerState {
            ready: false,
            t: 0,
            init: LstmState::zeros(),
            lstm: LstmState::zeros(),
            history: [[0.0; NX]; N],
            signals: SignalSet::new(),
            head: HeadState::new(),
            w: [[[0.0; NU]; T]; M],
            rng: RngSlot::Unseeded,
            buf: AdaptBuffers::new(),
        }
    }

    /// States consumed so far this episode.
    pub fn time(&self) -> usize {
        self.t
    }

    /// The observed states so far.
    pub fn history(&self) -> &[[f32; NX]] {
        &self.history[..self.t]
    }

    /// The head in use (adapted, for TF*).
    pub fn head(&self) -> &crate::nn::DenseParams<NH, NU> {
        &self.head.head
    }

    /// The signals of the current environment.
    pub fn signals(&self) -> &SignalSet<NS> {
        &self.signals
    }

    /// The cached LSTM state after the observed history.
    pub fn lstm_state(&self) -> &LstmState<NH> {
        &self.lstm
    }

    /// Whether `other` holds the same episode, bit for bit: everything a later step reads
    /// (readiness, time, the whole history buffer, initial and cached LSTM states, signals,
    /// the head with its optimiser state, the sample generator). The adaptation buffers and
    /// the disturbance samples are scratch and not compared.
    pub fn same_state(&self, other: &Self) -> bool {
        let bits = |a: &[f32], b: &[f32]| {
            a.iter()
                .map(|v| v.to_bits())
                .eq(b.iter().map(|v| v.to_bits()))
        };
        let lstm = |a: &LstmState<NH>, b: &LstmState<NH>| bits(&a.h, &b.h) && bits(&a.c, &b.c);
        self.ready == other.ready
            && self.t == other.t
            && bits(self.history.as_flattened(), other.history.as_flattened())
            && lstm(&self.init, &other.init)
            && lstm(&self.lstm, &other.lstm)
            && self.signals == other.signals
            && self.head.same_as(&other.head)
            && self.rng == other.rng
    }
}

/// `size_of::<ControllerState<NX, NU, NH, T, N, M, NS, CAP, S, L, MT, G, W>>()` for `shape`
/// (see [`crate::footprint`]).
pub const fn controller_state_bytes(abi: Abi, shape: &Shape) -> usize {
    let lstm = lstm_state_bytes(shape.nh);
    record(
        &[
            1,
            abi.usize_bytes,
            mul(2, lstm),
            floats(mul(shape.nx, shape.n)),
            signal_set_bytes(abi, shape.ns),
            head_state_bytes(shape),
            floats(mul(mul(shape.nu, shape.t), shape.m)),
            size_of::<RngSlot>(),
            adapt_buffers_bytes(abi, shape),
        ],
        abi.usize_bytes,
    )
}

impl<
    const NX: usize,
    const NU: usize,
    const NH: usize,
    const T: usize,
    const N: usize,
    const M: usize,
    const NS: usize,
    const CAP: usize,
    const S: usize,
    const L: usize,
    const MT: usize,
    const G: usize,
    const W: usize,
> Default for ControllerState<NX, NU, NH, T, N, M, NS, CAP, S, L, MT, G, W>
{
    fn default() -> Self {
        Self::new()
    }
}

/// The read-only controller configuration.
pub struct Controller<
    'a,
    'w,
    D,
    const NX: usize,
    const NU: usize,
    const NH: usize,
    const CAP: usize,
> {
    /// The trained policy.
    pub policy: &'a Policy<'w, NX, NU, NH>,
    /// The plant model used for predictions.
    pub dynamics: &'a D,
    /// The specification.
    pub formula: &'a Formula<CAP>,
    /// How controls are chosen.
    pub strategy: Strategy,
    /// Adaptation settings (samples, optimiser, semantics); `max_steps` comes from
    /// [`Strategy::TfStar`].
    pub adapt: AdaptConfig,
}

impl<D: Dynamics<NX, NU>, const NX: usize, const NU: usize, const NH: usize, const CAP: usize>
    Controller<'_, '_, D, NX, NU, NH, CAP>
{
    /// The documented safe control for a rejected state: full brake, wheel straight.
    pub fn fallback(&self) -> [f32; NU] {
        brake_straight(&self.policy.u_lo, &self.policy.u_hi)
    }

    /// Starts an episode: `init` is `(h0, c0)` from the encoder and init nets for this
    /// environment and initial state, `signals` the spec's signals for this environment,
    /// `seed` seeds the disturbance samples. The head returns to the trained one.
    pub fn reset<
        const T: usize,
        const N: usize,
        const M: usize,
        const NS: usize,
        const S: usize,
        const L: usize,
        const MT: usize,
        const G: usize,
        const W: usize,
    >(
        &self,
        st: &mut ControllerState<NX, NU, NH, T, N, M, NS, CAP, S, L, MT, G, W>,
        init: &LstmState<NH>,
        signals: &SignalSet<NS>,
        seed: u64,
    ) {
        st.init = *init;
        st.lstm = *init;
        st.signals.clone_from(signals);
        st.head.reset(self.policy.head);
        st.rng = RngSlot::Seeded(Rng::new(seed));
        st.t = 0;
        st.ready = true;
    }

    /// Exact ρ(0) of the states consumed so far followed by `tail` (for a finished episode:
    /// the state the last control led to), evaluated in `st`'s own adaptation buffers, so
    /// scoring an episode needs no RAM of its own. Call between steps or after the episode.
    pub fn episode_robustness<
        const T: usize,
        const N: usize,
        const M: usize,
        const NS: usize,
        const S: usize,
        const L: usize,
        const MT: usize,
        const G: usize,
        const W: usize,
    >(
        &self,
        st: &mut ControllerState<NX, NU, NH, T, N, M, NS, CAP, S, L, MT, G, W>,
        tail: &[[f32; NX]],
    ) -> Result<f32, RobustnessError> {
        robustness(
            self.formula,
            &st.signals,
            st.history.get(..st.t).unwrap_or(&st.history),
            tail,
            Mode::Exact,
            &mut st.buf.traj,
        )
    }

    /// The open-loop plan from `x`: the rollout without disturbances, left on the first tape
    /// (whose controls the later steps replay; nothing else writes that tape under
    /// [`Strategy::OpenLoop`]). In its own frame: its rollout's scratch (3 KiB at NH = 128) is
    /// then not on the stack under an adapting step (the NH = 128 firmware's peak stack:
    /// 15 184 → 14 048 B).
    #[inline(never)]
    fn plan<
        const T: usize,
        const N: usize,
        const M: usize,
        const NS: usize,
        const S: usize,
        const L: usize,
        const MT: usize,
        const G: usize,
        const W: usize,
    >(
        &self,
        st: &mut ControllerState<NX, NU, NH, T, N, M, NS, CAP, S, L, MT, G, W>,
        x: &[f32; NX],
    ) -> Result<(), StepError> {
        let rollout = Rollout {
            policy: self.policy,
            dynamics: self.dynamics,
        };
        let zero = [[0.0; NU]; T];
        rollout
            .forward(
                st.head.head.view(),
                Start::Cached {
                    x: *x,
                    state: &st.lstm,
                },
                &zero,
                None,
                st.buf.tape(),
                None::<&mut GateTape<NH, 0>>,
            )
            .map_err(|e| StepError::Adapt(e.into()))?;
        Ok(())
    }

    /// Consumes the current state `x_t` and returns the control `u_t`.
    ///
    /// Transactional: on `Err`, `st` holds the episode exactly as before the call (see
    /// [`ControllerState::same_state`]), so the caller can apply [`Controller::fallback`] and
    /// step again, or retry, and get what the call would have given. Whatever the step changed
    /// before it failed is undone: the history row and the sample generator are put back, and
    /// the cached LSTM state is rebuilt from the initial state and the consumed history (the
    /// same LSTM code on the same inputs: the same bits, for up to `t` LSTM steps on the error
    /// path only). The adaptation buffers are scratch (the open-loop plan, written at `t = 0`
    /// only, is replanned by the retry). An adaptation changes the head only when it returns
    /// `Ok` ([`adapt`]), and keeps a new head only when the prediction from the current state
    /// is finite at it; that prediction's first control is the one the step returns. So with a
    /// plant that carries a non-finite control into its state (the bicycle does), the control
    /// after an adaptation is finite when the one before it was, which the step checks before
    /// adapting.
    pub fn step<
        const T: usize,
        const N: usize,
        const M: usize,
        const NS: usize,
        const S: usize,
        const L: usize,
        const MT: usize,
        const G: usize,
        const W: usize,
    >(
        &self,
        st: &mut ControllerState<NX, NU, NH, T, N, M, NS, CAP, S, L, MT, G, W>,
        x: &[f32; NX],
    ) -> Result<([f32; NU], StepReport), StepError> {
        if !st.ready {
            return Err(StepError::NotReset);
        }
        if st.t >= T {
            return Err(StepError::EpisodeOver);
        }
        self.dynamics.check_state(x).map_err(StepError::State)?;
        if matches!(self.strategy, Strategy::TfStar(_))
            && !(1..=M).contains(&(self.adapt.samples as usize))
        {
            return Err(StepError::Adapt(AdaptError::BadSampleCount));
        }
        let t = st.t;
        let row = st.history[t];
        // One LSTM update per real step.
        observe(&self.policy.lstm, &self.policy.input.apply(x), &mut st.lstm);
        st.history[t] = *x;
        match self.decide(st, x, t) {
            Ok(out) => {
                st.t = t + 1;
                Ok(out)
            }
            Err(e) => {
                st.history[t] = row;
                self.rebuild_lstm(st, t);
                Err(e)
            }
        }
    }

    /// The control for state `x = x_t` (already observed and in the history), by strategy.
    /// On `Err` it has changed nothing but the LSTM state, the history row `t` and scratch.
    fn decide<
        const T: usize,
        const N: usize,
        const M: usize,
        const NS: usize,
        const S: usize,
        const L: usize,
        const MT: usize,
        const G: usize,
        const W: usize,
    >(
        &self,
        st: &mut ControllerState<NX, NU, NH, T, N, M, NS, CAP, S, L, MT, G, W>,
        x: &[f32; NX],
        t: usize,
    ) -> Result<([f32; NU], StepReport), StepError> {
        let mut report = StepReport {
            t: t as u16,
            adapt: None,
        };
        let finite = |u: [f32; NU]| {
            if u.iter().all(|v| v.is_finite()) {
                Ok(u)
            } else {
                Err(StepError::NonFiniteControl)
            }
        };
        let u = match self.strategy {
            Strategy::OpenLoop => {
                if t == 0 {
                    self.plan(st, x)?;
                }
                st.buf.tapes[0].head[t].u
            }
            Strategy::Tf => self.policy.control(st.head.head.view(), &st.lstm.h).u,
            Strategy::TfStar(n) => {
                // Before the head or the generator change (see `step`).
                finite(self.policy.control(st.head.head.view(), &st.lstm.h).u)?;
                let m = self.adapt.samples as usize;
                let steps = T - t;
                let std = self.dynamics.disturbance_std();
                if let RngSlot::Unseeded = st.rng {
                    st.rng = RngSlot::Seeded(Rng::new(0));
                }
                let RngSlot::Seeded(rng) = &mut st.rng else {
                    return Err(StepError::NotReset);
                };
                let saved = rng.clone();
                for w in st.w[..m].iter_mut() {
                    for wk in w[..steps].iter_mut() {
                        for i in 0..NU {
                            wk[i] = std[i] * rng.gaussian();
                        }
                    }
                }
                let est = Estimate {
                    rollout: Rollout {
                        policy: self.policy,
                        dynamics: self.dynamics,
                    },
                    formula: self.formula,
                    signals: &st.signals,
                    start: Start::Cached {
                        x: *x,
                        state: &st.lstm,
                    },
                    history: &st.history[..t + 1],
                    w: &st.w[..m],
                    steps,
                    mode: self.adapt.mode,
                };
                let cfg = AdaptConfig {
                    max_steps: n,
                    ..self.adapt
                };
                match adapt(&cfg, &est, &mut st.head, &mut st.buf) {
                    Ok(r) => report.adapt = Some(r),
                    Err(e) => {
                        st.rng = RngSlot::Seeded(saved);
                        return Err(StepError::Adapt(e));
                    }
                }
                self.policy.control(st.head.head.view(), &st.lstm.h).u
            }
        };
        Ok((finite(u)?, report))
    }

    /// The cached LSTM state after the first `t` observed states, rebuilt from the initial
    /// state with the LSTM update of [`Controller::step`] (the same bits).
    #[cold]
    fn rebuild_lstm<
        const T: usize,
        const N: usize,
        const M: usize,
        const NS: usize,
        const S: usize,
        const L: usize,
        const MT: usize,
        const G: usize,
        const W: usize,
    >(
        &self,
        st: &mut ControllerState<NX, NU, NH, T, N, M, NS, CAP, S, L, MT, G, W>,
        t: usize,
    ) {
        st.lstm = st.init;
        for x in &st.history[..t] {
            observe(&self.policy.lstm, &self.policy.input.apply(x), &mut st.lstm);
        }
    }
}

/// The LSTM update with a real observation, in its own frame: its gate scratch (2 KiB at
/// NH = 128) is then not on the stack under an adapting step (the NH = 128 firmware's peak
/// stack: 17 192 → 15 184 B).
#[inline(never)]
fn observe<const NI: usize, const NH: usize>(
    lstm: &Lstm<'_, NI, NH>,
    x: &[f32; NI],
    s: &mut LstmState<NH>,
) {
    let mut gates = [[0.0; NH]; 4];
    lstm.step_in_place(x, s, &mut gates);
}
