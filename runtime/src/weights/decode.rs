//! Blob bytes → a [`Model`] whose weights are views into the blob. No heap, no panics.

use super::header::{HEADER_LEN, Header, ShapeKey, encoder_kind};
use super::tensors::{CNN_ENCODER, HEAD, INIT, LSTM, MLP_ENCODER, TensorList, TensorReader};
use super::wire::{BodyHead, Provenance};
use super::{BlobError, ShapeField};
use crate::dynamics::Dynamics;
use crate::encoder::{Cnn, InitNet, InitState, MlpEncoder};
use crate::model::{EnvEncoder, Model, ModelConfig, NU, NX};
use crate::nn::{ConcatDense, Dense, Lstm};
use crate::policy::Policy;

/// An encoder the blob format knows: its kind code, input size and how to read it.
pub trait BlobEncoder<'a, const NE: usize>: EnvEncoder<NE> + Sized {
    /// [`encoder_kind`] code.
    const KIND: u8;
    /// Parameter-vector length (MLP) or channels (CNN).
    const ENV_IN: u16;
    /// Image side (CNN) or 0.
    const IMAGE: u16;
    /// Reads the encoder's tensors.
    fn read(t: &mut TensorReader<'a>) -> Result<Self, BlobError>;
}

fn dense<'a, const NI: usize, const NO: usize>(
    t: &mut TensorReader<'a>,
    w: &'static str,
    b: &'static str,
) -> Result<Dense<'a, NI, NO>, BlobError> {
    Ok(Dense {
        w: t.get(w, &[NI, NO])?,
        b: t.get(b, &[NO])?,
    })
}

impl<'a, const NP: usize, const NE: usize> BlobEncoder<'a, NE> for MlpEncoder<'a, NP, NE> {
    const KIND: u8 = encoder_kind::MLP;
    const ENV_IN: u16 = NP as u16;
    const IMAGE: u16 = 0;

    fn read(t: &mut TensorReader<'a>) -> Result<Self, BlobError> {
        let n = MLP_ENCODER;
        Ok(MlpEncoder {
            l0: dense(t, n[0], n[1])?,
            l1: dense(t, n[2], n[3])?,
        })
    }
}

impl<
    'a,
    const C: usize,
    const S: usize,
    const C1: usize,
    const K: usize,
    const S1: usize,
    const SP: usize,
    const S2: usize,
    const NE: usize,
> BlobEncoder<'a, NE> for Cnn<'a, C, S, C1, K, S1, SP, S2, NE>
{
    const KIND: u8 = encoder_kind::CNN;
    const ENV_IN: u16 = C as u16;
    const IMAGE: u16 = S as u16;

    fn read(t: &mut TensorReader<'a>) -> Result<Self, BlobError> {
        let n = CNN_ENCODER;
        let cnn = Cnn {
            conv1_w: t.get(n[0], &[C1, C, K, K])?,
            conv1_b: t.get(n[1], &[C1])?,
            bn_weight: t.get(n[2], &[C1])?,
            bn_bias: t.get(n[3], &[C1])?,
            bn_mean: t.get(n[4], &[C1])?,
            bn_var: t.get(n[5], &[C1])?,
            conv2_w: t.get(n[6], &[C1, K, K])?,
            conv2_b: t.get(n[7], &[1])?,
        };
        // A variance below zero would take the square root of a negative number.
        if cnn.bn_var.iter().any(|&v| v < 0.0) {
            return Err(BlobError::TensorRange { name: n[5] });
        }
        Ok(cnn)
    }
}

fn init_net<'a, const NE: usize, const NH: usize>(
    t: &mut TensorReader<'a>,
    n: &[&'static str],
) -> Result<InitNet<'a, NE, NX, NH>, BlobError> {
    Ok(InitNet {
        l0: ConcatDense {
            wa: t.get(n[0], &[NE, NH])?,
            wb: t.get(n[1], &[NX, NH])?,
            b: t.get(n[2], &[NH])?,
        },
        l1: dense(t, n[3], n[4])?,
        l2: dense(t, n[5], n[6])?,
    })
}

/// A decoded blob.
#[derive(Clone, Debug)]
pub struct Decoded<
    'a,
    E,
    const NH: usize,
    const NE: usize,
    const CAP: usize,
    const NS: usize,
    const NT: usize,
> {
    /// The header.
    pub header: Header,
    /// The model, viewing the blob's tensors.
    pub model: Model<'a, E, NH, NE, CAP, NS, NT>,
    /// Who made it.
    pub provenance: Provenance<'a>,
}

fn expect(field: ShapeField, expected: usize, found: u16) -> Result<(), BlobError> {
    if expected == found as usize {
        Ok(())
    } else {
        Err(BlobError::ShapeMismatch {
            field,
            expected: expected as u32,
            found: found as u32,
        })
    }
}

fn fits(field: ShapeField, capacity: usize, found: u16) -> Result<(), BlobError> {
    if found as usize <= capacity {
        Ok(())
    } else {
        Err(BlobError::CapacityExceeded {
            field,
            capacity: capacity as u32,
            found: found as u32,
        })
    }
}

/// Checks a shape key against the types a firmware was built for.
pub fn check_key<
    'a,
    E: BlobEncoder<'a, NE>,
    const NH: usize,
    const NE: usize,
    const CAP: usize,
    const NS: usize,
    const NT: usize,
>(
    k: &ShapeKey,
) -> Result<(), BlobError> {
    expect(ShapeField::Nx, NX, k.nx)?;
    expect(ShapeField::Nu, NU, k.nu)?;
    expect(ShapeField::Nh, NH, k.nh)?;
    expect(ShapeField::Encoder, E::KIND as usize, k.encoder as u16)?;
    expect(ShapeField::EnvIn, E::ENV_IN as usize, k.env_in)?;
    expect(ShapeField::Image, E::IMAGE as usize, k.image)?;
    expect(ShapeField::Code, NE, k.code)?;
    fits(ShapeField::Nodes, CAP, k.nodes)?;
    fits(ShapeField::Signals, NS, k.signals)?;
    fits(ShapeField::Terms, NT, k.terms)
}

/// Decodes and validates a blob: header (magic, version, CRC), shape key against the type
/// parameters, length, body CRC, the postcard body, the configuration
/// ([`ModelConfig::check`]), and every tensor (name, shape, finiteness, range, alignment). A
/// blob that decodes runs: [`Model::reset`] and the controller's steps from valid inputs do
/// not fail on anything the blob carries. The weights are not copied: `blob` must start at a
/// 16-byte-aligned address for the tensors to be viewed in place (otherwise
/// [`BlobError::Misaligned`]).
pub fn decode<
    'a,
    E: BlobEncoder<'a, NE>,
    const NH: usize,
    const NE: usize,
    const CAP: usize,
    const NS: usize,
    const NT: usize,
>(
    blob: &'a [u8],
) -> Result<Decoded<'a, E, NH, NE, CAP, NS, NT>, BlobError> {
    let header = Header::parse(blob)?;
    check_key::<E, NH, NE, CAP, NS, NT>(&header.key)?;
    let rest = &blob[HEADER_LEN..];
    let len = header.body_len as usize;
    if rest.len() < len {
        return Err(BlobError::Truncated {
            needed: (HEADER_LEN + len) as u32,
            available: blob.len() as u32,
        });
    }
    if rest.len() > len {
        return Err(BlobError::TrailingBytes {
            extra: (rest.len() - len) as u32,
        });
    }
    let crc = super::header::CRC.checksum(rest);
    if crc != header.body_crc {
        return Err(BlobError::BodyChecksum {
            expected: header.body_crc,
            found: crc,
        });
    }
    // The body is a `Body`; its tensor sequence is walked in place rather than collected.
    let (body, tensors): (BodyHead<'a, CAP, NS, NT>, _) =
        postcard::take_from_bytes(rest).map_err(|_| BlobError::Malformed)?;
    let tensors = TensorList::parse(tensors)?;
    let k = header.key;
    let consistent = [
        (ShapeField::Horizon, body.config.horizon as usize, k.horizon),
        (ShapeField::Nodes, body.config.formula.len(), k.nodes),
        (
            ShapeField::Signals,
            body.config.signals.base.len(),
            k.signals,
        ),
        (ShapeField::Terms, body.config.signals.terms.len(), k.terms),
    ];
    for (field, have, key) in consistent {
        if have != key as usize {
            return Err(BlobError::Inconsistent { field });
        }
    }
    let config: ModelConfig<CAP, NS, NT> = body.config.into();
    config.check().map_err(BlobError::Config)?;
    let mut t = TensorReader::new(tensors)?;
    let encoder = E::read(&mut t)?;
    let init = InitState {
        h: init_net(&mut t, &INIT[..7])?,
        c: init_net(&mut t, &INIT[7..])?,
    };
    let lstm = Lstm::new(
        t.get(LSTM[0], &[NX, 4, NH])?,
        t.get(LSTM[1], &[NH, 4, NH])?,
        t.get(LSTM[2], &[4, NH])?,
        t.get(LSTM[3], &[4, NH])?,
    );
    let head = dense(&mut t, HEAD[0], HEAD[1])?;
    t.finish()?;
    // `config.check` made the standardisation and the control box ones `Policy::check`
    // accepts.
    let (u_lo, u_hi) = config.dynamics.control_bounds();
    let policy = Policy {
        lstm,
        head,
        input: config.input,
        u_lo,
        u_hi,
    };
    Ok(Decoded {
        header,
        model: Model {
            encoder,
            init,
            policy,
            config,
        },
        provenance: body.provenance,
    })
}
