//! Checkpoints: everything a run needs to continue bit-identically — weights, Adam moments
//! and step count, the epoch reached, the training set (with its adversarial additions) and
//! the report so far. Random draws are derived from the seed and their place, so no generator
//! state is stored.
//!
//! Layout: `TFSTLCK1`, a little-endian `u64` length and that many bytes of JSON
//! ([`Meta`]), then the weights, the first and the second moments as little-endian `f32` in
//! [`ParamSet`] order. Written to `FILE.tmp` and renamed over `FILE`, so a crash leaves either
//! the old or the new checkpoint, never a torn one.

use super::TrainError;
use super::data::TrainSet;
use super::report::Report;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;
use tfstl::nn::ParamSet;

const MAGIC: &[u8; 8] = b"TFSTLCK1";

/// The JSON part of a checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Meta {
    /// The config as TOML (a resumed run must have the same).
    pub config: String,
    /// Epochs completed.
    pub epoch: usize,
    /// Optimiser steps taken.
    pub step: u32,
    /// The training set.
    pub train_set: TrainSet,
    /// The report so far.
    pub report: Report,
}

/// Weights and optimiser moments.
pub struct State<P> {
    /// Weights.
    pub params: Box<P>,
    /// Adam first moments.
    pub m: Box<P>,
    /// Adam second moments.
    pub v: Box<P>,
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> TrainError {
    TrainError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

fn push_floats<P: ParamSet>(out: &mut Vec<u8>, p: &P) {
    for i in 0..P::TENSORS {
        for v in p.tensor(i) {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
}

/// Writes a checkpoint atomically.
pub fn save<P: ParamSet>(path: &Path, meta: &Meta, state: &State<P>) -> Result<(), TrainError> {
    let json = serde_json::to_vec(meta).map_err(|e| io_err(path, e))?;
    let mut out = Vec::with_capacity(16 + json.len() + 12 * state.params.num_params());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&(json.len() as u64).to_le_bytes());
    out.extend_from_slice(&json);
    push_floats(&mut out, &*state.params);
    push_floats(&mut out, &*state.m);
    push_floats(&mut out, &*state.v);
    let tmp = path.with_extension("ckpt.tmp");
    let mut f = std::fs::File::create(&tmp).map_err(|e| io_err(&tmp, e))?;
    f.write_all(&out).map_err(|e| io_err(&tmp, e))?;
    f.sync_all().map_err(|e| io_err(&tmp, e))?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(|e| io_err(path, e))
}

fn read_floats<P: ParamSet>(bytes: &[u8], at: &mut usize, p: &mut P) -> bool {
    for i in 0..P::TENSORS {
        for v in p.tensor_mut(i) {
            let Some(b) = bytes.get(*at..*at + 4) else {
                return false;
            };
            *v = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
            *at += 4;
        }
    }
    true
}

/// Reads a checkpoint into `state` (whose shapes must match) and returns its metadata.
pub fn load<P: ParamSet>(path: &Path, state: &mut State<P>) -> Result<Meta, TrainError> {
    let bytes = std::fs::read(path).map_err(|e| io_err(path, e))?;
    let bad = |m: &str| TrainError::Checkpoint(format!("{}: {m}", path.display()));
    if bytes.len() < 16 || &bytes[..8] != MAGIC {
        return Err(bad("not a tfstl training checkpoint"));
    }
    let len = u64::from_le_bytes(bytes[8..16].try_into().unwrap_or([0; 8])) as usize;
    let json = bytes
        .get(16..16usize.saturating_add(len))
        .ok_or_else(|| bad("truncated"))?;
    let meta: Meta = serde_json::from_slice(json).map_err(|e| bad(&format!("metadata: {e}")))?;
    let mut at = 16 + len;
    let ok = read_floats(&bytes, &mut at, &mut *state.params)
        && read_floats(&bytes, &mut at, &mut *state.m)
        && read_floats(&bytes, &mut at, &mut *state.v);
    if !ok || at != bytes.len() {
        return Err(bad("weights do not match the model's shapes"));
    }
    Ok(meta)
}
