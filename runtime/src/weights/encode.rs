//! Writing blobs (host only, `std` feature).

use super::BlobError;
use super::header::{HEADER_LEN, Header, ShapeKey, VERSION, encoder_kind};
use super::tensors::{
    CNN_ENCODER, HEAD, INIT, LSTM, MLP_ENCODER, Shape, cnn_shapes, head_shapes, init_shapes,
    lstm_shapes, mlp_shapes,
};
use super::wire::{ConfigWire, MAX_TENSORS, Provenance, TENSOR_ALIGN};
use crate::encoder::{CnnParams, MlpEncoderParams};
use crate::model::{ModelConfig, ModelParams, NU, NX};
use crate::nn::ParamSet;
use std::vec::Vec;

/// What the blob format needs to know about owned encoder parameters.
pub trait EncoderLayout: ParamSet {
    /// [`encoder_kind`] code.
    const KIND: u8;
    /// Parameter-vector length (MLP) or channels (CNN).
    const ENV_IN: u16;
    /// Tensor names in [`ParamSet`] order.
    fn names() -> &'static [&'static str];
    /// Tensor shapes in [`ParamSet`] order.
    fn shapes() -> Vec<Shape>;
}

impl<const NP: usize, const NE: usize> EncoderLayout for MlpEncoderParams<NP, NE> {
    const KIND: u8 = encoder_kind::MLP;
    const ENV_IN: u16 = NP as u16;
    fn names() -> &'static [&'static str] {
        &MLP_ENCODER
    }
    fn shapes() -> Vec<Shape> {
        mlp_shapes(NP, NE).to_vec()
    }
}

impl<const C: usize, const C1: usize, const K: usize> EncoderLayout for CnnParams<C, C1, K> {
    const KIND: u8 = encoder_kind::CNN;
    const ENV_IN: u16 = C as u16;
    fn names() -> &'static [&'static str] {
        &CNN_ENCODER
    }
    fn shapes() -> Vec<Shape> {
        cnn_shapes(C, C1, K).to_vec()
    }
}

fn push_varint(out: &mut Vec<u8>, mut v: usize) {
    loop {
        let b = (v & 0x7f) as u8;
        v >>= 7;
        if v == 0 {
            out.push(b);
            return;
        }
        out.push(b | 0x80);
    }
}

fn postcard_into<T: serde::Serialize>(out: &mut Vec<u8>, v: &T) -> Result<(), BlobError> {
    let bytes = postcard::to_allocvec(v).map_err(|_| BlobError::Malformed)?;
    out.extend_from_slice(&bytes);
    Ok(())
}

/// Writes the blob for `params` and `config`. `image` is the CNN's image side (0 for the MLP
/// encoder). The result decodes with [`super::decode`] for the matching types.
pub fn encode<
    EP: EncoderLayout,
    const NH: usize,
    const NE: usize,
    const CAP: usize,
    const NS: usize,
    const NT: usize,
>(
    params: &ModelParams<EP, NH, NE>,
    config: &ModelConfig<CAP, NS, NT>,
    provenance: &Provenance<'_>,
    image: u16,
) -> Result<Vec<u8>, BlobError> {
    config.check().map_err(BlobError::Config)?;
    let mut names: Vec<&'static str> = EP::names().to_vec();
    names.extend_from_slice(&INIT);
    names.extend_from_slice(&LSTM);
    names.extend_from_slice(&HEAD);
    let mut shapes = EP::shapes();
    shapes.extend(init_shapes(NE, NH));
    shapes.extend(lstm_shapes(NH));
    shapes.extend(head_shapes(NH));
    let count = <ModelParams<EP, NH, NE> as ParamSet>::TENSORS;
    if names.len() != count || shapes.len() != count || count > MAX_TENSORS {
        return Err(BlobError::TooManyTensors);
    }
    for i in 0..count {
        if params.tensor(i).iter().any(|v| !v.is_finite()) {
            return Err(BlobError::NonFinite { name: names[i] });
        }
    }
    let mut tensors = Vec::with_capacity(count);
    for i in 0..count {
        let elems: usize = shapes[i].iter().map(|&d| d as usize).product();
        if elems != params.tensor(i).len() {
            return Err(BlobError::TensorShape { name: names[i] });
        }
        tensors.push((names[i], &shapes[i][..], params.tensor(i)));
    }
    let key = ShapeKey {
        nx: NX as u16,
        nu: NU as u16,
        nh: NH as u16,
        horizon: config.horizon,
        encoder: EP::KIND,
        env_in: EP::ENV_IN,
        image,
        code: NE as u16,
        nodes: config.formula.len() as u16,
        signals: config.signals.base.len() as u16,
        terms: config.signals.terms.len() as u16,
    };
    write_blob(&key, &ConfigWire::from(config), provenance, &tensors)
}

/// Writes a blob from its parts without checking them against any model type: the building
/// block of [`encode`], and of tests and tools that need deliberately unusual blobs.
pub fn write_blob<const CAP: usize, const NS: usize, const NT: usize>(
    key: &ShapeKey,
    config: &ConfigWire<CAP, NS, NT>,
    provenance: &Provenance<'_>,
    tensors: &[(&str, &[u32], &[f32])],
) -> Result<Vec<u8>, BlobError> {
    if tensors.len() > MAX_TENSORS {
        return Err(BlobError::TooManyTensors);
    }
    let mut body = Vec::new();
    postcard_into(&mut body, config)?;
    postcard_into(&mut body, provenance)?;
    push_varint(&mut body, tensors.len());
    for &(name, shape, data) in tensors {
        postcard_into(&mut body, &name)?;
        postcard_into(&mut body, &shape)?;
        let mut len_bytes = Vec::new();
        push_varint(&mut len_bytes, data.len() * 4);
        // The pad string costs one length byte plus `p` zero bytes; choose `p` so the data
        // land on a TENSOR_ALIGN boundary of the whole blob.
        let at = HEADER_LEN + body.len() + 1 + len_bytes.len();
        let p = (TENSOR_ALIGN - at % TENSOR_ALIGN) % TENSOR_ALIGN;
        body.push(p as u8);
        body.extend(core::iter::repeat_n(0u8, p));
        body.extend_from_slice(&len_bytes);
        for v in data {
            body.extend_from_slice(&v.to_le_bytes());
        }
    }
    let header = Header {
        version: VERSION,
        key: *key,
        body_len: body.len() as u32,
        body_crc: super::header::CRC.checksum(&body),
    };
    let mut out = Vec::with_capacity(HEADER_LEN + body.len());
    out.extend_from_slice(&header.to_bytes());
    out.extend_from_slice(&body);
    Ok(out)
}

/// A copy of blob bytes at a 16-byte aligned address, so [`super::decode`] can view its
/// tensors in place on the host.
#[derive(Clone, Debug)]
pub struct AlignedBlob {
    words: Vec<u128>,
    len: usize,
}

impl AlignedBlob {
    /// Copies `bytes`.
    pub fn new(bytes: &[u8]) -> Self {
        let mut words = std::vec![0u128; bytes.len().div_ceil(16)];
        bytemuck::cast_slice_mut::<u128, u8>(&mut words)[..bytes.len()].copy_from_slice(bytes);
        AlignedBlob {
            words,
            len: bytes.len(),
        }
    }

    /// The bytes.
    pub fn bytes(&self) -> &[u8] {
        &bytemuck::cast_slice::<u128, u8>(&self.words)[..self.len]
    }
}
