//! The typed side of `inspect`: does the blob decode with the runtime's types in this build,
//! and how large is its encoder's scratch.

use crate::tfw::dispatch::{CNN_C, CNN_C1, CNN_K, HostCnn, ModelVisitor, dispatch};
use crate::tfw::{HOST_CAP, HOST_NS, HOST_NT, TfwFile};
use core::mem::size_of;
use tfstl::encoder::{CnnScratch, MlpEncoder, MlpEncoderTape};
use tfstl::weights::{AlignedBlob, decode};

/// What the typed probe found.
pub struct Probe {
    /// `ok (…)` or the decode error / unsupported-shape message.
    pub decode: String,
    /// `size_of` of the encoder's scratch type.
    pub encoder_scratch: Option<usize>,
}

struct P<'a>(&'a [u8]);

impl ModelVisitor for P<'_> {
    type Output = Probe;

    fn mlp<const NP: usize, const NE: usize, const NH: usize>(self) -> Probe {
        let r = decode::<MlpEncoder<NP, NE>, NH, NE, HOST_CAP, HOST_NS, HOST_NT>(self.0);
        Probe {
            decode: r.map_or_else(
                |e| e.to_string(),
                |_| format!("ok as Model<MlpEncoder<{NP}, {NE}>, NH = {NH}>"),
            ),
            encoder_scratch: Some(size_of::<MlpEncoderTape<NE>>()),
        }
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
    ) -> Probe {
        let r = decode::<HostCnn<S, S1, SP, S2, NE>, NH, NE, HOST_CAP, HOST_NS, HOST_NT>(self.0);
        Probe {
            decode: r.map_or_else(
                |e| e.to_string(),
                |_| format!("ok as Model<Cnn<{CNN_C}, {S}, {CNN_C1}, {CNN_K}, {S1}, {SP}, {S2}, {NE}>, NH = {NH}>"),
            ),
            encoder_scratch: Some(size_of::<CnnScratch<CNN_C1, S1, SP>>()),
        }
    }
}

/// Runs the typed decode of `f` where this build has its shape.
pub fn probe(f: &TfwFile) -> Probe {
    let a = AlignedBlob::new(&f.bytes);
    dispatch(&f.shape, P(a.bytes())).unwrap_or_else(|e| Probe {
        decode: e.0,
        encoder_scratch: None,
    })
}
