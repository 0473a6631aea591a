//! The fixed 48-byte little-endian header of a `.tfw` blob.

use super::BlobError;

/// First four bytes of every blob (`\x89TFW`: the high byte catches 7-bit transfers).
pub const MAGIC: [u8; 4] = [0x89, b'T', b'F', b'W'];
/// The format version this crate writes and reads.
pub const VERSION: u16 = 1;
/// Header size in bytes; the postcard body starts here.
pub const HEADER_LEN: usize = 48;

pub(crate) const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

/// Encoder kind codes in the shape key.
pub mod encoder_kind {
    /// MLP over an environment parameter vector.
    pub const MLP: u8 = 1;
    /// CNN over per-region image channels.
    pub const CNN: u8 = 2;
}

/// What the header promises about the model's shapes, so a firmware can reject a blob built for
/// other const generics before decoding anything else.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct ShapeKey {
    /// State dimension (4).
    pub nx: u16,
    /// Control dimension (2).
    pub nu: u16,
    /// LSTM hidden size.
    pub nh: u16,
    /// Control steps per episode.
    pub horizon: u16,
    /// [`encoder_kind`].
    pub encoder: u8,
    /// Encoder input: parameter-vector length (MLP) or image channels (CNN).
    pub env_in: u16,
    /// Image side (CNN), 0 for the MLP.
    pub image: u16,
    /// Environment code length.
    pub code: u16,
    /// Formula nodes.
    pub nodes: u16,
    /// Signals.
    pub signals: u16,
    /// Environment terms of the signal template.
    pub terms: u16,
}

/// A parsed header.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Header {
    /// Format version.
    pub version: u16,
    /// Shapes.
    pub key: ShapeKey,
    /// Length of the postcard body that follows the header.
    pub body_len: u32,
    /// CRC-32 (ISO-HDLC, as zlib) of the body.
    pub body_crc: u32,
}

fn u16_at(b: &[u8], i: usize) -> u16 {
    u16::from_le_bytes([b[i], b[i + 1]])
}

fn u32_at(b: &[u8], i: usize) -> u32 {
    u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]])
}

impl Header {
    /// Parses and checks the header at the start of `blob` (magic, version, header length,
    /// header CRC). Versions other than [`VERSION`] are rejected: version 1 is the only one.
    pub fn parse(blob: &[u8]) -> Result<Header, BlobError> {
        if blob.len() < HEADER_LEN {
            return Err(BlobError::Truncated {
                needed: HEADER_LEN as u32,
                available: blob.len() as u32,
            });
        }
        let b = &blob[..HEADER_LEN];
        if b[..4] != MAGIC {
            return Err(BlobError::BadMagic);
        }
        let version = u16_at(b, 4);
        if version != VERSION {
            return Err(BlobError::UnsupportedVersion { found: version });
        }
        if u16_at(b, 6) as usize != HEADER_LEN {
            return Err(BlobError::BadHeader);
        }
        let stored = u32_at(b, 40);
        if CRC.checksum(&b[..40]) != stored {
            return Err(BlobError::HeaderChecksum);
        }
        if b[17] != 0 || u16_at(b, 30) != 0 || u32_at(b, 44) != 0 {
            return Err(BlobError::BadHeader);
        }
        Ok(Header {
            version,
            key: ShapeKey {
                nx: u16_at(b, 8),
                nu: u16_at(b, 10),
                nh: u16_at(b, 12),
                horizon: u16_at(b, 14),
                encoder: b[16],
                env_in: u16_at(b, 18),
                image: u16_at(b, 20),
                code: u16_at(b, 22),
                nodes: u16_at(b, 24),
                signals: u16_at(b, 26),
                terms: u16_at(b, 28),
            },
            body_len: u32_at(b, 32),
            body_crc: u32_at(b, 36),
        })
    }

    /// The 48 header bytes.
    pub fn to_bytes(&self) -> [u8; HEADER_LEN] {
        let mut b = [0u8; HEADER_LEN];
        b[..4].copy_from_slice(&MAGIC);
        b[4..6].copy_from_slice(&self.version.to_le_bytes());
        b[6..8].copy_from_slice(&(HEADER_LEN as u16).to_le_bytes());
        let k = &self.key;
        for (i, v) in [(8, k.nx), (10, k.nu), (12, k.nh), (14, k.horizon)] {
            b[i..i + 2].copy_from_slice(&v.to_le_bytes());
        }
        b[16] = k.encoder;
        for (i, v) in [
            (18, k.env_in),
            (20, k.image),
            (22, k.code),
            (24, k.nodes),
            (26, k.signals),
            (28, k.terms),
        ] {
            b[i..i + 2].copy_from_slice(&v.to_le_bytes());
        }
        b[32..36].copy_from_slice(&self.body_len.to_le_bytes());
        b[36..40].copy_from_slice(&self.body_crc.to_le_bytes());
        let crc = CRC.checksum(&b[..40]);
        b[40..44].copy_from_slice(&crc.to_le_bytes());
        b
    }
}
