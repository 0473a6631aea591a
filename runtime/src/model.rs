//! A whole controller model: environment encoder, init nets, policy and the task configuration
//! (plant, spec, standardisation, adaptation defaults) — what one `.tfw` blob carries.
//!
//! The plant is the kinematic bicycle (state `[x, y, ψ, V]`, control `[a, δ]`), so the state
//! and control dimensions are fixed at [`NX`] = 4 and [`NU`] = 2; the hidden size `NH`, the
//! code size `NE` and the spec capacities are const generics. Weights are views (in flash, or
//! borrowed from host memory); configuration is owned and small.

use crate::adapt::AdaptConfig;
use crate::controller::{Controller, ControllerState, Strategy};
use crate::dynamics::{Bicycle, Dynamics, ParamError, StateError};
use crate::encoder::{
    Cnn, CnnParams, CnnScratch, InitState, InitStateParams, InitStateTape, MlpEncoder,
    MlpEncoderParams, MlpEncoderTape,
};
use crate::footprint::{Abi, record};
use crate::nn::{
    DenseParams, LstmPack, LstmParams, LstmState, PackError, ParamSet, impl_param_set_composite,
};
use crate::optim::OptimError;
use crate::policy::{Policy, PolicyError, Standardise};
use crate::stl::{
    Formula, FormulaError, SignalError, SignalSet, SignalTemplate, formula_bytes,
    signal_template_bytes,
};
use core::fmt;

/// State dimension of the bicycle.
pub const NX: usize = 4;
/// Control dimension of the bicycle.
pub const NU: usize = 2;

/// The controller state of a bicycle [`Model`] (`NX` = 4, `NU` = 2): hidden size `NH`, `T`
/// control steps (`N = T + 1` states), up to `M` disturbance samples, spec capacities `NS`
/// signals and `CAP` formula nodes, and the adaptation buffers of [`ControllerState`] (by
/// default one tape without checkpoints and no gate tape).
pub type ModelState<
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
> = ControllerState<NX, NU, NH, T, N, M, NS, CAP, S, L, MT, G, W>;

/// A [`ModelState`] whose tape keeps `S` checkpoints and one segment of `L` LSTM states
/// (`S · L ≥ N`): the least RAM, for one more LSTM evaluation per backward step (the same bits;
/// see [`crate::rollout::Tape`]). The firmware's choice.
pub type CheckpointedState<
    const NH: usize,
    const T: usize,
    const N: usize,
    const M: usize,
    const NS: usize,
    const CAP: usize,
    const S: usize,
    const L: usize,
> = ModelState<NH, T, N, M, NS, CAP, S, L>;

/// A [`ModelState`] with `MT` tapes and as many gate tapes of every step: no forward pass is
/// re-run for a gradient when `MT ≥ M`, and with `MT ≥` [`crate::nn::kernel::LOCK_STEP`] the
/// samples run in lock step (the same bits; see [`crate::adapt::AdaptBuffers`]). The host's
/// choice.
pub type LockStepState<
    const NH: usize,
    const T: usize,
    const N: usize,
    const M: usize,
    const NS: usize,
    const CAP: usize,
    const MT: usize,
> = ModelState<NH, T, N, M, NS, CAP, 0, N, MT, MT, T>;

/// An environment encoder: environment input → code of `NE` values.
pub trait EnvEncoder<const NE: usize>: Copy {
    /// What it reads (a parameter vector, an image).
    type Input: ?Sized;
    /// Caller-owned intermediates.
    type Scratch;
    /// Writes the code for `input`.
    fn encode(&self, input: &Self::Input, scratch: &mut Self::Scratch, code: &mut [f32; NE]);
}

impl<const NP: usize, const NE: usize> EnvEncoder<NE> for MlpEncoder<'_, NP, NE> {
    type Input = [f32; NP];
    type Scratch = MlpEncoderTape<NE>;

    fn encode(&self, input: &[f32; NP], scratch: &mut MlpEncoderTape<NE>, code: &mut [f32; NE]) {
        self.forward(input, scratch);
        *code = scratch.code;
    }
}

impl<
    const C: usize,
    const S: usize,
    const C1: usize,
    const K: usize,
    const S1: usize,
    const SP: usize,
    const S2: usize,
    const NE: usize,
> EnvEncoder<NE> for Cnn<'_, C, S, C1, K, S1, SP, S2, NE>
{
    type Input = [[[f32; S]; S]; C];
    type Scratch = CnnScratch<C1, S1, SP>;

    fn encode(&self, input: &Self::Input, scratch: &mut Self::Scratch, code: &mut [f32; NE]) {
        self.forward(input, scratch, code);
    }
}

/// Why a model configuration was rejected.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum ConfigError {
    /// The bicycle's parameters.
    Dynamics(ParamError),
    /// Standardisation or control box.
    Policy(PolicyError),
    /// The horizon is zero.
    Horizon,
    /// The formula.
    Formula(FormulaError),
    /// The signal template.
    Signals(SignalError),
    /// The adaptation defaults (sample count zero, bad optimiser).
    Adapt(Option<OptimError>),
    /// A value outside the range the runtime supports (see [`ModelConfig::check`]).
    OutOfRange {
        /// Which: `input.mean`, `input.std`, `controls.mean`, `controls.std` or
        /// `adapt.beta`.
        field: &'static str,
    },
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ConfigError::Dynamics(e) => write!(f, "dynamics: {e}"),
            ConfigError::Policy(e) => write!(f, "policy: {e}"),
            ConfigError::Horizon => f.write_str("horizon must be at least one step"),
            ConfigError::Formula(e) => write!(f, "spec: {e}"),
            ConfigError::Signals(e) => write!(f, "signals: {e}"),
            ConfigError::Adapt(Some(e)) => write!(f, "adaptation: {e}"),
            ConfigError::Adapt(None) => f.write_str("adaptation: sample count must be > 0"),
            ConfigError::OutOfRange { field } => write!(f, "{field} is out of range"),
        }
    }
}

impl core::error::Error for ConfigError {}

/// The task half of a model: plant, standardisation, spec and adaptation defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelConfig<const CAP: usize, const NS: usize, const NT: usize> {
    /// The plant (its control bounds are the head's control box).
    pub dynamics: Bicycle,
    /// Standardisation of the LSTM input (mean/std of the demonstration states).
    pub input: Standardise<NX>,
    /// Mean/std of the demonstration controls (used by imitation training).
    pub controls: Standardise<NU>,
    /// Control steps per episode `T`.
    pub horizon: u16,
    /// Length of the environment parameter vector the signal template reads.
    pub env_dim: u16,
    /// The specification.
    pub formula: Formula<CAP>,
    /// Its signals, as functions of the environment parameters.
    pub signals: SignalTemplate<NS, NT>,
    /// Adaptation defaults.
    pub adapt: AdaptConfig,
}

/// `size_of::<ModelConfig<cap, ns, nt>>()`.
pub const fn model_config_bytes(abi: Abi, cap: usize, ns: usize, nt: usize) -> usize {
    record(
        &[
            size_of::<Bicycle>(),
            size_of::<Standardise<NX>>(),
            size_of::<Standardise<NU>>(),
            2,
            2,
            formula_bytes(abi, cap),
            signal_template_bytes(abi, ns, nt),
            size_of::<AdaptConfig>(),
        ],
        abi.usize_bytes,
    )
}

impl<const CAP: usize, const NS: usize, const NT: usize> ModelConfig<CAP, NS, NT> {
    /// Checks every part, so that a model with this configuration runs: the plant
    /// ([`Bicycle::check`], its control box and parameters within [`Bicycle::LIMIT`]), the
    /// standardisations (means of magnitude at most [`Standardise::LIMIT`], std in
    /// [`Standardise::MIN_STD`]`..=`[`Standardise::LIMIT`]), a horizon of at least one step, the formula, the
    /// signal template against the state and environment dimensions (map parameters within
    /// [`crate::stl::SignalMap::LIMIT`]) and the signals the formula reads, and the
    /// adaptation defaults (a sample count of at least one, a valid optimiser, a smooth
    /// temperature within [`crate::stl::Mode::MIN_BETA`]`..=`[`crate::stl::Mode::MAX_BETA`]). The sample count against
    /// a controller state's capacity is checked by [`Model::reset`].
    pub fn check(&self) -> Result<(), ConfigError> {
        self.dynamics.check().map_err(ConfigError::Dynamics)?;
        standardise_in_range(&self.input, "input.mean", "input.std")?;
        standardise_in_range(&self.controls, "controls.mean", "controls.std")?;
        if self.horizon == 0 {
            return Err(ConfigError::Horizon);
        }
        self.formula.check().map_err(ConfigError::Formula)?;
        self.signals
            .check(NX, self.env_dim as usize)
            .map_err(ConfigError::Signals)?;
        if self
            .formula
            .max_signal()
            .is_some_and(|s| s as usize >= self.signals.base.len())
        {
            return Err(ConfigError::Signals(SignalError::ComponentOutOfRange));
        }
        if self.adapt.samples == 0 {
            return Err(ConfigError::Adapt(None));
        }
        if !self.adapt.mode.supported() {
            return Err(ConfigError::OutOfRange {
                field: "adapt.beta",
            });
        }
        self.adapt
            .optimizer
            .check()
            .map_err(|e| ConfigError::Adapt(Some(e)))
    }
}

/// Means of magnitude at most [`Standardise::LIMIT`], std in
/// [`Standardise::MIN_STD`]`..=`[`Standardise::LIMIT`] (NaN fails every comparison).
fn standardise_in_range<const K: usize>(
    s: &Standardise<K>,
    mean: &'static str,
    std: &'static str,
) -> Result<(), ConfigError> {
    let hi = Standardise::<K>::LIMIT;
    if !s.mean.iter().all(|m| m.abs() <= hi) {
        return Err(ConfigError::OutOfRange { field: mean });
    }
    if !s
        .std
        .iter()
        .all(|v| (Standardise::<K>::MIN_STD..=hi).contains(v))
    {
        return Err(ConfigError::OutOfRange { field: std });
    }
    Ok(())
}

/// Why an episode could not start.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum ResetError {
    /// The initial state is invalid.
    State(StateError),
    /// The environment parameters do not fit the signal template.
    Environment(SignalError),
    /// The controller state's horizon `T` differs from the model's.
    Horizon {
        /// The model's horizon.
        model: u16,
        /// The state's `T`.
        state: usize,
    },
    /// The encoder produced a non-finite initial LSTM state.
    NonFinite,
    /// The controller adapts with more disturbance samples than the state holds (or none).
    SampleCapacity {
        /// The controller's sample count.
        samples: u16,
        /// The state's `M`.
        capacity: usize,
    },
}

impl fmt::Display for ResetError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ResetError::State(e) => write!(f, "initial state: {e}"),
            ResetError::Environment(e) => write!(f, "environment: {e}"),
            ResetError::Horizon { model, state } => {
                write!(
                    f,
                    "model horizon {model} but controller state holds {state} steps"
                )
            }
            ResetError::NonFinite => f.write_str("encoder produced a non-finite initial state"),
            ResetError::SampleCapacity { samples, capacity } => write!(
                f,
                "{samples} adaptation samples asked for, the controller state holds 1 to {capacity}"
            ),
        }
    }
}

impl core::error::Error for ResetError {}

/// A controller model with weights as views: encoder `E` (code size `NE`), init nets, LSTM
/// and head (hidden size `NH`), and its configuration (spec capacities `CAP`, `NS`, `NT`).
#[derive(Clone, Debug)]
pub struct Model<
    'a,
    E,
    const NH: usize,
    const NE: usize,
    const CAP: usize,
    const NS: usize,
    const NT: usize,
> {
    /// Environment encoder.
    pub encoder: E,
    /// `(h0, c0)` nets over `[code, standardised x0]`.
    pub init: InitState<'a, NE, NX, NH>,
    /// LSTM, trained head, standardisation and control box.
    pub policy: Policy<'a, NX, NU, NH>,
    /// Plant, spec, adaptation defaults.
    pub config: ModelConfig<CAP, NS, NT>,
}

impl<
    'a,
    E: EnvEncoder<NE>,
    const NH: usize,
    const NE: usize,
    const CAP: usize,
    const NS: usize,
    const NT: usize,
> Model<'a, E, NH, NE, CAP, NS, NT>
{
    /// A controller for this model with the given strategy and the model's adaptation
    /// defaults.
    pub fn controller(&self, strategy: Strategy) -> Controller<'_, 'a, Bicycle, NX, NU, NH, CAP> {
        Controller {
            policy: &self.policy,
            dynamics: &self.config.dynamics,
            formula: &self.config.formula,
            strategy,
            adapt: self.config.adapt,
        }
    }

    /// The model reading its LSTM's forward products from `rows`, the cell's packed copy
    /// ([`crate::nn::Lstm::with_pack`]; the same bits, faster on a host).
    pub fn with_lstm_pack(mut self, rows: &'a LstmPack) -> Result<Self, PackError> {
        self.policy.lstm = self.policy.lstm.with_pack(rows)?;
        Ok(self)
    }

    /// `(h0, c0)` for encoder input `input` and initial state `x0`.
    pub fn initial_state(
        &self,
        input: &E::Input,
        x0: &[f32; NX],
        scratch: &mut E::Scratch,
        tape: &mut InitStateTape<NH>,
        out: &mut LstmState<NH>,
    ) {
        let mut code = [0.0; NE];
        self.encoder.encode(input, scratch, &mut code);
        let xs = self.policy.input.apply(x0);
        self.init.forward(&code, &xs, tape, out);
    }

    /// The spec's signals for environment parameters `env`.
    pub fn signals(&self, env: &[f32], out: &mut SignalSet<NS>) -> Result<(), SignalError> {
        if env.len() != self.config.env_dim as usize {
            return Err(SignalError::LengthMismatch);
        }
        self.config.signals.instantiate(env, NX, out)
    }

    /// Starts an episode of `ctl` (made by [`Model::controller`]) in environment `env`
    /// (parameters for the spec's signals) with encoder input `input` from state `x0`.
    /// Refuses a state of another horizon, an adapting controller whose sample count the
    /// state cannot hold, a bad initial state or environment, and an encoder input that gives
    /// a non-finite initial LSTM state; on `Err` the state is unchanged.
    pub fn reset<
        const T: usize,
        const N: usize,
        const M: usize,
        const S: usize,
        const L: usize,
        const MT: usize,
        const G: usize,
        const W: usize,
    >(
        &self,
        ctl: &Controller<'_, '_, Bicycle, NX, NU, NH, CAP>,
        st: &mut ControllerState<NX, NU, NH, T, N, M, NS, CAP, S, L, MT, G, W>,
        env: &[f32],
        input: &E::Input,
        x0: &[f32; NX],
        seed: u64,
        scratch: &mut E::Scratch,
    ) -> Result<(), ResetError> {
        if T != self.config.horizon as usize {
            return Err(ResetError::Horizon {
                model: self.config.horizon,
                state: T,
            });
        }
        let samples = ctl.adapt.samples;
        if matches!(ctl.strategy, Strategy::TfStar(_)) && !(1..=M).contains(&(samples as usize)) {
            return Err(ResetError::SampleCapacity {
                samples,
                capacity: M,
            });
        }
        self.config
            .dynamics
            .check_state(x0)
            .map_err(ResetError::State)?;
        let mut signals = SignalSet::new();
        self.signals(env, &mut signals)
            .map_err(ResetError::Environment)?;
        let mut tape = InitStateTape::zeros();
        let mut init = LstmState::zeros();
        self.initial_state(input, x0, scratch, &mut tape, &mut init);
        if init.h.iter().chain(init.c.iter()).any(|v| !v.is_finite()) {
            return Err(ResetError::NonFinite);
        }
        ctl.reset(st, &init, &signals, seed);
        Ok(())
    }
}

/// Owned encoder parameters and their view type.
pub trait EncoderParams: ParamSet {
    /// The read-only view.
    type View<'a>
    where
        Self: 'a;
    /// A view of these parameters.
    fn view(&self) -> Self::View<'_>;
}

impl<const NP: usize, const NE: usize> EncoderParams for MlpEncoderParams<NP, NE> {
    type View<'a> = MlpEncoder<'a, NP, NE>;
    fn view(&self) -> MlpEncoder<'_, NP, NE> {
        MlpEncoderParams::view(self)
    }
}

/// Owned weights of a model (training on the host, and the source of a blob), also used as the
/// gradient accumulator of the same shape.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelParams<EP, const NH: usize, const NE: usize> {
    /// Encoder.
    pub encoder: EP,
    /// Init nets.
    pub init: InitStateParams<NE, NX, NH>,
    /// LSTM.
    pub lstm: LstmParams<NX, NH>,
    /// Head.
    pub head: DenseParams<NH, NU>,
}

impl_param_set_composite!(
    impl[EP: ParamSet, const NH: usize, const NE: usize] ModelParams<EP, NH, NE> {
        encoder: EP,
        init: InitStateParams<NE, NX, NH>,
        lstm: LstmParams<NX, NH>,
        head: DenseParams<NH, NU>,
    }
);

impl<const NP: usize, const NH: usize, const NE: usize>
    ModelParams<MlpEncoderParams<NP, NE>, NH, NE>
{
    /// A model viewing these weights, with configuration `config`.
    pub fn model<const CAP: usize, const NS: usize, const NT: usize>(
        &self,
        config: ModelConfig<CAP, NS, NT>,
    ) -> Model<'_, MlpEncoder<'_, NP, NE>, NH, NE, CAP, NS, NT> {
        view_model(self.encoder.view(), self, config)
    }
}

impl<const C: usize, const C1: usize, const K: usize, const NH: usize, const NE: usize>
    ModelParams<CnnParams<C, C1, K>, NH, NE>
{
    /// A model viewing these weights for images of side `S` (conv1 output `S1`, pool output
    /// `SP`, conv2 output `S2`), with configuration `config`.
    pub fn model<
        const S: usize,
        const S1: usize,
        const SP: usize,
        const S2: usize,
        const CAP: usize,
        const NS: usize,
        const NT: usize,
    >(
        &self,
        config: ModelConfig<CAP, NS, NT>,
    ) -> Model<'_, Cnn<'_, C, S, C1, K, S1, SP, S2, NE>, NH, NE, CAP, NS, NT> {
        view_model(self.encoder.view(), self, config)
    }
}

fn view_model<
    'a,
    E,
    EP,
    const NH: usize,
    const NE: usize,
    const CAP: usize,
    const NS: usize,
    const NT: usize,
>(
    encoder: E,
    p: &'a ModelParams<EP, NH, NE>,
    config: ModelConfig<CAP, NS, NT>,
) -> Model<'a, E, NH, NE, CAP, NS, NT> {
    let (u_lo, u_hi) = config.dynamics.control_bounds();
    Model {
        encoder,
        init: p.init.view(),
        policy: Policy {
            lstm: p.lstm.view(),
            head: p.head.view(),
            input: config.input,
            u_lo,
            u_hi,
        },
        config,
    }
}
