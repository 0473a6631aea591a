//! The `.tfw` weights blob: one file carries everything a controller needs to run.
//!
//! Layout (the byte-level specification is `docs/blob-format.md` in the repository):
//!
//! ```text
//! 0   header  48 bytes, little-endian: magic \x89TFW, version, header length, shape key
//!             (NX, NU, NH, horizon, encoder kind/input/image/code, formula nodes, signals,
//!             template terms), body length, body CRC-32, header CRC-32
//! 48  body    postcard: configuration (bicycle, standardisation, horizon, spec, signal
//!             template, adaptation defaults), provenance, named tensors (LE f32, each
//!             16-byte aligned from the start of the blob)
//! ```
//!
//! [`decode`] never allocates and never panics; every failure is a [`BlobError`] that names
//! the check. The weights are viewed in place, so firmware can `include_bytes!` an aligned blob
//! and run from flash. With the `std` feature, `encode` writes blobs.
//!
//! Versioning: a reader accepts exactly the versions it lists (this one: 1); anything else —
//! newer or older — is [`BlobError::UnsupportedVersion`], never misread.

mod decode;
#[cfg(feature = "std")]
mod encode;
mod header;
pub mod tensors;
mod wire;

pub use decode::{BlobEncoder, Decoded, check_key, decode};
#[cfg(feature = "std")]
pub use encode::{AlignedBlob, EncoderLayout, encode, write_blob};
pub use header::{HEADER_LEN, Header, MAGIC, ShapeKey, VERSION, encoder_kind};
pub use wire::{Body, ConfigWire, MAX_RANK, MAX_TENSORS, Provenance, TENSOR_ALIGN, TensorWire};

use crate::model::ConfigError;
use core::fmt;

/// A field of the [`ShapeKey`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum ShapeField {
    /// State dimension.
    Nx,
    /// Control dimension.
    Nu,
    /// LSTM hidden size.
    Nh,
    /// Control steps per episode.
    Horizon,
    /// Encoder kind.
    Encoder,
    /// Encoder input size.
    EnvIn,
    /// Image side.
    Image,
    /// Code length.
    Code,
    /// Formula nodes.
    Nodes,
    /// Signals.
    Signals,
    /// Signal-template terms.
    Terms,
}

impl ShapeField {
    /// The field's name.
    pub const fn name(self) -> &'static str {
        match self {
            ShapeField::Nx => "state dimension",
            ShapeField::Nu => "control dimension",
            ShapeField::Nh => "hidden size",
            ShapeField::Horizon => "horizon",
            ShapeField::Encoder => "encoder kind",
            ShapeField::EnvIn => "encoder input size",
            ShapeField::Image => "image side",
            ShapeField::Code => "code size",
            ShapeField::Nodes => "formula nodes",
            ShapeField::Signals => "signals",
            ShapeField::Terms => "signal-template terms",
        }
    }
}

/// Why a blob was rejected.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum BlobError {
    /// Fewer bytes than the header or the header's body length promise.
    Truncated {
        /// Bytes needed.
        needed: u32,
        /// Bytes present.
        available: u32,
    },
    /// Not a tfstl blob.
    BadMagic,
    /// A format version this reader does not list.
    UnsupportedVersion {
        /// The blob's version.
        found: u16,
    },
    /// Header length or reserved bytes are wrong.
    BadHeader,
    /// The header's CRC does not match.
    HeaderChecksum,
    /// The blob was built for other shapes than the reader's.
    ShapeMismatch {
        /// Which.
        field: ShapeField,
        /// The reader's.
        expected: u32,
        /// The blob's.
        found: u32,
    },
    /// The blob's spec is larger than the reader's capacity.
    CapacityExceeded {
        /// Which.
        field: ShapeField,
        /// The reader's capacity.
        capacity: u32,
        /// The blob's size.
        found: u32,
    },
    /// Bytes after the body.
    TrailingBytes {
        /// How many.
        extra: u32,
    },
    /// The body's CRC does not match.
    BodyChecksum {
        /// Stored in the header.
        expected: u32,
        /// Computed.
        found: u32,
    },
    /// The body is not a valid postcard encoding of the format.
    Malformed,
    /// The header's shape key disagrees with the body.
    Inconsistent {
        /// Which.
        field: ShapeField,
    },
    /// The configuration is invalid.
    Config(ConfigError),
    /// A tensor the model needs is missing.
    MissingTensor {
        /// Its name.
        name: &'static str,
    },
    /// A tensor has the wrong shape or byte length.
    TensorShape {
        /// Its name.
        name: &'static str,
    },
    /// A tensor is not 4-byte aligned in memory (place the blob at an aligned address).
    Misaligned {
        /// Its name.
        name: &'static str,
    },
    /// A tensor holds NaN or infinity.
    NonFinite {
        /// Its name.
        name: &'static str,
    },
    /// A tensor holds a value of magnitude above [`tensors::TENSOR_LIMIT`] (or, for a
    /// BatchNorm variance, a negative one).
    TensorRange {
        /// Its name.
        name: &'static str,
    },
    /// The body has a tensor the model does not use.
    UnexpectedTensor,
    /// Two tensors share a name.
    DuplicateTensor,
    /// More tensors than the format allows.
    TooManyTensors,
    /// Blobs are little-endian; this target is not.
    BigEndianHost,
}

impl fmt::Display for BlobError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            BlobError::Truncated { needed, available } => {
                write!(
                    f,
                    "truncated blob: {needed} bytes needed, {available} present"
                )
            }
            BlobError::BadMagic => f.write_str("not a tfstl weights blob (bad magic)"),
            BlobError::UnsupportedVersion { found } => write!(
                f,
                "unsupported blob format version {found} (this reader reads version {VERSION})"
            ),
            BlobError::BadHeader => f.write_str("malformed blob header"),
            BlobError::HeaderChecksum => f.write_str("blob header checksum mismatch"),
            BlobError::ShapeMismatch {
                field,
                expected,
                found,
            } => write!(
                f,
                "blob {} is {found}, this build expects {expected}",
                field.name()
            ),
            BlobError::CapacityExceeded {
                field,
                capacity,
                found,
            } => write!(
                f,
                "blob has {found} {}, this build holds at most {capacity}",
                field.name()
            ),
            BlobError::TrailingBytes { extra } => {
                write!(f, "{extra} unexpected bytes after the blob body")
            }
            BlobError::BodyChecksum { expected, found } => write!(
                f,
                "blob body checksum mismatch (stored {expected:08x}, computed {found:08x})"
            ),
            BlobError::Malformed => f.write_str("blob body is not valid"),
            BlobError::Inconsistent { field } => {
                write!(f, "blob header and body disagree on {}", field.name())
            }
            BlobError::Config(e) => write!(f, "blob configuration: {e}"),
            BlobError::MissingTensor { name } => write!(f, "blob lacks tensor `{name}`"),
            BlobError::TensorShape { name } => {
                write!(f, "blob tensor `{name}` has the wrong shape")
            }
            BlobError::Misaligned { name } => write!(
                f,
                "blob tensor `{name}` is misaligned (load the blob at a 16-byte aligned address)"
            ),
            BlobError::NonFinite { name } => {
                write!(f, "blob tensor `{name}` holds NaN or infinity")
            }
            BlobError::TensorRange { name } => {
                write!(f, "blob tensor `{name}` holds a value out of range")
            }
            BlobError::UnexpectedTensor => f.write_str("blob has tensors this model does not use"),
            BlobError::DuplicateTensor => f.write_str("blob has two tensors with one name"),
            BlobError::TooManyTensors => f.write_str("blob has too many tensors"),
            BlobError::BigEndianHost => f.write_str("blobs are little-endian; this target is not"),
        }
    }
}

impl core::error::Error for BlobError {}
