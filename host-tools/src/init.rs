//! `tfstl init`: an untrained model blob with PyTorch's default initialisation, for
//! development (firmware footprint and latency before trained weights exist) and as the
//! starting point of training.
//!
//! Every `Linear` weight and bias ~ U(−1/√fan_in, 1/√fan_in) (PyTorch's `kaiming_uniform_`
//! with a = √5 and its bias rule), where the init nets' first layer over `[code, x0]` has
//! fan_in = NE + 4; every LSTM tensor ~ U(−1/√NH, 1/√NH) (PyTorch's `nn.LSTM`); convolutions
//! U(−1/√(C_in·K²), 1/√(C_in·K²)); BatchNorm weight 1, bias 0, running mean 0, variance 1.
//! Values come from [`tfstl::rng::Rng`] seeded with the given seed, tensor by tensor in blob
//! order, so a seed gives the same bytes everywhere. Training starts from the same rules
//! ([`pytorch_default`]). The shapes are those of [`crate::registry`].

use crate::registry::{CNN_C, CNN_C1, CNN_K, Encoder, ShapeVisitor, cnn_code, dispatch};
use crate::task::coverage;
use crate::tfw::{EncoderShape, ModelShape};
use std::fmt;
use tfstl::encoder::InitStateParams;
use tfstl::model::{ModelParams, NX};
use tfstl::nn::{DenseParams, LstmParams, ParamSet};
use tfstl::rng::Rng;
use tfstl::weights::tensors::{HEAD, INIT, LSTM, head_shapes, init_shapes, lstm_shapes};
use tfstl::weights::{BlobError, EncoderLayout, Provenance, encode};

/// Which environment encoder the blob carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EncoderChoice {
    /// MLP over the parameter vector `[x_cov]` (the MCU choice).
    Mlp,
    /// The paper's CNN over a 4 × S × S image (host only: the image cannot live on an MCU).
    Cnn,
}

/// Default MLP code size: `x_cov` is one number, 16 features are plenty and keep the NH = 32
/// blob small.
pub const DEFAULT_MLP_CODE: usize = 16;
/// The paper CNN's image side.
pub const CNN_IMAGE: usize = 480;

/// What to build.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct InitOptions {
    /// Task name (only `coverage` for now).
    pub task: String,
    /// LSTM hidden size.
    pub nh: usize,
    /// Encoder.
    pub encoder: EncoderChoice,
    /// Code size for the MLP encoder (default [`DEFAULT_MLP_CODE`]); the CNN's follows from
    /// its image side.
    pub ne: Option<usize>,
    /// The CNN's image side (default [`CNN_IMAGE`]); a side [`crate::registry`] lists.
    pub image_side: Option<usize>,
    /// Initialisation seed.
    pub seed: u64,
    /// Creation date stored in the provenance (ISO-8601).
    pub created: String,
}

/// Why no blob was built.
#[derive(Clone, Debug, PartialEq)]
pub enum InitError {
    /// A task other than `coverage`.
    UnknownTask(String),
    /// A shape the registry does not list ([`crate::registry`]).
    Unsupported(String),
    /// Encoding failed.
    Blob(BlobError),
}

impl fmt::Display for InitError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            InitError::UnknownTask(t) => write!(f, "unknown task `{t}` (known: coverage)"),
            InitError::Unsupported(m) => f.write_str(m),
            InitError::Blob(e) => write!(f, "encoding the blob: {e}"),
        }
    }
}

impl std::error::Error for InitError {}

/// How one tensor is initialised.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Rule {
    /// Uniform on `[−bound, bound)`.
    Uniform(f32),
    /// Every value equal.
    Const(f32),
}

/// The PyTorch-default rule for tensor `name` whose layer's weight has shape `weight`
/// (input-major `[in, out]` for dense layers, PyTorch's layout for convolutions) in a model of
/// hidden size `nh` and code size `ne`. A bias shares its layer's bound, as in PyTorch.
pub fn rule(name: &str, weight: &[u32], nh: usize, ne: usize) -> Rule {
    let inv_sqrt = |n: usize| Rule::Uniform(1.0 / (n.max(1) as f32).sqrt());
    let prod = |s: &[u32]| s.iter().map(|&d| d as usize).product::<usize>();
    match name {
        "cnn.bn.weight" | "cnn.bn.var" => Rule::Const(1.0),
        "cnn.bn.bias" | "cnn.bn.mean" => Rule::Const(0.0),
        // conv1.w is [C1, C, K, K]: fan_in C·K·K.
        n if n.starts_with("cnn.conv1.") => inv_sqrt(prod(weight.get(1..).unwrap_or(&[]))),
        // conv2.w is [C1, K, K] (one output channel): fan_in C1·K·K.
        n if n.starts_with("cnn.conv2.") => inv_sqrt(prod(weight)),
        n if n.starts_with("lstm.") => inv_sqrt(nh),
        // The init nets' first layer reads [code, x0].
        n if n.starts_with("init.") && n.contains(".l0.") => inv_sqrt(ne + NX),
        _ => inv_sqrt(weight.first().map_or(1, |&d| d as usize)),
    }
}

/// Tensor names of a model with encoder weights `EP`, in [`ParamSet`] order.
pub fn names<EP: EncoderLayout>() -> Vec<&'static str> {
    let mut v = EP::names().to_vec();
    v.extend_from_slice(&INIT);
    v.extend_from_slice(&LSTM);
    v.extend_from_slice(&HEAD);
    v
}

/// Tensor shapes of a model with encoder weights `EP`, code `ne` and hidden size `nh`, in
/// [`ParamSet`] order.
pub fn shapes<EP: EncoderLayout>(ne: usize, nh: usize) -> Vec<Vec<u32>> {
    let mut v: Vec<Vec<u32>> = EP::shapes().iter().map(|s| s.to_vec()).collect();
    v.extend(init_shapes(ne, nh).iter().map(|s| s.to_vec()));
    v.extend(lstm_shapes(nh).iter().map(|s| s.to_vec()));
    v.extend(head_shapes(nh).iter().map(|s| s.to_vec()));
    v
}

/// Fills every tensor of `p` by [`rule`], drawing from `rng` tensor by tensor in
/// [`ParamSet`] order (`tfstl init` and the start of `tfstl train`).
pub fn pytorch_default<EP: EncoderLayout, const NH: usize, const NE: usize>(
    p: &mut ModelParams<EP, NH, NE>,
    rng: &mut Rng,
) {
    let names = names::<EP>();
    let shapes = shapes::<EP>(NE, NH);
    for i in 0..<ModelParams<EP, NH, NE> as ParamSet>::TENSORS {
        let layer = names[i].rsplit_once('.').map_or(names[i], |(l, _)| l);
        let weight = names
            .iter()
            .position(|n| {
                n.strip_prefix(layer)
                    .is_some_and(|s| s == ".w" || s == ".wa")
            })
            .map_or(&shapes[i][..], |j| &shapes[j][..]);
        match rule(names[i], weight, NH, NE) {
            Rule::Uniform(b) => {
                for v in p.tensor_mut(i) {
                    *v = rng.uniform_in(-b, b);
                }
            }
            Rule::Const(c) => p.tensor_mut(i).fill(c),
        }
    }
}

/// PyTorch-default initialised parameters for hidden size `NH` and code size `NE`.
pub fn init_params<EP: EncoderLayout, const NH: usize, const NE: usize>(
    encoder: EP,
    seed: u64,
) -> Box<ModelParams<EP, NH, NE>> {
    let mut p = Box::new(ModelParams {
        encoder,
        init: InitStateParams::zeros(),
        lstm: LstmParams::zeros(),
        head: DenseParams::zeros(),
    });
    pytorch_default(&mut *p, &mut Rng::new(seed));
    p
}

struct Build<'a>(&'a InitOptions);

impl ShapeVisitor for Build<'_> {
    type Output = Result<Vec<u8>, InitError>;

    fn visit<E: Encoder<NE>, const NE: usize, const NH: usize>(self) -> Self::Output {
        let opts = self.0;
        let params = init_params::<E::Params, NH, NE>(E::zeros(), opts.seed);
        let config = coverage::config();
        let producer = format!("tfstl-tools {} init", env!("CARGO_PKG_VERSION"));
        let note = format!(
            "untrained: PyTorch-default initialisation, task {}, NH {NH}, NE {NE}",
            opts.task
        );
        let prov = Provenance {
            producer: &producer,
            source: "pytorch-default-init",
            seed: opts.seed,
            created: &opts.created,
            note: &note,
        };
        encode(&*params, &config, &prov, E::IMAGE).map_err(InitError::Blob)
    }
}

/// The model shape `opts` asks for.
pub fn shape(opts: &InitOptions) -> ModelShape {
    let encoder = match opts.encoder {
        EncoderChoice::Mlp => EncoderShape::Mlp {
            np: 1,
            ne: opts.ne.unwrap_or(DEFAULT_MLP_CODE),
        },
        EncoderChoice::Cnn => {
            let side = opts.image_side.unwrap_or(CNN_IMAGE);
            EncoderShape::Cnn {
                channels: CNN_C,
                c1: CNN_C1,
                k: CNN_K,
                side,
                ne: opts.ne.or(cnn_code(side)).unwrap_or(0),
            }
        }
    };
    ModelShape {
        nh: opts.nh,
        encoder,
    }
}

/// Builds the blob bytes for `opts`.
pub fn init_blob(opts: &InitOptions) -> Result<Vec<u8>, InitError> {
    if opts.task != "coverage" {
        return Err(InitError::UnknownTask(opts.task.clone()));
    }
    if opts.encoder == EncoderChoice::Mlp && opts.image_side.is_some() {
        return Err(InitError::Unsupported(
            "an image side is for the CNN encoder (--encoder cnn); the MLP reads the \
             environment parameters"
                .into(),
        ));
    }
    dispatch(&shape(opts), Build(opts)).map_err(|e| InitError::Unsupported(e.0))?
}

/// Today's UTC date as `YYYY-MM-DD` (from the system clock; `SOURCE_DATE_EPOCH` wins when
/// set, for reproducible builds).
pub fn today_utc() -> String {
    let secs = std::env::var("SOURCE_DATE_EPOCH")
        .ok()
        .and_then(|s| s.parse::<i64>().ok())
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs() as i64)
                .unwrap_or(0)
        });
    let (y, m, d) = civil_from_days(secs.div_euclid(86_400));
    format!("{y:04}-{m:02}-{d:02}")
}

/// Proleptic Gregorian date of day `z` since 1970-01-01.
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates() {
        assert_eq!(civil_from_days(0), (1970, 1, 1));
        assert_eq!(civil_from_days(19_723), (2024, 1, 1));
        assert_eq!(civil_from_days(19_782), (2024, 2, 29));
        assert_eq!(civil_from_days(-1), (1969, 12, 31));
    }
}
