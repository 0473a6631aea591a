//! Owned tensors (our names, blob order) + configuration + provenance → blob bytes, through the
//! runtime's typed [`tfstl::weights::encode`] at the model's const generics
//! ([`crate::registry::dispatch`]); the result is decoded again with
//! [`tfstl::weights::decode`] before it is returned.

use crate::caps::{HOST_CAP, HOST_NS, HOST_NT};
use crate::registry::{Encoder, ShapeVisitor, dispatch};
use crate::tfw::{HostConfig, ModelShape, Tensor, WeightsError};
use tfstl::encoder::InitStateParams;
use tfstl::model::ModelParams;
use tfstl::nn::{DenseParams, LstmParams, ParamSet};
use tfstl::weights::{AlignedBlob, Provenance, decode, encode};

struct Build<'a> {
    tensors: &'a [Tensor],
    config: &'a HostConfig,
    provenance: Provenance<'a>,
}

impl ShapeVisitor for Build<'_> {
    type Output = Result<Vec<u8>, String>;

    fn visit<E: Encoder<NE>, const NE: usize, const NH: usize>(self) -> Self::Output {
        let mut p = Box::new(ModelParams::<E::Params, NH, NE> {
            encoder: E::zeros(),
            init: InitStateParams::zeros(),
            lstm: LstmParams::zeros(),
            head: DenseParams::zeros(),
        });
        let n = <ModelParams<E::Params, NH, NE> as ParamSet>::TENSORS;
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
        let bytes =
            encode(&*p, self.config, &self.provenance, E::IMAGE).map_err(|e| e.to_string())?;
        decode::<E::View<'_>, NH, NE, HOST_CAP, HOST_NS, HOST_NT>(AlignedBlob::new(&bytes).bytes())
            .map_err(|e| format!("written blob does not decode: {e}"))?;
        Ok(bytes)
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
