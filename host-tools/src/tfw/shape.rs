//! A model's shapes as run-time values: what the header's shape key and the tensors say, the
//! tensors that shape needs (names and shapes, in blob order) and parameter counts per part.

use super::Tensor;
use tfstl::encoder::{CONV_PAD, CONV_STRIDE, POOL};
use tfstl::model::{NU, NX};
use tfstl::weights::tensors::{
    CNN_ENCODER, HEAD, INIT, LSTM, MLP_ENCODER, Shape, cnn_shapes, head_shapes, init_shapes,
    lstm_shapes, mlp_shapes,
};
use tfstl::weights::{ShapeKey, encoder_kind};

/// The environment encoder's shapes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EncoderShape {
    /// MLP over a parameter vector of `np` values to a code of `ne`.
    Mlp {
        /// Parameter-vector length.
        np: usize,
        /// Code length.
        ne: usize,
    },
    /// The paper's CNN over `channels × side × side` images.
    Cnn {
        /// Image channels.
        channels: usize,
        /// Conv1 output channels.
        c1: usize,
        /// Kernel size of both convolutions.
        k: usize,
        /// Image side.
        side: usize,
        /// Code length (conv2 output side squared).
        ne: usize,
    },
}

/// A model's shapes: hidden size and encoder (NX = 4, NU = 2 are fixed by the bicycle).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ModelShape {
    /// LSTM hidden size.
    pub nh: usize,
    /// Encoder.
    pub encoder: EncoderShape,
}

/// One tensor the model needs.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TensorSpec {
    /// Our name.
    pub name: &'static str,
    /// Shape.
    pub shape: Vec<usize>,
}

/// The CNN's intermediate sides `(S1, SP, S2)` for image side `side` and kernel `k`, or `None`
/// when the image is too small for the network.
pub fn cnn_sides(side: usize, k: usize) -> Option<(usize, usize, usize)> {
    if k == 0 || k > side + 2 * CONV_PAD {
        return None;
    }
    let s1 = (side + 2 * CONV_PAD - k) / CONV_STRIDE + 1;
    let sp = s1 / POOL;
    if sp == 0 || k > sp + 2 * CONV_PAD {
        return None;
    }
    Some((s1, sp, (sp + 2 * CONV_PAD - k) / CONV_STRIDE + 1))
}

fn dims(s: &Shape) -> Vec<usize> {
    s.iter().map(|&d| d as usize).collect()
}

/// `[a, b, c]`.
pub fn shape_text(s: &[usize]) -> String {
    let parts: Vec<String> = s.iter().map(|d| d.to_string()).collect();
    format!("[{}]", parts.join(", "))
}

impl EncoderShape {
    /// Code length.
    pub fn ne(&self) -> usize {
        match *self {
            EncoderShape::Mlp { ne, .. } | EncoderShape::Cnn { ne, .. } => ne,
        }
    }

    /// Image side (0 for the MLP), as the header stores it.
    pub fn image_side(&self) -> usize {
        match *self {
            EncoderShape::Mlp { .. } => 0,
            EncoderShape::Cnn { side, .. } => side,
        }
    }

    /// Short description, e.g. `CNN 4×480×480 → 64`.
    pub fn describe(&self) -> String {
        match *self {
            EncoderShape::Mlp { np, ne } => format!("MLP {np} → {ne} → {ne} (tanh)"),
            EncoderShape::Cnn {
                channels,
                c1,
                k,
                side,
                ne,
            } => format!(
                "CNN {channels}×{side}×{side} → conv {c1}×{k}×{k} → BN → ReLU → pool {POOL} → conv 1×{k}×{k} → {ne}"
            ),
        }
    }
}

impl ModelShape {
    /// The shapes a blob's header promises; the CNN's channel and kernel sizes are read from
    /// `cnn.conv1.w`. Errors name what is wrong.
    pub fn from_key(k: &ShapeKey, tensors: &[Tensor]) -> Result<ModelShape, String> {
        if k.nx as usize != NX || k.nu as usize != NU {
            return Err(format!(
                "blob is for state/control dimensions {}/{}, the bicycle has {NX}/{NU}",
                k.nx, k.nu
            ));
        }
        if k.nh == 0 || k.code == 0 || k.env_in == 0 {
            return Err("blob header has a zero hidden, code or encoder input size".into());
        }
        let (np, ne) = (k.env_in as usize, k.code as usize);
        let encoder = match k.encoder {
            encoder_kind::MLP if k.image == 0 => EncoderShape::Mlp { np, ne },
            encoder_kind::CNN => {
                let w = tensors
                    .iter()
                    .find(|t| t.name == CNN_ENCODER[0])
                    .ok_or_else(|| format!("blob lacks tensor `{}`", CNN_ENCODER[0]))?;
                let [c1, _, kk, _] = w.shape[..] else {
                    return Err(format!("blob tensor `{}` has the wrong shape", w.name));
                };
                let side = k.image as usize;
                match cnn_sides(side, kk) {
                    Some((_, _, s2)) if s2 * s2 == ne => {}
                    _ => {
                        return Err(format!(
                            "blob CNN geometry is invalid: image side {side}, kernel {kk}, code {ne}"
                        ));
                    }
                }
                EncoderShape::Cnn {
                    channels: np,
                    c1,
                    k: kk,
                    side,
                    ne,
                }
            }
            other => {
                return Err(format!(
                    "blob has unknown encoder kind {other} (image side {})",
                    k.image
                ));
            }
        };
        Ok(ModelShape {
            nh: k.nh as usize,
            encoder,
        })
    }

    /// Every tensor the model needs, in blob order.
    pub fn expected(&self) -> Vec<TensorSpec> {
        let nh = self.nh;
        let ne = self.encoder.ne();
        let mut out = Vec::new();
        let mut add = |names: &[&'static str], shapes: &[Shape]| {
            for (n, s) in names.iter().zip(shapes) {
                out.push(TensorSpec {
                    name: n,
                    shape: dims(s),
                });
            }
        };
        match self.encoder {
            EncoderShape::Mlp { np, ne } => add(&MLP_ENCODER, &mlp_shapes(np, ne)),
            EncoderShape::Cnn {
                channels, c1, k, ..
            } => add(&CNN_ENCODER, &cnn_shapes(channels, c1, k)),
        }
        add(&INIT, &init_shapes(ne, nh));
        add(&LSTM, &lstm_shapes(nh));
        add(&HEAD, &head_shapes(nh));
        out
    }

    /// Checks `tensors` against [`ModelShape::expected`] (each present once, right shape,
    /// finite, nothing else) and returns them in blob order.
    pub fn check_tensors(&self, tensors: &[Tensor]) -> Result<Vec<Tensor>, String> {
        for (i, t) in tensors.iter().enumerate() {
            if tensors[..i].iter().any(|u| u.name == t.name) {
                return Err(format!("blob has two tensors named `{}`", t.name));
            }
        }
        let expected = self.expected();
        if let Some(t) = tensors
            .iter()
            .find(|t| !expected.iter().any(|e| e.name == t.name))
        {
            return Err(format!(
                "blob has tensor `{}`, which this model does not use",
                t.name
            ));
        }
        let mut out = Vec::with_capacity(expected.len());
        for e in &expected {
            let t = tensors
                .iter()
                .find(|t| t.name == e.name)
                .ok_or_else(|| format!("blob lacks tensor `{}`", e.name))?;
            let count: usize = e.shape.iter().product();
            if t.shape != e.shape || t.data.len() != count {
                return Err(format!(
                    "blob tensor `{}` has shape {}, expected {}",
                    e.name,
                    shape_text(&t.shape),
                    shape_text(&e.shape)
                ));
            }
            if t.data.iter().any(|v| !v.is_finite()) {
                return Err(format!("blob tensor `{}` holds NaN or infinity", e.name));
            }
            out.push(t.clone());
        }
        Ok(out)
    }

    /// Parameter counts per part: encoder, init net h, init net c, LSTM, head.
    pub fn param_counts(&self) -> Vec<(&'static str, usize)> {
        let mut parts: Vec<(&'static str, usize)> = vec![
            ("encoder", 0),
            ("init h", 0),
            ("init c", 0),
            ("lstm", 0),
            ("head", 0),
        ];
        for t in self.expected() {
            let i = match t.name.split('.').take(2).collect::<Vec<_>>()[..] {
                ["init", "h"] => 1,
                ["init", "c"] => 2,
                ["lstm", ..] => 3,
                ["head", ..] => 4,
                _ => 0,
            };
            parts[i].1 += t.shape.iter().product::<usize>();
        }
        parts
    }
}
