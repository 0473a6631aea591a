//! Owned tensors (our names, blob order) + configuration + provenance → blob bytes, through the
//! runtime's typed [`tfstl::weights::encode`] at the model's const generics; the result is
//! decoded again with [`tfstl::weights::decode`] before it is returned.

use crate::tfw::dispatch::{CNN_C, CNN_C1, CNN_K, ModelVisitor, dispatch};
use crate::tfw::{HOST_CAP, HOST_NS, HOST_NT, HostConfig, ModelShape, Tensor, WeightsError};
use tfstl::encoder::{Cnn, CnnParams, InitStateParams, MlpEncoder, MlpEncoderParams};
use tfstl::model::ModelParams;
use tfstl::nn::{DenseParams, LstmParams, ParamSet};
use tfstl::weights::{AlignedBlob, EncoderLayout, Provenance, decode, encode};

struct Build<'a> {
    tensors: &'a [Tensor],
    config: &'a HostConfig,
    provenance: Provenance<'a>,
}

impl Build<'_> {
    fn run<EP: EncoderLayout, const NH: usize, const NE: usize>(
        &self,
        encoder: EP,
        image: u16,
        check: fn(&[u8]) -> Result<(), tfstl::weights::BlobError>,
    ) -> Result<Vec<u8>, String> {
        let mut p = Box::new(ModelParams::<EP, NH, NE> {
            encoder,
            init: InitStateParams::zeros(),
            lstm: LstmParams::zeros(),
            head: DenseParams::zeros(),
        });
        let n = <ModelParams<EP, NH, NE> as ParamSet>::TENSORS;
        if self.tensors.len() != n {
            return Err(format!("{} tensors for a model of {n}", self.tensors.len()));
        }
        for (i, t) in self.tensors.iter().enumerate() {
            let dst = p.tensor_mut(i);
            if dst.len() != t.data.len() {
                return Err(format!(
                    "tensor {} has {} values, expected {}",
                    t.name,
                    t.data.len(),
                    dst.len()
                ));
            }
            dst.copy_from_slice(&t.data);
        }
        let bytes = encode(&*p, self.config, &self.provenance, image).map_err(|e| e.to_string())?;
        check(AlignedBlob::new(&bytes).bytes())
            .map_err(|e| format!("written blob does not decode: {e}"))?;
        Ok(bytes)
    }
}

fn check_mlp<const NP: usize, const NE: usize, const NH: usize>(
    b: &[u8],
) -> Result<(), tfstl::weights::BlobError> {
    decode::<MlpEncoder<NP, NE>, NH, NE, HOST_CAP, HOST_NS, HOST_NT>(b).map(|_| ())
}

fn check_cnn<
    const S: usize,
    const S1: usize,
    const SP: usize,
    const S2: usize,
    const NE: usize,
    const NH: usize,
>(
    b: &[u8],
) -> Result<(), tfstl::weights::BlobError> {
    decode::<Cnn<CNN_C, S, CNN_C1, CNN_K, S1, SP, S2, NE>, NH, NE, HOST_CAP, HOST_NS, HOST_NT>(b)
        .map(|_| ())
}

impl ModelVisitor for Build<'_> {
    type Output = Result<Vec<u8>, String>;

    fn mlp<const NP: usize, const NE: usize, const NH: usize>(self) -> Self::Output {
        self.run::<MlpEncoderParams<NP, NE>, NH, NE>(
            MlpEncoderParams::zeros(),
            0,
            check_mlp::<NP, NE, NH>,
        )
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
    ) -> Self::Output {
        self.run::<CnnParams<CNN_C, CNN_C1, CNN_K>, NH, NE>(
            CnnParams::zeros(),
            S as u16,
            check_cnn::<S, S1, SP, S2, NE, NH>,
        )
    }
}

/// The blob for `tensors` (our names, blob order, already checked against `shape`).
pub fn build_blob(
    shape: &ModelShape,
    tensors: &[Tensor],
    config: &HostConfig,
    provenance: Provenance<'_>,
) -> Result<Vec<u8>, WeightsError> {
    let b = Build {
        tensors,
        config,
        provenance,
    };
    dispatch(shape, b)?.map_err(WeightsError)
}
