//! The two environment encoders as training sees them: what each caches per environment, its
//! forward to the code and its backward from the code adjoint, built on the runtime's own
//! `forward` / `vjp` (so what is trained is what is flashed).

use super::TrainError;
use crate::task::{Env, TASK_CAP, TASK_NS, TASK_NT, Task};
use tfstl::encoder::{CnnParams, CnnScratch, MlpEncoder, MlpEncoderParams, MlpEncoderTape};
use tfstl::model::{EnvEncoder, Model, ModelConfig, ModelParams};
use tfstl::weights::{BlobEncoder, EncoderLayout};

/// The model type training and evaluation use for encoder `E`.
pub type TaskModel<'a, E, const NH: usize, const NE: usize> =
    Model<'a, <E as TrainEncoder<NE>>::View<'a>, NH, NE, TASK_CAP, TASK_NS, TASK_NT>;

/// An environment encoder with code size `NE`, as the trainer drives it.
pub trait TrainEncoder<const NE: usize>: 'static {
    /// Owned weights (also the gradient accumulator).
    type Params: EncoderLayout + Clone + Send + Sync + std::fmt::Debug;
    /// What is cached per environment (parameter vector, rendered image).
    type Input: Send + Sync;
    /// Intermediates of one forward, read by the backward.
    type Tape: Send;
    /// The runtime's read-only view.
    type View<'a>: EnvEncoder<NE> + BlobEncoder<'a, NE> + Sync;
    /// Image side written into the blob (0 for the MLP).
    const IMAGE: u16;

    /// Zero weights.
    fn zeros() -> Self::Params;
    /// The cached input for `env`.
    fn input(task: &Task, env: &Env) -> Result<Self::Input, TrainError>;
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
    fn model<'a, const NH: usize>(
        p: &'a ModelParams<Self::Params, NH, NE>,
        config: ModelConfig<TASK_CAP, TASK_NS, TASK_NT>,
    ) -> TaskModel<'a, Self, NH, NE>
    where
        Self: Sized;
}

/// The MLP encoder over the task's single environment parameter (`[x_cov]`).
pub struct Mlp<const NE: usize>;

impl<const NE: usize> TrainEncoder<NE> for Mlp<NE> {
    type Params = MlpEncoderParams<1, NE>;
    type Input = [f32; 1];
    type Tape = MlpEncoderTape<NE>;
    type View<'a> = MlpEncoder<'a, 1, NE>;
    const IMAGE: u16 = 0;

    fn zeros() -> Self::Params {
        MlpEncoderParams::zeros()
    }

    fn input(task: &Task, env: &Env) -> Result<[f32; 1], TrainError> {
        let p = task.env_params(env);
        <[f32; 1]>::try_from(p.as_slice()).map_err(|_| {
            TrainError::Unsupported(format!(
                "the MLP encoder reads one environment parameter, task `{}` has {}",
                task.name(),
                p.len()
            ))
        })
    }

    fn tape() -> Self::Tape {
        MlpEncoderTape::zeros()
    }

    fn forward(p: &Self::Params, input: &[f32; 1], tape: &mut Self::Tape) -> [f32; NE] {
        p.view().forward(input, tape);
        tape.code
    }

    fn backward(
        p: &Self::Params,
        input: &[f32; 1],
        tape: &mut Self::Tape,
        dcode: &[f32; NE],
        grad: &mut Self::Params,
    ) {
        p.view().vjp(input, tape, dcode, None, Some(grad));
    }

    fn model<'a, const NH: usize>(
        p: &'a ModelParams<Self::Params, NH, NE>,
        config: ModelConfig<TASK_CAP, TASK_NS, TASK_NT>,
    ) -> TaskModel<'a, Self, NH, NE> {
        p.model(config)
    }
}

use crate::tfw::dispatch::HostCnn;
pub use crate::tfw::dispatch::{CNN_C, CNN_C1, CNN_K};

/// The paper's CNN over a `4 × S × S` rendered image (conv1 side `S1`, pool side `SP`, code
/// side `S2`, `NE = S2²`).
pub struct CnnEnc<const S: usize, const S1: usize, const SP: usize, const S2: usize>;

impl<const S: usize, const S1: usize, const SP: usize, const S2: usize, const NE: usize>
    TrainEncoder<NE> for CnnEnc<S, S1, SP, S2>
{
    type Params = CnnParams<CNN_C, CNN_C1, CNN_K>;
    type Input = Box<[[[u8; S]; S]; CNN_C]>;
    type Tape = Box<CnnScratch<CNN_C1, S1, SP>>;
    type View<'a> = HostCnn<'a, S, S1, SP, S2, NE>;
    const IMAGE: u16 = S as u16;

    fn zeros() -> Self::Params {
        CnnParams::zeros()
    }

    fn input(task: &Task, env: &Env) -> Result<Self::Input, TrainError> {
        let img = task.render(env, S)?;
        img.to_array::<CNN_C, S>().ok_or_else(|| {
            TrainError::Unsupported(format!(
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

    fn model<'a, const NH: usize>(
        p: &'a ModelParams<Self::Params, NH, NE>,
        config: ModelConfig<TASK_CAP, TASK_NS, TASK_NT>,
    ) -> TaskModel<'a, Self, NH, NE> {
        p.model::<S, S1, SP, S2, TASK_CAP, TASK_NS, TASK_NT>(config)
    }
}
