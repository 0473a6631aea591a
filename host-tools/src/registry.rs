//! The model shapes the host runs, listed once, and the doors every command goes through.
//!
//! Const generics are fixed at compile time, so a blob is run by matching its shape against a
//! list of instantiations. That list is `shapes!`: an encoder kind ([`Encoder`]), its code
//! size `NE` and the hidden size `NH`. Every command reaches a model through it:
//!
//! - [`dispatch`] hands a [`ShapeVisitor`] the const generics of a shape (`convert` builds a
//!   blob, `init` initialises one, `train` trains one);
//! - [`with_model`] decodes a blob at them, packs its LSTM for the host's forward products and
//!   hands a [`ModelVisitor`] the model (`simulate`, `rollout`, `verify-latency`, `inspect`);
//! - [`with_horizon`] does the same for the horizon ([`crate::caps::HORIZONS`]).
//!
//! So a blob one command makes, every other runs; a shape that is not listed is refused with
//! the list ([`supported_text`]). Adding a line to `shapes!` adds the shape to every command.

use crate::caps::{HOST_CAP, HOST_NS, HOST_NT};
use crate::task::{Env, Task, TaskError, planes};
use crate::tfw::{EncoderShape, ModelShape, TfwFile, WeightsError};
use std::fmt;
use tfstl::encoder::{Cnn, CnnParams, CnnScratch, MlpEncoder, MlpEncoderParams, MlpEncoderTape};
use tfstl::model::{EnvEncoder, Model, ModelConfig, ModelParams, NX};
use tfstl::nn::{PackRow, pack_rows};
use tfstl::weights::{AlignedBlob, BlobEncoder, EncoderLayout, decode};

/// Image channels of the host's CNN (the paper's: initial set, cover, avoid, goal).
pub const CNN_C: usize = 4;
/// Conv1 output channels of the host's CNN.
pub const CNN_C1: usize = 4;
/// Kernel size of the host's CNN.
pub const CNN_K: usize = 8;

/// The runtime's CNN view at the host's channels and kernel, on `S × S` images (conv1 side
/// `S1`, pool side `SP`, conv2 side `S2`, code `NE`).
pub type HostCnn<
    'a,
    const S: usize,
    const S1: usize,
    const SP: usize,
    const S2: usize,
    const NE: usize,
> = Cnn<'a, CNN_C, S, CNN_C1, CNN_K, S1, SP, S2, NE>;

/// Every model shape this build runs: `(encoder kind, NE, NH)`, applied to the macro `$m`.
///
/// The small shapes make quick tests (training in seconds); the others are the MLP over the
/// coverage task's one environment parameter and the paper's CNN over 4 × 480 × 480 images,
/// each at NH 16, 32, 64 and 128. Each line costs compile time in every command.
macro_rules! shapes {
    ($m:ident) => {
        $m! {
            (Mlp<1, 4>, 4, 8)
            (CnnEnc<64, 17, 4, 2>, 4, 8)
            (CnnEnc<64, 17, 4, 2>, 4, 32)
            (Mlp<1, 16>, 16, 16) (Mlp<1, 16>, 16, 32) (Mlp<1, 16>, 16, 64) (Mlp<1, 16>, 16, 128)
            (Mlp<1, 32>, 32, 16) (Mlp<1, 32>, 32, 32) (Mlp<1, 32>, 32, 64) (Mlp<1, 32>, 32, 128)
            (Mlp<1, 64>, 64, 16) (Mlp<1, 64>, 64, 32) (Mlp<1, 64>, 64, 64) (Mlp<1, 64>, 64, 128)
            (CnnEnc<480, 121, 30, 8>, 64, 16) (CnnEnc<480, 121, 30, 8>, 64, 32)
            (CnnEnc<480, 121, 30, 8>, 64, 64) (CnnEnc<480, 121, 30, 8>, 64, 128)
        }
    };
}

macro_rules! table {
    ($(($e:ty, $ne:literal, $nh:literal))*) => {
        &[$(ModelShape { nh: $nh, encoder: <$e as Encoder<$ne>>::SHAPE },)*]
    };
}

/// The shapes of `shapes!` as values, in its order.
pub const SHAPES: &[ModelShape] = shapes!(table);

/// The shapes this build runs, in words (for error messages).
pub fn supported_text() -> String {
    let mut by_encoder: Vec<(EncoderShape, Vec<usize>)> = Vec::new();
    for s in SHAPES {
        match by_encoder.iter_mut().find(|(e, _)| *e == s.encoder) {
            Some((_, nh)) => nh.push(s.nh),
            None => by_encoder.push((s.encoder, vec![s.nh])),
        }
    }
    let parts: Vec<String> = by_encoder
        .iter()
        .map(|(e, nh)| {
            let nh: Vec<String> = nh.iter().map(|n| n.to_string()).collect();
            format!("{} with NH {}", e.describe(), nh.join("/"))
        })
        .collect();
    format!("this build runs {}", parts.join("; "))
}

/// The error for a shape `shapes!` does not list.
pub fn unsupported(shape: &ModelShape) -> WeightsError {
    WeightsError(format!(
        "unsupported model shape (NH = {}, encoder {}): {}",
        shape.nh,
        shape.encoder.describe(),
        supported_text()
    ))
}

/// The code size of the host's CNN on `side`-pixel images, if `shapes!` lists that side.
pub fn cnn_code(side: usize) -> Option<usize> {
    SHAPES.iter().find_map(|s| match s.encoder {
        EncoderShape::Cnn { side: s2, ne, .. } if s2 == side => Some(ne),
        _ => None,
    })
}

/// Why an encoder's input could not be made for an environment.
#[derive(Debug)]
pub enum InputError {
    /// The task could not render or describe the environment.
    Task(TaskError),
    /// The task and the encoder disagree (parameter count, image channels).
    Mismatch(String),
}

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            InputError::Task(e) => e.fmt(f),
            InputError::Mismatch(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for InputError {}

/// An encoder's input at run time: what `reset` reads, before it is typed.
#[derive(Clone, Debug, PartialEq)]
pub enum EncoderInput {
    /// The MLP's parameter vector.
    Params(Vec<f32>),
    /// The CNN's image, `[channel][row][col]`.
    Image {
        /// Channels.
        channels: usize,
        /// `channels × side × side` values.
        data: Vec<f32>,
    },
}

impl EncoderInput {
    /// The input an encoder of shape `encoder` reads for `env` of `task`: its parameters, or its
    /// image rendered at the encoder's side.
    pub fn for_env(encoder: &EncoderShape, task: &Task, env: &Env) -> Result<Self, TaskError> {
        Ok(match *encoder {
            EncoderShape::Mlp { .. } => EncoderInput::Params(task.env_params(env)),
            EncoderShape::Cnn { side, .. } => {
                let img = task.render(env, side)?;
                EncoderInput::Image {
                    channels: img.channels,
                    data: img.data.into_iter().map(f32::from).collect(),
                }
            }
        })
    }
}

/// A runtime encoder view as the host's closed loop drives it: its typed input from an
/// [`EncoderInput`], and its scratch.
pub trait HostView<const NE: usize>: EnvEncoder<NE> + Sync {
    /// The typed input, checked against what this encoder reads.
    fn input(input: &EncoderInput) -> Result<Box<Self::Input>, String>;
    /// A zeroed scratch.
    fn scratch() -> Box<Self::Scratch>;
    /// The type in words, e.g. `MlpEncoder<1, 16>`.
    fn describe() -> String;
}

impl<const NP: usize, const NE: usize> HostView<NE> for MlpEncoder<'_, NP, NE> {
    fn input(input: &EncoderInput) -> Result<Box<[f32; NP]>, String> {
        let EncoderInput::Params(p) = input else {
            return Err("the MLP encoder reads a parameter vector, not an image".into());
        };
        let a: [f32; NP] = p[..].try_into().map_err(|_| {
            format!(
                "the blob's MLP encoder reads {NP} parameters, the environment has {}",
                p.len()
            )
        })?;
        Ok(Box::new(a))
    }

    fn scratch() -> Box<MlpEncoderTape<NE>> {
        Box::new(MlpEncoderTape::zeros())
    }

    fn describe() -> String {
        format!("MlpEncoder<{NP}, {NE}>")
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
> HostView<NE> for Cnn<'_, C, S, C1, K, S1, SP, S2, NE>
{
    fn input(input: &EncoderInput) -> Result<Box<[[[f32; S]; S]; C]>, String> {
        let EncoderInput::Image { channels, data } = input else {
            return Err("the CNN encoder reads an image, not a parameter vector".into());
        };
        if *channels != C {
            return Err(format!(
                "the task renders {channels} image channels, the blob's CNN reads {C}"
            ));
        }
        planes::<_, C, S>(data, |p| p).ok_or_else(|| {
            format!(
                "the image has {} values, the CNN reads {C}×{S}×{S}",
                data.len()
            )
        })
    }

    fn scratch() -> Box<CnnScratch<C1, S1, SP>> {
        Box::new(CnnScratch::zeros())
    }

    fn describe() -> String {
        format!("Cnn<{C}, {S}, {C1}, {K}, {S1}, {SP}, {S2}, {NE}>")
    }
}

/// An encoder kind with code size `NE`, as every command drives it: the shape the blob header
/// states, the owned weights (`convert`, `init`, `train`), the runtime view a blob decodes to,
/// and what training caches per environment and runs forward and backward (on the runtime's
/// own `forward` / `vjp`, so what is trained is what is flashed).
pub trait Encoder<const NE: usize>: 'static {
    /// The encoder's shape, as a blob header states it.
    const SHAPE: EncoderShape;
    /// Image side written into the blob header (0 for the MLP).
    const IMAGE: u16;
    /// Owned weights (also training's gradient accumulator).
    type Params: EncoderLayout + Clone + Send + Sync + fmt::Debug;
    /// What training caches per environment (parameter vector, rendered image).
    type Input: Send + Sync;
    /// Intermediates of one training forward, read by the backward.
    type Tape: Send;
    /// The runtime's read-only view.
    type View<'a>: HostView<NE> + BlobEncoder<'a, NE>;

    /// Zero weights.
    fn zeros() -> Self::Params;
    /// The cached input for `env`.
    fn input(task: &Task, env: &Env) -> Result<Self::Input, InputError>;
    /// A fresh tape.
    fn tape() -> Self::Tape;
    /// The code of `input`.
    fn forward(p: &Self::Params, input: &Self::Input, tape: &mut Self::Tape) -> [f32; NE];
    /// Accumulates the weight gradient for code adjoint `dcode` into `grad`.
    fn backward(
        p: &Self::Params,
        input: &Self::Input,
        tape: &mut Self::Tape,
        dcode: &[f32; NE],
        grad: &mut Self::Params,
    );
    /// The runtime model viewing `p`.
    fn model<'a, const NH: usize, const CAP: usize, const NS: usize, const NT: usize>(
        p: &'a ModelParams<Self::Params, NH, NE>,
        config: ModelConfig<CAP, NS, NT>,
    ) -> Model<'a, Self::View<'a>, NH, NE, CAP, NS, NT>;
}

/// The MLP encoder over `NP` environment parameters.
pub struct Mlp<const NP: usize, const NE: usize>;

impl<const NP: usize, const NE: usize> Encoder<NE> for Mlp<NP, NE> {
    const SHAPE: EncoderShape = EncoderShape::Mlp { np: NP, ne: NE };
    const IMAGE: u16 = 0;
    type Params = MlpEncoderParams<NP, NE>;
    type Input = [f32; NP];
    type Tape = MlpEncoderTape<NE>;
    type View<'a> = MlpEncoder<'a, NP, NE>;

    fn zeros() -> Self::Params {
        MlpEncoderParams::zeros()
    }

    fn input(task: &Task, env: &Env) -> Result<[f32; NP], InputError> {
        let p = task.env_params(env);
        <[f32; NP]>::try_from(p.as_slice()).map_err(|_| {
            InputError::Mismatch(format!(
                "the MLP encoder reads {NP} environment parameter(s), task `{}` has {}",
                task.name(),
                p.len()
            ))
        })
    }

    fn tape() -> Self::Tape {
        MlpEncoderTape::zeros()
    }

    fn forward(p: &Self::Params, input: &[f32; NP], tape: &mut Self::Tape) -> [f32; NE] {
        p.view().forward(input, tape);
        tape.code
    }

    fn backward(
        p: &Self::Params,
        input: &[f32; NP],
        tape: &mut Self::Tape,
        dcode: &[f32; NE],
        grad: &mut Self::Params,
    ) {
        p.view().vjp(input, tape, dcode, None, Some(grad));
    }

    fn model<'a, const NH: usize, const CAP: usize, const NS: usize, const NT: usize>(
        p: &'a ModelParams<Self::Params, NH, NE>,
        config: ModelConfig<CAP, NS, NT>,
    ) -> Model<'a, Self::View<'a>, NH, NE, CAP, NS, NT> {
        p.model(config)
    }
}

/// The paper's CNN over a `4 × S × S` rendered image (conv1 side `S1`, pool side `SP`, code
/// side `S2`, `NE = S2²`).
pub struct CnnEnc<const S: usize, const S1: usize, const SP: usize, const S2: usize>;

impl<const S: usize, const S1: usize, const SP: usize, const S2: usize, const NE: usize> Encoder<NE>
    for CnnEnc<S, S1, SP, S2>
{
    const SHAPE: EncoderShape = EncoderShape::Cnn {
        channels: CNN_C,
        c1: CNN_C1,
        k: CNN_K,
        side: S,
        ne: NE,
    };
    const IMAGE: u16 = S as u16;
    type Params = CnnParams<CNN_C, CNN_C1, CNN_K>;
    type Input = Box<[[[u8; S]; S]; CNN_C]>;
    type Tape = Box<CnnScratch<CNN_C1, S1, SP>>;
    type View<'a> = HostCnn<'a, S, S1, SP, S2, NE>;

    fn zeros() -> Self::Params {
        CnnParams::zeros()
    }

    fn input(task: &Task, env: &Env) -> Result<Self::Input, InputError> {
        let img = task.render(env, S).map_err(InputError::Task)?;
        img.to_array::<CNN_C, S>().ok_or_else(|| {
            InputError::Mismatch(format!(
                "the CNN reads {CNN_C} image channels, task `{}` renders {}",
                task.name(),
                img.channels
            ))
        })
    }

    fn tape() -> Self::Tape {
        Box::new(CnnScratch::zeros())
    }

    fn forward(p: &Self::Params, input: &Self::Input, tape: &mut Self::Tape) -> [f32; NE] {
        let mut code = [0.0; NE];
        p.view::<S, S1, SP, S2, NE>()
            .forward(input, tape, &mut code);
        code
    }

    fn backward(
        p: &Self::Params,
        input: &Self::Input,
        tape: &mut Self::Tape,
        dcode: &[f32; NE],
        grad: &mut Self::Params,
    ) {
        p.view::<S, S1, SP, S2, NE>().vjp(input, tape, dcode, grad);
    }

    fn model<'a, const NH: usize, const CAP: usize, const NS: usize, const NT: usize>(
        p: &'a ModelParams<Self::Params, NH, NE>,
        config: ModelConfig<CAP, NS, NT>,
    ) -> Model<'a, Self::View<'a>, NH, NE, CAP, NS, NT> {
        p.model::<S, S1, SP, S2, CAP, NS, NT>(config)
    }
}

/// Code generic over a model's shape: encoder kind `E` with code `NE`, hidden size `NH`.
pub trait ShapeVisitor {
    /// What it returns.
    type Output;
    /// Runs with the shape's const generics.
    fn visit<E: Encoder<NE>, const NE: usize, const NH: usize>(self) -> Self::Output;
}

/// Calls `v` with the const generics of `shape`, or says which shapes this build runs.
pub fn dispatch<V: ShapeVisitor>(shape: &ModelShape, v: V) -> Result<V::Output, WeightsError> {
    macro_rules! arms {
        ($(($e:ty, $ne:literal, $nh:literal))*) => {
            $(
                if shape.nh == $nh && shape.encoder == <$e as Encoder<$ne>>::SHAPE {
                    return Ok(v.visit::<$e, $ne, $nh>());
                }
            )*
        };
    }
    shapes!(arms);
    Err(unsupported(shape))
}

/// A decoded model at the host's capacities, viewing its weights through encoder view `V`.
pub type HostModel<'a, V, const NH: usize, const NE: usize> =
    Model<'a, V, NH, NE, HOST_CAP, HOST_NS, HOST_NT>;

/// Code that runs a decoded model, whatever its shape.
pub trait ModelVisitor {
    /// What it returns.
    type Output;
    /// Runs with `model` (its LSTM packed for the host's products where the shape allows; the
    /// same bits as the plain products).
    fn visit<V: HostView<NE>, const NE: usize, const NH: usize>(
        self,
        model: &HostModel<'_, V, NH, NE>,
    ) -> Self::Output;
}

/// Decodes `file` at its shape's const generics and the host's capacities, packs its LSTM and
/// calls `v` with the model; a shape this build lacks or a blob the typed decoder refuses is
/// an error.
pub fn with_model<V: ModelVisitor>(file: &TfwFile, v: V) -> Result<V::Output, WeightsError> {
    let blob = AlignedBlob::new(&file.bytes);
    dispatch(
        &file.shape,
        Decode {
            bytes: blob.bytes(),
            v,
        },
    )?
}

struct Decode<'b, V> {
    bytes: &'b [u8],
    v: V,
}

impl<V: ModelVisitor> ShapeVisitor for Decode<'_, V> {
    type Output = Result<V::Output, WeightsError>;

    fn visit<E: Encoder<NE>, const NE: usize, const NH: usize>(self) -> Self::Output {
        let d = decode::<E::View<'_>, NH, NE, HOST_CAP, HOST_NS, HOST_NT>(self.bytes)
            .map_err(|e| WeightsError(e.to_string()))?;
        let pack = lstm_pack(&d.model);
        Ok(self.v.visit(&packed(&d.model, &pack)))
    }
}

/// A packed copy of `model`'s LSTM weights ([`tfstl::nn::LstmPack`]) for the host's forward
/// products, or `None` for a cell whose `4·NH` gate pre-activations are not whole blocks of
/// [`tfstl::nn::kernel::PACK`].
pub fn lstm_pack<
    E,
    const NH: usize,
    const NE: usize,
    const CAP: usize,
    const NS: usize,
    const NT: usize,
>(
    model: &Model<'_, E, NH, NE, CAP, NS, NT>,
) -> Option<Vec<PackRow>> {
    let mut rows = vec![PackRow::ZERO; pack_rows(NX, NH)];
    model.policy.lstm.pack_into(&mut rows).ok().map(|()| rows)
}

/// `model` reading its LSTM from `pack` ([`lstm_pack`]) if there is one: the same bits, faster
/// forward products on the host.
pub fn packed<
    'a,
    E: EnvEncoder<NE>,
    const NH: usize,
    const NE: usize,
    const CAP: usize,
    const NS: usize,
    const NT: usize,
>(
    model: &Model<'a, E, NH, NE, CAP, NS, NT>,
    pack: &'a Option<Vec<PackRow>>,
) -> Model<'a, E, NH, NE, CAP, NS, NT> {
    match pack {
        Some(rows) => model
            .clone()
            .with_lstm_pack(rows)
            .unwrap_or_else(|_| model.clone()),
        None => model.clone(),
    }
}

/// Code generic over the horizon `T` (and `N = T + 1` states).
pub trait HorizonVisitor {
    /// What it returns.
    type Output;
    /// Runs with horizon `T`.
    fn run<const T: usize, const N: usize>(self) -> Self::Output;
}

/// Calls `v` with horizon `t`, or says which horizons this build runs.
pub fn with_horizon<V: HorizonVisitor>(t: usize, v: V) -> Result<V::Output, WeightsError> {
    macro_rules! arms {
        ($($h:literal)*) => {
            match t {
                $($h => Ok(v.run::<$h, { $h + 1 }>()),)*
                _ => Err(WeightsError(format!(
                    "horizon {t} is not supported by this build's closed loop (supported: {:?})",
                    crate::caps::HORIZONS
                ))),
            }
        };
    }
    crate::caps::horizons!(arms)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tfw::shape::cnn_sides;

    #[test]
    fn every_listed_cnn_has_the_sides_of_its_image() {
        macro_rules! check {
            ($(($e:ty, $ne:literal, $nh:literal))*) => {
                $(check_one::<$e, $ne>();)*
            };
        }
        shapes!(check);
    }

    fn check_one<E: Encoder<NE>, const NE: usize>() {
        if let EncoderShape::Cnn { side, k, ne, .. } = E::SHAPE {
            let (_, _, s2) = cnn_sides(side, k).expect("image large enough");
            assert_eq!(ne, s2 * s2, "{side}");
            assert_eq!(E::IMAGE as usize, side);
        }
    }

    #[test]
    fn shapes_are_listed_once_and_dispatch_finds_each() {
        struct Nh;
        impl ShapeVisitor for Nh {
            type Output = (EncoderShape, usize);
            fn visit<E: Encoder<NE>, const NE: usize, const NH: usize>(self) -> Self::Output {
                (E::SHAPE, NH)
            }
        }
        for (i, s) in SHAPES.iter().enumerate() {
            assert!(!SHAPES[..i].contains(s), "{s:?} listed twice");
            assert_eq!(dispatch(s, Nh).unwrap(), (s.encoder, s.nh));
        }
        let odd = ModelShape {
            nh: 48,
            encoder: EncoderShape::Mlp { np: 1, ne: 16 },
        };
        let e = dispatch(&odd, Nh).unwrap_err().0;
        assert!(
            e.contains("NH = 48") && e.contains("NH 16/32/64/128"),
            "{e}"
        );
    }

    #[test]
    fn horizons_dispatch_to_their_own_length() {
        struct Len;
        impl HorizonVisitor for Len {
            type Output = (usize, usize);
            fn run<const T: usize, const N: usize>(self) -> (usize, usize) {
                (T, N)
            }
        }
        for t in crate::caps::HORIZONS {
            assert_eq!(with_horizon(t, Len).unwrap(), (t, t + 1));
        }
        assert!(with_horizon(56, Len).is_err());
    }
}
