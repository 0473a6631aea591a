//! The postcard body: configuration, provenance and named tensors.
//!
//! Tensor data are little-endian `f32` byte strings; each is preceded by a `pad` byte string
//! chosen by the writer so that the data start at a multiple of [`TENSOR_ALIGN`] bytes from
//! the start of the blob — so a blob placed at an aligned address (flash, or an aligned host
//! buffer) is read in place, without copying.

use crate::adapt::AdaptConfig;
use crate::dynamics::Bicycle;
use crate::model::{ModelConfig, NU, NX};
use crate::policy::Standardise;
use crate::stl::{Formula, SignalTemplate};
use serde::{Deserialize, Serialize};

/// Alignment of tensor data within a blob, in bytes.
pub const TENSOR_ALIGN: usize = 16;
/// Most tensors a body may carry.
pub const MAX_TENSORS: usize = 32;
/// Largest tensor rank.
pub const MAX_RANK: usize = 4;

/// Who made a blob and from what.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct Provenance<'a> {
    /// The tool and its version, e.g. `tfstl-tools 0.1.0 train`.
    pub producer: &'a str,
    /// What it was made from (a config file, a PyTorch checkpoint).
    pub source: &'a str,
    /// The training seed (0 when not applicable).
    pub seed: u64,
    /// When, as an ISO-8601 date or date-time.
    pub created: &'a str,
    /// Free text.
    pub note: &'a str,
}

/// The configuration as stored.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConfigWire<const CAP: usize, const NS: usize, const NT: usize> {
    /// Plant parameters.
    pub dynamics: Bicycle,
    /// LSTM input mean.
    pub input_mean: [f32; NX],
    /// LSTM input std.
    pub input_std: [f32; NX],
    /// Demonstration control mean.
    pub control_mean: [f32; NU],
    /// Demonstration control std.
    pub control_std: [f32; NU],
    /// Control steps per episode.
    pub horizon: u16,
    /// Environment parameter count.
    pub env_dim: u16,
    /// The spec.
    pub formula: Formula<CAP>,
    /// Its signals.
    pub signals: SignalTemplate<NS, NT>,
    /// Adaptation defaults.
    pub adapt: AdaptConfig,
}

impl<const CAP: usize, const NS: usize, const NT: usize> From<&ModelConfig<CAP, NS, NT>>
    for ConfigWire<CAP, NS, NT>
{
    fn from(c: &ModelConfig<CAP, NS, NT>) -> Self {
        ConfigWire {
            dynamics: c.dynamics,
            input_mean: c.input.mean,
            input_std: c.input.std,
            control_mean: c.controls.mean,
            control_std: c.controls.std,
            horizon: c.horizon,
            env_dim: c.env_dim,
            formula: c.formula.clone(),
            signals: c.signals.clone(),
            adapt: c.adapt,
        }
    }
}

impl<const CAP: usize, const NS: usize, const NT: usize> From<ConfigWire<CAP, NS, NT>>
    for ModelConfig<CAP, NS, NT>
{
    fn from(w: ConfigWire<CAP, NS, NT>) -> Self {
        ModelConfig {
            dynamics: w.dynamics,
            input: Standardise {
                mean: w.input_mean,
                std: w.input_std,
            },
            controls: Standardise {
                mean: w.control_mean,
                std: w.control_std,
            },
            horizon: w.horizon,
            env_dim: w.env_dim,
            formula: w.formula,
            signals: w.signals,
            adapt: w.adapt,
        }
    }
}

/// One named tensor.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TensorWire<'a> {
    /// Name, e.g. `lstm.w_ih`.
    pub name: &'a str,
    /// Shape, outermost first.
    pub shape: heapless::Vec<u32, MAX_RANK>,
    /// Alignment padding (zero bytes).
    pub pad: &'a [u8],
    /// Little-endian `f32` data, row-major.
    pub data: &'a [u8],
}

/// The whole body.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Body<'a, const CAP: usize, const NS: usize, const NT: usize> {
    /// Configuration.
    pub config: ConfigWire<CAP, NS, NT>,
    /// Provenance.
    #[serde(borrow)]
    pub provenance: Provenance<'a>,
    /// Tensors.
    #[serde(borrow)]
    pub tensors: heapless::Vec<TensorWire<'a>, MAX_TENSORS>,
}

/// The fields of a [`Body`] before its tensors (what a decoder reads before walking them).
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub(crate) struct BodyHead<'a, const CAP: usize, const NS: usize, const NT: usize> {
    /// Configuration.
    pub config: ConfigWire<CAP, NS, NT>,
    /// Provenance.
    #[serde(borrow)]
    pub provenance: Provenance<'a>,
}
