//! Reading `.tfw` blobs on the host without knowing their shapes at compile time: every check
//! of [`tfstl::weights::decode`], done dynamically (so `inspect` and `export` work for any
//! shape). The typed decode, for the shapes this build runs, is [`crate::registry`]'s.

pub mod shape;

pub use shape::{EncoderShape, ModelShape, TensorSpec};

use crate::caps::{HOST_CAP, HOST_NS, HOST_NT};
use std::fmt;
use std::path::Path;
use tfstl::model::ModelConfig;
use tfstl::weights::{Body, HEADER_LEN, Header, Provenance};

/// A model configuration at the host capacities.
pub type HostConfig = ModelConfig<HOST_CAP, HOST_NS, HOST_NT>;

/// A weights file, tensor file or option that cannot be used: one message, naming the file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WeightsError(pub String);

impl WeightsError {
    /// `"{what}: {msg}"`.
    pub fn at(what: impl fmt::Display, msg: impl fmt::Display) -> Self {
        WeightsError(format!("{what}: {msg}"))
    }
}

impl fmt::Display for WeightsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for WeightsError {}

/// Owned provenance strings.
#[derive(Clone, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct OwnedProvenance {
    /// The tool and its version.
    pub producer: String,
    /// What the blob was made from.
    pub source: String,
    /// Training seed (0 when not applicable).
    pub seed: u64,
    /// ISO-8601 date.
    pub created: String,
    /// Free text.
    pub note: String,
}

impl OwnedProvenance {
    /// Copies a borrowed provenance.
    pub fn from_wire(p: &Provenance<'_>) -> Self {
        OwnedProvenance {
            producer: p.producer.into(),
            source: p.source.into(),
            seed: p.seed,
            created: p.created.into(),
            note: p.note.into(),
        }
    }

    /// The borrowed form the encoder writes.
    pub fn wire(&self) -> Provenance<'_> {
        Provenance {
            producer: &self.producer,
            source: &self.source,
            seed: self.seed,
            created: &self.created,
            note: &self.note,
        }
    }
}

/// One named tensor, owned (`f32`, row-major).
#[derive(Clone, Debug, PartialEq)]
pub struct Tensor {
    /// Name (our names, `weights/README.md`).
    pub name: String,
    /// Shape, outermost first.
    pub shape: Vec<usize>,
    /// Values.
    pub data: Vec<f32>,
}

/// A checked blob: everything [`tfstl::weights::decode`] checks, checked, and held owned.
#[derive(Clone, Debug)]
pub struct TfwFile {
    /// The raw bytes.
    pub bytes: Vec<u8>,
    /// The header (its CRC checked).
    pub header: Header,
    /// CRC-32 of the body, as computed (equal to the header's).
    pub body_crc: u32,
    /// The model's shapes.
    pub shape: ModelShape,
    /// Configuration.
    pub config: HostConfig,
    /// Provenance.
    pub provenance: OwnedProvenance,
    /// Tensors in blob (= [`tfstl::nn::ParamSet`]) order.
    pub tensors: Vec<Tensor>,
}

/// CRC-32/ISO-HDLC, the blob's checksum.
pub fn crc32(bytes: &[u8]) -> u32 {
    crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC).checksum(bytes)
}

impl TfwFile {
    /// Reads and checks the blob at `path`.
    pub fn read(path: &Path) -> Result<TfwFile, WeightsError> {
        let bytes = std::fs::read(path)
            .map_err(|e| WeightsError::at(path.display(), format!("cannot read: {e}")))?;
        TfwFile::parse(bytes).map_err(|e| WeightsError::at(path.display(), e))
    }

    /// Checks blob bytes: header, length, body CRC, postcard body, header ↔ body
    /// consistency, configuration, and every tensor (names, order, shapes, finite values).
    pub fn parse(bytes: Vec<u8>) -> Result<TfwFile, String> {
        let mut f = TfwFile::check(&bytes)?;
        f.bytes = bytes;
        Ok(f)
    }

    fn check(bytes: &[u8]) -> Result<TfwFile, String> {
        let header = Header::parse(bytes).map_err(|e| e.to_string())?;
        let rest = &bytes[HEADER_LEN..];
        let len = header.body_len as usize;
        if rest.len() < len {
            return Err(format!(
                "truncated blob: {} bytes needed, {} present",
                HEADER_LEN + len,
                bytes.len()
            ));
        }
        if rest.len() > len {
            return Err(format!(
                "{} unexpected bytes after the blob body",
                rest.len() - len
            ));
        }
        let body_crc = crc32(rest);
        if body_crc != header.body_crc {
            return Err(format!(
                "blob body checksum mismatch (stored {:08x}, computed {body_crc:08x})",
                header.body_crc
            ));
        }
        let body: Body<HOST_CAP, HOST_NS, HOST_NT> = postcard::from_bytes(rest).map_err(|e| {
            format!("blob body is not valid (or exceeds the host capacities: {HOST_CAP} formula nodes, {HOST_NS} signals, {HOST_NT} template terms): {e}")
        })?;
        let k = header.key;
        let consistent = [
            ("horizon", body.config.horizon as usize, k.horizon),
            ("formula nodes", body.config.formula.len(), k.nodes),
            ("signals", body.config.signals.base.len(), k.signals),
            ("template terms", body.config.signals.terms.len(), k.terms),
        ];
        for (what, have, key) in consistent {
            if have != key as usize {
                return Err(format!(
                    "blob header and body disagree on {what} ({key} vs {have})"
                ));
            }
        }
        let config: HostConfig = body.config.into();
        config
            .check()
            .map_err(|e| format!("blob configuration: {e}"))?;
        let mut tensors = Vec::with_capacity(body.tensors.len());
        for t in &body.tensors {
            // The runtime views f32 data in place: 4-byte alignment within the blob.
            let at = t.data.as_ptr() as usize - bytes.as_ptr() as usize;
            if !at.is_multiple_of(4) || !t.data.len().is_multiple_of(4) {
                return Err(format!(
                    "blob tensor `{}` is misaligned or malformed",
                    t.name
                ));
            }
            tensors.push(Tensor {
                name: t.name.to_owned(),
                shape: t.shape.iter().map(|&d| d as usize).collect(),
                data: t
                    .data
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect(),
            });
        }
        let shape = ModelShape::from_key(&k, &tensors)?;
        let tensors = shape.check_tensors(&tensors)?;
        let provenance = OwnedProvenance::from_wire(&body.provenance);
        Ok(TfwFile {
            bytes: Vec::new(),
            header,
            body_crc,
            shape,
            config,
            provenance,
            tensors,
        })
    }

    /// The tensor called `name`.
    pub fn tensor(&self, name: &str) -> Option<&Tensor> {
        self.tensors.iter().find(|t| t.name == name)
    }

    /// Signal names in index order.
    pub fn signal_names(&self) -> Vec<String> {
        let base = &self.config.signals.base;
        (0..base.len())
            .map(|i| base.name(i).unwrap_or("?").to_owned())
            .collect()
    }
}
