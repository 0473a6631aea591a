//! The typed closed loop: decode at the blob's const generics, reset, step, plant.

use super::inputs::EncoderInput;
use crate::task::planes;
use crate::tfw::dispatch::{
    CNN_C, CNN_C1, HorizonVisitor, HostCnn, ModelVisitor, dispatch, with_horizon,
};
use crate::tfw::{HOST_CAP, HOST_NS, HOST_NT, HostState, TfwFile, WeightsError, lstm_pack, packed};
use tfstl::controller::Strategy;
use tfstl::dynamics::Dynamics;
use tfstl::encoder::{CnnScratch, MlpEncoder, MlpEncoderTape};
use tfstl::model::{EnvEncoder, Model, NU, NX};
use tfstl::robustness::{TrajectoryBuffers, robustness};
use tfstl::stl::Mode;
use tfstl::weights::{AlignedBlob, decode};

/// Disturbance samples the controller state holds (TF* refuses a blob that asks for more, at
/// reset).
pub const MAX_SAMPLES: usize = 64;

/// One episode's inputs.
pub struct Episode<'a> {
    /// Initial state.
    pub x0: [f32; NX],
    /// Environment parameters.
    pub env: &'a [f32],
    /// Encoder input.
    pub input: &'a EncoderInput,
    /// Disturbance per step.
    pub w: &'a [[f32; NU]],
    /// Strategy.
    pub strategy: Strategy,
    /// Controller seed.
    pub seed: u64,
}

type Out = Result<super::Episode, String>;

/// Runs `e` with the blob's model.
pub fn run(f: &TfwFile, e: &Episode<'_>) -> Result<super::Episode, WeightsError> {
    let blob = AlignedBlob::new(&f.bytes);
    dispatch(
        &f.shape,
        V {
            blob: blob.bytes(),
            e,
        },
    )?
    .map_err(WeightsError)
}

struct V<'a> {
    blob: &'a [u8],
    e: &'a Episode<'a>,
}

impl ModelVisitor for V<'_> {
    type Output = Out;

    fn mlp<const NP: usize, const NE: usize, const NH: usize>(self) -> Out {
        let d = decode::<MlpEncoder<NP, NE>, NH, NE, HOST_CAP, HOST_NS, HOST_NT>(self.blob)
            .map_err(|e| e.to_string())?;
        let EncoderInput::Params(p) = self.e.input else {
            return Err("the MLP encoder reads a parameter vector".into());
        };
        let p: [f32; NP] = p[..]
            .try_into()
            .map_err(|_| "parameter count".to_string())?;
        let mut scratch = MlpEncoderTape::zeros();
        let pack = lstm_pack(&d.model);
        episode(&packed(&d.model, &pack), &p, &mut scratch, self.e)
    }

    fn cnn<
        const S: usize,
        const S1: usize,
        const SP: usize,
        const S2: usize,
        const NE: usize,
        const NH: usize,
    >(
        self,
    ) -> Out {
        let d = decode::<HostCnn<S, S1, SP, S2, NE>, NH, NE, HOST_CAP, HOST_NS, HOST_NT>(self.blob)
            .map_err(|e| e.to_string())?;
        let EncoderInput::Image(px) = self.e.input else {
            return Err("the CNN encoder reads an image".into());
        };
        let img = planes::<_, CNN_C, S>(px, |p| p).ok_or_else(|| "image size".to_string())?;
        let mut scratch: Box<CnnScratch<CNN_C1, S1, SP>> = Box::new(CnnScratch::zeros());
        let pack = lstm_pack(&d.model);
        episode(&packed(&d.model, &pack), &*img, &mut *scratch, self.e)
    }
}

fn episode<E: EnvEncoder<NE>, const NH: usize, const NE: usize>(
    model: &Model<'_, E, NH, NE, HOST_CAP, HOST_NS, HOST_NT>,
    input: &E::Input,
    scratch: &mut E::Scratch,
    e: &Episode<'_>,
) -> Out {
    let l = Loop {
        model,
        input,
        scratch,
        e,
    };
    with_horizon(model.config.horizon as usize, l).map_err(|e| e.0)?
}

struct Loop<'m, 'a, E: EnvEncoder<NE>, const NH: usize, const NE: usize> {
    model: &'m Model<'a, E, NH, NE, HOST_CAP, HOST_NS, HOST_NT>,
    input: &'m E::Input,
    scratch: &'m mut E::Scratch,
    e: &'m Episode<'m>,
}

impl<E: EnvEncoder<NE>, const NH: usize, const NE: usize> HorizonVisitor
    for Loop<'_, '_, E, NH, NE>
{
    type Output = Out;

    fn run<const T: usize, const N: usize>(self) -> Out {
        let (model, e) = (self.model, self.e);
        let ctl = model.controller(e.strategy);
        let mut st: Box<HostState<NH, T, N, MAX_SAMPLES>> = Box::new(HostState::new());
        model
            .reset(
                &ctl,
                &mut st,
                e.env,
                self.input,
                &e.x0,
                e.seed,
                self.scratch,
            )
            .map_err(|er| format!("cannot start the episode: {er}"))?;
        let bike = &model.config.dynamics;
        let mut x = e.x0;
        let mut states = vec![x];
        let mut controls = Vec::with_capacity(e.w.len());
        for (t, w) in e.w.iter().enumerate() {
            let (u, _) = ctl
                .step(&mut st, &x)
                .map_err(|er| format!("step {t}: {er}"))?;
            x = bike.step(&x, &bike.actuate(&u, w));
            controls.push(u);
            states.push(x);
        }
        let mut buf: Box<TrajectoryBuffers<NX, N, HOST_NS, HOST_CAP>> =
            Box::new(TrajectoryBuffers::new());
        let rho = robustness(
            &model.config.formula,
            st.signals(),
            &states,
            &[],
            Mode::Exact,
            &mut buf,
        )
        .map_err(|er| format!("robustness: {er}"))?;
        Ok(super::Episode {
            states,
            controls,
            rho,
        })
    }
}
