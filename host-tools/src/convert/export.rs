//! `tfstl export`: a blob back to tensors — safetensors (our names, or the paper's PyTorch
//! layout with `stats.*`) or our JSON document — carrying configuration and provenance, so
//! that converting the export gives the identical blob.

use super::doc::{Doc, TensorDoc};
use super::pytorch::to_pytorch;
use super::tensors::write_safetensors;
use crate::tfw::{TfwFile, WeightsError};

/// What `--to` names.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExportFormat {
    /// A safetensors file.
    Safetensors,
    /// Our JSON document.
    Json,
}

/// Tensor naming of a safetensors export.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Layout {
    /// Our names and layouts (`weights/README.md`).
    #[default]
    Tfstl,
    /// The paper's `STLCNNPolicy` state_dict keys and PyTorch layouts, plus `stats.*`.
    Pytorch,
}

/// The exported file's bytes.
pub fn export(f: &TfwFile, to: ExportFormat, layout: Layout) -> Result<Vec<u8>, WeightsError> {
    let mut doc = Doc::new(&f.config, &f.provenance, f.shape.encoder.image_side());
    match to {
        ExportFormat::Json => {
            if layout == Layout::Pytorch {
                return Err(WeightsError(
                    "--layout pytorch is for safetensors exports; JSON uses our names".into(),
                ));
            }
            doc.tensors = f
                .tensors
                .iter()
                .map(|t| TensorDoc {
                    name: t.name.clone(),
                    shape: t.shape.clone(),
                    data: t.data.clone(),
                })
                .collect();
            Ok(doc.to_json().into_bytes())
        }
        ExportFormat::Safetensors => {
            let c = &f.config;
            let tensors = match layout {
                Layout::Tfstl => f.tensors.clone(),
                Layout::Pytorch => {
                    let mut mean = [0.0; 6];
                    let mut std = [0.0; 6];
                    mean[..4].copy_from_slice(&c.input.mean);
                    mean[4..].copy_from_slice(&c.controls.mean);
                    std[..4].copy_from_slice(&c.input.std);
                    std[4..].copy_from_slice(&c.controls.std);
                    to_pytorch(&f.tensors, &f.shape, mean, std)
                }
            };
            doc.layout = Some(match layout {
                Layout::Tfstl => "tfstl".into(),
                Layout::Pytorch => "pytorch".into(),
            });
            let meta = serde_json::to_string(&doc).map_err(|e| WeightsError(e.to_string()))?;
            write_safetensors(&tensors, &meta)
        }
    }
}
