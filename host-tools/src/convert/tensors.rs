//! Tensor files: safetensors in and out (float32 tensors plus one `tfstl` metadata entry), and
//! the checks shared by every input layout (each mismatch named, all in one message).

use crate::tfw::shape::shape_text;
use crate::tfw::{Tensor, TensorSpec, WeightsError};
use safetensors::{Dtype, SafeTensors, tensor::TensorView};
use std::collections::HashMap;
use std::path::Path;

/// The metadata key under which tfstl stores its JSON document in a safetensors file.
pub const META_KEY: &str = "tfstl";

/// A safetensors file's float32 tensors (file order) and its `tfstl` metadata, if any.
#[derive(Clone, Debug)]
pub struct TensorFile {
    /// The path as given (for messages).
    pub path: String,
    /// Tensors.
    pub tensors: Vec<Tensor>,
    /// The `tfstl` metadata entry (a JSON document), if present.
    pub meta: Option<String>,
}

impl TensorFile {
    /// The tensor called `name`.
    pub fn get(&self, name: &str) -> Option<&Tensor> {
        self.tensors.iter().find(|t| t.name == name)
    }
}

fn dtype_name(d: Dtype) -> String {
    format!("{d:?}").to_lowercase()
}

/// Reads every tensor of a safetensors file as `f32`; `skip` names tensors to ignore whatever
/// their type (e.g. BatchNorm's int64 `num_batches_tracked`).
pub fn read_safetensors(
    path: &Path,
    skip: &dyn Fn(&str) -> bool,
) -> Result<TensorFile, WeightsError> {
    let shown = path.display().to_string();
    let bytes =
        std::fs::read(path).map_err(|e| WeightsError::at(&shown, format!("cannot read: {e}")))?;
    let st = SafeTensors::deserialize(&bytes)
        .map_err(|e| WeightsError::at(&shown, format!("not a safetensors file: {e}")))?;
    let (_, meta) = SafeTensors::read_metadata(&bytes)
        .map_err(|e| WeightsError::at(&shown, format!("not a safetensors file: {e}")))?;
    let meta = meta
        .metadata()
        .as_ref()
        .and_then(|m| m.get(META_KEY).cloned());
    let mut names: Vec<&str> = st.names();
    names.sort_unstable();
    let mut tensors = Vec::new();
    let mut bad = Vec::new();
    for name in names {
        if skip(name) {
            continue;
        }
        let t = st
            .tensor(name)
            .map_err(|e| WeightsError::at(&shown, format!("{name}: {e}")))?;
        if t.dtype() != Dtype::F32 {
            bad.push(format!(
                "{name} is {}, expected float32",
                dtype_name(t.dtype())
            ));
            continue;
        }
        tensors.push(Tensor {
            name: name.to_owned(),
            shape: t.shape().to_vec(),
            data: t
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect(),
        });
    }
    if !bad.is_empty() {
        return Err(WeightsError::at(&shown, bad.join("; ")));
    }
    Ok(TensorFile {
        path: shown,
        tensors,
        meta,
    })
}

/// A safetensors file of float32 `tensors` with `meta` under [`META_KEY`].
pub fn write_safetensors(tensors: &[Tensor], meta: &str) -> Result<Vec<u8>, WeightsError> {
    let bytes: Vec<Vec<u8>> = tensors
        .iter()
        .map(|t| t.data.iter().flat_map(|v| v.to_le_bytes()).collect())
        .collect();
    let mut views = Vec::with_capacity(tensors.len());
    for (t, b) in tensors.iter().zip(&bytes) {
        let v = TensorView::new(Dtype::F32, t.shape.clone(), b)
            .map_err(|e| WeightsError(format!("tensor {}: {e}", t.name)))?;
        views.push((t.name.clone(), v));
    }
    let info = HashMap::from([(META_KEY.to_owned(), meta.to_owned())]);
    safetensors::serialize(views, Some(info)).map_err(|e| WeightsError(e.to_string()))
}

/// Checks `tensors` against `expected` and returns them in `expected` order; every missing,
/// misshapen, non-finite or unexpected tensor is named, all in one message. `why` explains
/// where the expected sizes came from (e.g. ` (NH = 128 from lstm.w_hh)`).
pub fn match_tensors(
    tensors: &[Tensor],
    expected: &[TensorSpec],
    why: &str,
) -> Result<Vec<Tensor>, String> {
    let mut issues = Vec::new();
    let mut out = Vec::with_capacity(expected.len());
    for e in expected {
        match tensors.iter().find(|t| t.name == e.name) {
            None => issues.push(format!(
                "{} is missing (expected shape {})",
                e.name,
                shape_text(&e.shape)
            )),
            Some(t) if t.shape != e.shape || t.data.len() != e.shape.iter().product::<usize>() => {
                issues.push(format!(
                    "{} has shape {}, expected {}{why}",
                    e.name,
                    shape_text(&t.shape),
                    shape_text(&e.shape)
                ))
            }
            Some(t) if t.data.iter().any(|v| !v.is_finite()) => {
                issues.push(format!("{} holds NaN or infinity", e.name))
            }
            Some(t) => out.push(t.clone()),
        }
    }
    for (i, t) in tensors.iter().enumerate() {
        if !expected.iter().any(|e| e.name == t.name) {
            issues.push(format!("unexpected tensor {}", t.name));
        } else if tensors[..i].iter().any(|u| u.name == t.name) {
            issues.push(format!("tensor {} appears twice", t.name));
        }
    }
    if issues.is_empty() {
        Ok(out)
    } else {
        Err(issues.join("; "))
    }
}
