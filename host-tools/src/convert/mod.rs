//! `tfstl convert` and `tfstl export`: PyTorch / safetensors / JSON weights ↔ `.tfw` blobs.
//!
//! Inputs are a safetensors file — the paper's `STLCNNPolicy` state_dict ([`pytorch`]) or our
//! own tensor names — or a JSON document of our own layout ([`doc`]). The configuration comes
//! from `--task` (plant, horizon, spec, signals) plus the standardisation statistics, or from
//! the `tfstl` document an export wrote; provenance is carried through when the input has it.
//! Export writes a blob back so that `export` then `convert` gives the identical bytes.

pub mod build;
pub mod config;
pub mod doc;
pub mod export;
pub mod pytorch;
pub mod task;
pub mod tensors;

use crate::tfw::shape::cnn_sides;
use crate::tfw::{EncoderShape, HostConfig, ModelShape, Tensor, WeightsError};
use doc::Doc;
use std::path::PathBuf;
use tensors::{match_tensors, read_safetensors};

/// What `--from` names.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InputFormat {
    /// A safetensors file (the paper's PyTorch names or ours, told apart by the keys).
    Safetensors,
    /// Our JSON document.
    Json,
}

/// Options of `tfstl convert`.
#[derive(Clone, Debug, Default)]
pub struct ConvertOptions {
    /// `--from`.
    pub from: Option<InputFormat>,
    /// The input file.
    pub input: PathBuf,
    /// `--task NAME|FILE`.
    pub task: Option<String>,
    /// `--stats FILE`.
    pub stats: Option<PathBuf>,
    /// `--image-side S` (CNN models; default: the input's, else 480).
    pub image_side: Option<usize>,
    /// `--note TEXT` for fresh provenance.
    pub note: Option<String>,
}

/// A converted model.
#[derive(Clone, Debug)]
pub struct Converted {
    /// The blob.
    pub bytes: Vec<u8>,
    /// Its shapes.
    pub shape: ModelShape,
    /// The input's tensor naming (`pytorch` or `tfstl`).
    pub layout: &'static str,
}

/// Default CNN image side (the paper's).
pub const DEFAULT_IMAGE_SIDE: usize = 480;

/// The shape of a model given by our tensor names, and a note on where its sizes came from.
pub fn shape_from_ours(
    tensors: &[Tensor],
    image_side: usize,
) -> Result<(ModelShape, String), String> {
    let shape_of = |n: &str| tensors.iter().find(|t| t.name == n).map(|t| &t.shape[..]);
    let (nh, nh_from) = match (shape_of("lstm.w_hh"), shape_of("lstm.w_ih")) {
        (Some(&[nh, 4, nh2]), _) if nh == nh2 && nh > 0 => (nh, "lstm.w_hh"),
        (_, Some(&[4, 4, nh])) if nh > 0 => (nh, "lstm.w_ih"),
        _ => return Err("cannot infer NH: lstm.w_hh ([NH, 4, NH]) is missing or misshapen".into()),
    };
    let (encoder, ne_from) = if let Some(s) = shape_of("enc.l0.w") {
        let &[np, ne] = s else {
            return Err("enc.l0.w must have shape [NP, NE]".into());
        };
        (EncoderShape::Mlp { np, ne }, "enc.l0.w".to_string())
    } else if let Some(s) = shape_of("cnn.conv1.w") {
        let &[c1, c, k, k2] = s else {
            return Err("cnn.conv1.w must have shape [C1, C, K, K]".into());
        };
        let s2 = match cnn_sides(image_side, k) {
            Some((_, _, s2)) if k == k2 && c1 > 0 && c > 0 => s2,
            _ => {
                return Err(format!(
                    "cnn.conv1.w has shape [{c1}, {c}, {k}, {k2}], which does not fit {image_side}-pixel images"
                ));
            }
        };
        let enc = EncoderShape::Cnn {
            channels: c,
            c1,
            k,
            side: image_side,
            ne: s2 * s2,
        };
        (enc, format!("the CNN on {image_side}-pixel images"))
    } else {
        return Err("no encoder: expected enc.l0.w (MLP) or cnn.conv1.w (CNN)".into());
    };
    if nh == 0 || encoder.ne() == 0 {
        return Err("zero hidden or code size".into());
    }
    let why = format!(
        " (NH = {nh} from {nh_from}, NE = {} from {ne_from})",
        encoder.ne()
    );
    Ok((ModelShape { nh, encoder }, why))
}

/// Splits `stats.mean` / `stats.std` off a list of our tensors.
fn take_stats(tensors: &mut Vec<Tensor>) -> Result<Option<([f32; 6], [f32; 6])>, String> {
    let mut take = |n: &str| -> Result<Option<[f32; 6]>, String> {
        match tensors.iter().position(|t| t.name == n) {
            None => Ok(None),
            Some(i) => {
                let t = tensors.remove(i);
                let v: [f32; 6] = t.data[..]
                    .try_into()
                    .ok()
                    .filter(|_| t.shape == [6])
                    .ok_or_else(|| format!("{n} must have shape [6] ([x, y, psi, V, a, delta])"))?;
                Ok(Some(v))
            }
        }
    };
    match (take("stats.mean")?, take("stats.std")?) {
        (Some(m), Some(s)) => Ok(Some((m, s))),
        (None, None) => Ok(None),
        _ => Err("stats.mean and stats.std come together".into()),
    }
}

/// Reads, checks and converts a model file into a blob.
pub fn convert(o: &ConvertOptions) -> Result<Converted, WeightsError> {
    let shown = o.input.display().to_string();
    let at = |e: String| WeightsError::at(&shown, e);
    let from = o.from.unwrap_or_else(|| {
        if o.input.extension().is_some_and(|e| e == "json") {
            InputFormat::Json
        } else {
            InputFormat::Safetensors
        }
    });
    let (raw, doc, pytorch_file) = match from {
        InputFormat::Json => {
            let text =
                std::fs::read_to_string(&o.input).map_err(|e| at(format!("cannot read: {e}")))?;
            let doc: Doc = serde_json::from_str(&text)
                .map_err(|e| at(format!("not a tfstl JSON weights document: {e}")))?;
            doc.check_format().map_err(at)?;
            (doc.owned_tensors(), Some(doc), None)
        }
        InputFormat::Safetensors => {
            let tf = read_safetensors(&o.input, &pytorch::ignored)?;
            let doc = match &tf.meta {
                Some(m) => {
                    let d: Doc = serde_json::from_str(m)
                        .map_err(|e| at(format!("its tfstl metadata is not valid: {e}")))?;
                    d.check_format()
                        .map_err(|e| at(format!("tfstl metadata: {e}")))?;
                    Some(d)
                }
                None => None,
            };
            if pytorch::is_pytorch(&tf) {
                (Vec::new(), doc, Some(tf))
            } else {
                (tf.tensors, doc, None)
            }
        }
    };
    let image_side = o
        .image_side
        .or(doc.as_ref().and_then(|d| d.image_side))
        .unwrap_or(DEFAULT_IMAGE_SIDE);
    let (tensors, shape, stats, layout) = match &pytorch_file {
        Some(tf) => {
            let (t, s, st) = pytorch::from_pytorch(tf, image_side).map_err(at)?;
            (t, s, st, "pytorch")
        }
        None => {
            let mut raw = raw;
            let stats = take_stats(&mut raw).map_err(at)?;
            let (shape, why) = shape_from_ours(&raw, image_side).map_err(at)?;
            let t = match_tensors(&raw, &shape.expected(), &why).map_err(at)?;
            (t, shape, stats, "tfstl")
        }
    };
    let stats = match &o.stats {
        Some(p) => Some(config::read_stats(p)?),
        None => stats,
    };
    let base = match &doc {
        Some(d) => d.host_config().map_err(at)?,
        None => None,
    };
    let task = o.task.as_deref().map(task::load_task).transpose()?;
    let mut config: HostConfig = match (&task, base) {
        (Some(t), base) => {
            let std_missing = base.is_none() && stats.is_none();
            if std_missing {
                return Err(at("no standardisation statistics: the file has no stats.mean/stats.std tensors; pass --stats FILE".into()));
            }
            let id = tfstl::policy::Standardise::IDENTITY;
            HostConfig {
                dynamics: t.dynamics,
                input: base.as_ref().map_or(id, |b| b.input),
                controls: base
                    .as_ref()
                    .map_or(tfstl::policy::Standardise::IDENTITY, |b| b.controls),
                horizon: t.horizon,
                env_dim: t.env_names.len() as u16,
                formula: t.formula.clone(),
                signals: t.signals.clone(),
                adapt: base.as_ref().map_or_else(Default::default, |b| b.adapt),
            }
        }
        (None, Some(c)) => c,
        (None, None) => {
            return Err(at(
                "no task: pass --task NAME|FILE.toml (the file carries no tfstl configuration)"
                    .into(),
            ));
        }
    };
    if let Some((mean, std)) = stats {
        config.input.mean.copy_from_slice(&mean[..4]);
        config.input.std.copy_from_slice(&std[..4]);
        config.controls.mean.copy_from_slice(&mean[4..]);
        config.controls.std.copy_from_slice(&std[4..]);
    }
    config
        .check()
        .map_err(|e| at(format!("configuration: {e}")))?;
    let provenance = match doc.as_ref().and_then(|d| d.provenance.clone()) {
        Some(p) => p,
        None => {
            let mut note = format!("converted from {layout} tensors");
            if let Some(t) = &task {
                note.push_str(&format!("; task {}", t.name));
            }
            if let Some(n) = &o.note {
                note = n.clone();
            }
            config::fresh_provenance(&shown, note)
        }
    };
    let bytes =
        build::build_blob(&shape, &tensors, &config, provenance.wire()).map_err(|e| at(e.0))?;
    Ok(Converted {
        bytes,
        shape,
        layout,
    })
}
