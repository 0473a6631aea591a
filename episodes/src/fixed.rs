//! The episode sets the firmware runs, with the capacities and blob paths of its two variants.
//!
//! Switching the firmware to trained weights is a one-line change of [`h32::BLOB`] /
//! [`h128::BLOB`] (and of `NE` if the trained blob's code size differs); the firmware's build
//! script reads these paths and can be overridden with `TFSTL_FW_BLOB_H32` /
//! `TFSTL_FW_BLOB_H128`.

use crate::Episode;
use core::f32::consts::FRAC_PI_2;
use tfstl::controller::{ControllerState, Strategy};
use tfstl::encoder::{MlpEncoder, MlpEncoderTape};
use tfstl::model::{Model, NU, NX};

/// Environment parameters (`[x_cov]`), the MLP encoder's input.
pub const NP: usize = 1;
/// Formula capacity: the coverage spec's 15 nodes exactly (each node costs two trace rows of
/// `N` samples in the robustness scratch).
pub const CAP: usize = 15;
/// Signal capacity.
pub const NS: usize = 4;
/// Signal-template terms.
pub const NT: usize = 2;
/// Horizon.
pub const T: usize = 55;
/// States per episode.
pub const N: usize = T + 1;
/// Disturbance-sample capacity (largest `M`).
pub const M: usize = 4;

/// A firmware model: MLP encoder over `[x_cov]`, hidden size `NH`, code size `NE`.
pub type FwModel<'a, const NH: usize, const NE: usize> =
    Model<'a, MlpEncoder<'a, NP, NE>, NH, NE, CAP, NS, NT>;
/// The controller state of a firmware model; with `S` checkpoints of `L` LSTM states in the
/// back-propagation tape (see `tfstl::rollout::Tape`), by default none, and `G` (0 or 1) gate
/// tapes of `W` steps (see `tfstl::rollout::GateTape`), by default none (and `W = 0`, so the
/// gate tape's code paths fold away).
pub type FwState<
    const NH: usize,
    const S: usize = 0,
    const L: usize = N,
    const G: usize = 0,
    const W: usize = 0,
> = ControllerState<NX, NU, NH, T, N, M, NS, CAP, S, L, 1, G, W>;
/// Encoder scratch.
pub type FwScratch<const NE: usize> = MlpEncoderTape<NE>;

const fn ep(
    x_cov: f32,
    x0: [f32; 4],
    strategy: Strategy,
    samples: u16,
    seed: u64,
    steps: u16,
) -> Episode {
    Episode {
        x_cov,
        x0,
        strategy,
        samples,
        seed,
        plant_seed: seed ^ 0x5eed_0000,
        steps,
    }
}

const FULL: u16 = T as u16;
const TF: Strategy = Strategy::Tf;
const S1: Strategy = Strategy::TfStar(1);
const S3: Strategy = Strategy::TfStar(3);

/// NH = 32.
pub mod h32 {
    use super::*;

    /// Hidden size.
    pub const NH: usize = 32;
    /// Code size.
    pub const NE: usize = 16;
    /// The controller state: a tape of 7 checkpoints and segments of 8 LSTM states (3.8 KB
    /// instead of 14.3 KB; one more LSTM evaluation per backward step, same bits).
    pub type State = FwState<NH, 7, 8>;
    /// The blob, relative to the repository root. Trained: `weights/coverage-h32.tfw`.
    pub const BLOB: &str = "weights/coverage-h32.tfw";
    /// Full-horizon episodes: TF in three environments (one out of distribution), TF*-1 and
    /// TF*-3 at M = 1 and M = 4.
    pub const EPISODES: &[Episode] = &[
        ep(2.5, [3.0, -3.0, FRAC_PI_2, 0.5], TF, 1, 11, FULL),
        ep(6.0, [6.5, -2.5, 1.2, 1.5], TF, 1, 12, FULL),
        ep(11.0, [5.0, -3.5, 2.0, 0.0], TF, 1, 13, FULL),
        ep(4.0, [4.0, -3.0, FRAC_PI_2, 1.0], S1, 1, 21, FULL),
        ep(4.0, [4.0, -3.0, FRAC_PI_2, 1.0], S3, 1, 22, FULL),
        ep(8.0, [7.0, -2.0, 1.8, 0.5], S1, 4, 23, FULL),
        ep(8.0, [7.0, -2.0, 1.8, 0.5], S3, 4, 24, FULL),
    ];
}

/// NH = 128 (the paper's size, with the parameter-vector encoder: the CNN's 4 × 480 × 480
/// image does not fit an MCU).
pub mod h128 {
    use super::*;

    /// Hidden size.
    pub const NH: usize = 128;
    /// Code size.
    pub const NE: usize = 16;
    /// The controller state: a tape of 7 checkpoints and segments of 8 LSTM states, and the
    /// gates of the last 37 steps (91 KB, against 56 KB for every state and no gates: the
    /// firmware fills 128 KiB of RAM to 232 B), so a backward pass at t = 0 recomputes the
    /// gates of 17 steps of 54, against all 54. With the feature `h128-full-gates` the gates
    /// of every step (125 KB; about 162 KiB of RAM in all): no backward pass recomputes a
    /// gate.
    pub type State = FwState<NH, CKPT, SEG, 1, GATE_STEPS>;
    /// Checkpoints of the tape.
    pub const CKPT: usize = 7;
    /// LSTM states per segment of the tape.
    pub const SEG: usize = 8;
    /// Steps of the gate tape.
    pub const GATE_STEPS: usize = if cfg!(feature = "h128-full-gates") {
        T - 1
    } else {
        37
    };
    /// The blob, relative to the repository root. Trained: a parameter-vector-encoder
    /// NH = 128 blob (`coverage-h128-cnn.tfw` carries the CNN, which the MCU cannot run).
    pub const BLOB: &str = "weights/dev/coverage-h128-init.tfw";
    /// TF over full episodes; TF*-n as short probes from t = 0, where the prediction horizon
    /// (55 steps) and so the step's work is largest.
    pub const EPISODES: &[Episode] = &[
        ep(2.5, [3.0, -3.0, FRAC_PI_2, 0.5], TF, 1, 11, FULL),
        ep(11.0, [5.0, -3.5, 2.0, 0.0], TF, 1, 13, FULL),
        ep(4.0, [4.0, -3.0, FRAC_PI_2, 1.0], S1, 1, 21, 3),
        ep(4.0, [4.0, -3.0, FRAC_PI_2, 1.0], S3, 1, 22, 3),
        ep(8.0, [7.0, -2.0, 1.8, 0.5], S1, 4, 23, 2),
        ep(8.0, [7.0, -2.0, 1.8, 0.5], S3, 4, 24, 1),
    ];
}
