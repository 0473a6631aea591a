//! Tensor names and shapes of a model, in [`crate::nn::ParamSet`] order, and the in-place
//! reader that turns named byte strings into typed weight views.

use super::BlobError;
use super::wire::{MAX_RANK, MAX_TENSORS, TensorWire};
use crate::model::{NU, NX};

/// Tensor names of the MLP encoder.
pub const MLP_ENCODER: [&str; 4] = ["enc.l0.w", "enc.l0.b", "enc.l1.w", "enc.l1.b"];
/// Tensor names of the CNN encoder.
pub const CNN_ENCODER: [&str; 8] = [
    "cnn.conv1.w",
    "cnn.conv1.b",
    "cnn.bn.weight",
    "cnn.bn.bias",
    "cnn.bn.mean",
    "cnn.bn.var",
    "cnn.conv2.w",
    "cnn.conv2.b",
];
/// Tensor names of the init nets (h then c).
pub const INIT: [&str; 14] = [
    "init.h.l0.wa",
    "init.h.l0.wb",
    "init.h.l0.b",
    "init.h.l1.w",
    "init.h.l1.b",
    "init.h.l2.w",
    "init.h.l2.b",
    "init.c.l0.wa",
    "init.c.l0.wb",
    "init.c.l0.b",
    "init.c.l1.w",
    "init.c.l1.b",
    "init.c.l2.w",
    "init.c.l2.b",
];
/// Tensor names of the LSTM.
pub const LSTM: [&str; 4] = ["lstm.w_ih", "lstm.w_hh", "lstm.b_ih", "lstm.b_hh"];
/// Tensor names of the head.
pub const HEAD: [&str; 2] = ["head.w", "head.b"];

/// Largest magnitude of a weight: trained weights are of order 1, and with every weight and
/// state within bounds the forward passes stay finite (products of weights near `f32::MAX`
/// with states would sum infinities of both signs to NaN).
pub const TENSOR_LIMIT: f32 = 1e6;

/// A tensor shape.
pub type Shape = heapless::Vec<u32, MAX_RANK>;

pub(crate) fn shape(dims: &[usize]) -> Shape {
    dims.iter().map(|&d| d as u32).collect()
}

/// Shapes of the init-net tensors (same order as [`INIT`]).
pub fn init_shapes(ne: usize, nh: usize) -> [Shape; 14] {
    let net = [
        shape(&[ne, nh]),
        shape(&[NX, nh]),
        shape(&[nh]),
        shape(&[nh, nh]),
        shape(&[nh]),
        shape(&[nh, nh]),
        shape(&[nh]),
    ];
    core::array::from_fn(|i| net[i % 7].clone())
}

/// Shapes of the LSTM tensors (same order as [`LSTM`]).
pub fn lstm_shapes(nh: usize) -> [Shape; 4] {
    [
        shape(&[NX, 4, nh]),
        shape(&[nh, 4, nh]),
        shape(&[4, nh]),
        shape(&[4, nh]),
    ]
}

/// Shapes of the head tensors (same order as [`HEAD`]).
pub fn head_shapes(nh: usize) -> [Shape; 2] {
    [shape(&[nh, NU]), shape(&[NU])]
}

/// Shapes of the MLP encoder tensors (same order as [`MLP_ENCODER`]).
pub fn mlp_shapes(np: usize, ne: usize) -> [Shape; 4] {
    [
        shape(&[np, ne]),
        shape(&[ne]),
        shape(&[ne, ne]),
        shape(&[ne]),
    ]
}

/// Shapes of the CNN encoder tensors (same order as [`CNN_ENCODER`]).
pub fn cnn_shapes(c: usize, c1: usize, k: usize) -> [Shape; 8] {
    [
        shape(&[c1, c, k, k]),
        shape(&[c1]),
        shape(&[c1]),
        shape(&[c1]),
        shape(&[c1]),
        shape(&[c1]),
        shape(&[c1, k, k]),
        shape(&[1]),
    ]
}

/// The tensors of a body, read in place: the postcard sequence is walked on demand instead of
/// collected, so decoding needs no table of [`MAX_TENSORS`] entries on the stack.
#[derive(Clone, Copy, Debug)]
pub struct TensorList<'a> {
    /// The first element's bytes onwards.
    bytes: &'a [u8],
    /// Elements.
    count: usize,
}

impl<'a> TensorList<'a> {
    /// Parses the sequence at the start of `bytes` (postcard: a varint count, then the
    /// elements); [`BlobError::Malformed`] when an element does not parse or there are more
    /// than [`MAX_TENSORS`] — the same blobs a `heapless::Vec<TensorWire, MAX_TENSORS>` rejects.
    pub fn parse(bytes: &'a [u8]) -> Result<Self, BlobError> {
        let (count, bytes) =
            postcard::take_from_bytes::<u32>(bytes).map_err(|_| BlobError::Malformed)?;
        let count = count as usize;
        if count > MAX_TENSORS {
            return Err(BlobError::Malformed);
        }
        let list = TensorList { bytes, count };
        // `iter` stops at the first element that does not parse.
        if list.iter().count() != count {
            return Err(BlobError::Malformed);
        }
        Ok(list)
    }

    /// Number of tensors.
    pub fn len(&self) -> usize {
        self.count
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// The tensors in blob order.
    pub fn iter(&self) -> impl Iterator<Item = TensorWire<'a>> + use<'a> {
        let mut rest = self.bytes;
        (0..self.count).map_while(move |_| {
            let (t, r) = postcard::take_from_bytes::<TensorWire<'a>>(rest).ok()?;
            rest = r;
            Some(t)
        })
    }
}

/// Reads typed views out of a body's tensors, checking name, shape, alignment, finiteness and
/// range, and that every tensor is used exactly once.
pub struct TensorReader<'a> {
    list: TensorList<'a>,
    /// Bit `i`: tensor `i` was read (a [`TensorList`] has at most [`MAX_TENSORS`] < 64).
    used: u64,
}

const _: () = assert!(MAX_TENSORS < 64);

impl<'a> TensorReader<'a> {
    /// Wraps the tensors of a body; rejects duplicate names.
    pub fn new(list: TensorList<'a>) -> Result<Self, BlobError> {
        for (i, t) in list.iter().enumerate() {
            if list.iter().take(i).any(|u| u.name == t.name) {
                return Err(BlobError::DuplicateTensor);
            }
        }
        Ok(TensorReader { list, used: 0 })
    }

    /// The tensor `name` as `&A` (a nested `f32` array) of shape `dims`.
    pub fn get<A: bytemuck::Pod>(
        &mut self,
        name: &'static str,
        dims: &[usize],
    ) -> Result<&'a A, BlobError> {
        let (i, t) = self
            .list
            .iter()
            .enumerate()
            .find(|(_, t)| t.name == name)
            .ok_or(BlobError::MissingTensor { name })?;
        let count = dims.iter().product::<usize>();
        let ok_shape = t.shape.len() == dims.len()
            && t.shape.iter().zip(dims).all(|(&a, &b)| a as usize == b)
            && t.data.len() == count * 4
            && core::mem::size_of::<A>() == count * 4;
        if !ok_shape {
            return Err(BlobError::TensorShape { name });
        }
        let values = t
            .data
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]));
        for v in values {
            if !v.is_finite() {
                return Err(BlobError::NonFinite { name });
            }
            if v.abs() > TENSOR_LIMIT {
                return Err(BlobError::TensorRange { name });
            }
        }
        if cfg!(target_endian = "big") {
            return Err(BlobError::BigEndianHost);
        }
        let v =
            bytemuck::try_from_bytes::<A>(t.data).map_err(|_| BlobError::Misaligned { name })?;
        self.used |= 1 << i;
        Ok(v)
    }

    /// Errs when a tensor was not read.
    pub fn finish(&self) -> Result<(), BlobError> {
        let all = (1u64 << self.list.len()) - 1;
        if self.used != all {
            return Err(BlobError::UnexpectedTensor);
        }
        Ok(())
    }
}
