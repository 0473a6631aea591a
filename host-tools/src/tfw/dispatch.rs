//! From run-time shapes to the runtime's const-generic types: a small match over the shapes
//! this build supports, calling a generic visitor with the matching constants.
//!
//! Supported: hidden size NH ∈ {32, 64, 128}; MLP encoders over 1–4 environment parameters with
//! codes of 16, 32 or 64; the paper's CNN (4 channels, 4 conv1 channels, kernel 8) on 480 × 480
//! images (code 64) and on 64 × 64 images (code 4, for tests); horizons in [`HORIZONS`].

use super::{EncoderShape, ModelShape, WeightsError};

/// Image channels of the supported CNN.
pub const CNN_C: usize = 4;
/// Conv1 output channels of the supported CNN.
pub const CNN_C1: usize = 4;
/// Kernel size of the supported CNN.
pub const CNN_K: usize = 8;

/// The runtime's CNN encoder view at the supported channels and kernel, on `S × S` images
/// (conv1 side `S1`, pool side `SP`, conv2 side `S2`, code `NE`).
pub type HostCnn<
    'a,
    const S: usize,
    const S1: usize,
    const SP: usize,
    const S2: usize,
    const NE: usize,
> = tfstl::encoder::Cnn<'a, CNN_C, S, CNN_C1, CNN_K, S1, SP, S2, NE>;
/// Supported hidden sizes.
pub const HIDDEN: [usize; 3] = [32, 64, 128];
/// Supported horizons `T` (control steps per episode) of closed-loop runs.
pub const HORIZONS: [usize; 6] = [10, 20, 40, 55, 80, 100];

/// Code generic over a model's shapes.
pub trait ModelVisitor {
    /// What it returns.
    type Output;
    /// An MLP-encoder model: `NP` parameters → code `NE`, hidden size `NH`.
    fn mlp<const NP: usize, const NE: usize, const NH: usize>(self) -> Self::Output;
    /// A CNN model ([`CNN_C`], [`CNN_C1`], [`CNN_K`]) on `S × S` images (conv1 side `S1`,
    /// pool side `SP`, conv2 side `S2`, code `NE`), hidden size `NH`.
    fn cnn<
        const S: usize,
        const S1: usize,
        const SP: usize,
        const S2: usize,
        const NE: usize,
        const NH: usize,
    >(
        self,
    ) -> Self::Output;
}

/// Code generic over the horizon `T` (and `N = T + 1` states).
pub trait HorizonVisitor {
    /// What it returns.
    type Output;
    /// Runs with horizon `T`.
    fn run<const T: usize, const N: usize>(self) -> Self::Output;
}

macro_rules! by_nh {
    ($v:ident, $nh:expr, $m:ident < $($c:literal),* >) => {
        match $nh {
            32 => Some($v.$m::<$($c,)* 32>()),
            64 => Some($v.$m::<$($c,)* 64>()),
            128 => Some($v.$m::<$($c,)* 128>()),
            _ => None,
        }
    };
}

macro_rules! by_mlp {
    ($v:ident, $nh:expr, $np:expr, $ne:expr; $(($p:literal, $e:literal))*) => {
        match ($np, $ne) {
            $(($p, $e) => by_nh!($v, $nh, mlp<$p, $e>),)*
            _ => None,
        }
    };
}

/// What this build supports, in words (for error messages).
pub fn supported_text() -> String {
    format!(
        "this build supports NH ∈ {{32, 64, 128}} with an MLP encoder over 1–4 environment parameters and a code of 16, 32 or 64, or the paper's CNN ({CNN_C} channels, {CNN_C1} conv1 channels, kernel {CNN_K}) on 480- or 64-pixel images"
    )
}

/// Calls `v` with the const generics of `shape`, or explains that this build lacks them.
pub fn dispatch<V: ModelVisitor>(shape: &ModelShape, v: V) -> Result<V::Output, WeightsError> {
    let nh = shape.nh;
    let out = match shape.encoder {
        EncoderShape::Mlp { np, ne } => by_mlp!(v, nh, np, ne;
            (1, 16) (1, 32) (1, 64) (2, 16) (2, 32) (2, 64)
            (3, 16) (3, 32) (3, 64) (4, 16) (4, 32) (4, 64)),
        EncoderShape::Cnn {
            channels: CNN_C,
            c1: CNN_C1,
            k: CNN_K,
            side,
            ne,
        } => match (side, ne) {
            (480, 64) => by_nh!(v, nh, cnn<480, 121, 30, 8, 64>),
            (64, 4) => by_nh!(v, nh, cnn<64, 17, 4, 2, 4>),
            _ => None,
        },
        EncoderShape::Cnn { .. } => None,
    };
    out.ok_or_else(|| {
        WeightsError(format!(
            "unsupported model shape (NH = {nh}, encoder {}): {}",
            shape.encoder.describe(),
            supported_text()
        ))
    })
}

/// Calls `v` with horizon `t`, or explains which horizons this build supports.
pub fn with_horizon<V: HorizonVisitor>(t: usize, v: V) -> Result<V::Output, WeightsError> {
    Ok(match t {
        10 => v.run::<10, 11>(),
        20 => v.run::<20, 21>(),
        40 => v.run::<40, 41>(),
        55 => v.run::<55, 56>(),
        80 => v.run::<80, 81>(),
        100 => v.run::<100, 101>(),
        _ => {
            return Err(WeightsError(format!(
                "horizon {t} is not supported by this build's closed loop (supported: {HORIZONS:?})"
            )));
        }
    })
}
