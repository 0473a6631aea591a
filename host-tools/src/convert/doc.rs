//! The JSON document of our own layout: the whole model in `--from json` / `--to json` files,
//! and (without tensors) the `tfstl` metadata entry of safetensors files. See
//! `weights/README.md` ("JSON layout").

use crate::caps::{HOST_CAP, HOST_NS, HOST_NT};
use crate::spec::{SignalNames, parse_host, print};
use crate::tfw::{HostConfig, OwnedProvenance, Tensor};
use serde::{Deserialize, Serialize};
use tfstl::adapt::AdaptConfig;
use tfstl::dynamics::Bicycle;
use tfstl::model::{NU, NX};
use tfstl::policy::Standardise;
use tfstl::stl::{Formula, Node, SignalTemplate};

/// `format` of every tfstl JSON document.
pub const FORMAT: &str = "tfstl-weights";
/// The document version this build reads and writes.
pub const DOC_VERSION: u32 = 1;

/// A tensor in a JSON file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TensorDoc {
    /// Our name.
    pub name: String,
    /// Shape, outermost first.
    pub shape: Vec<usize>,
    /// Values, row-major.
    pub data: Vec<f32>,
}

/// The configuration, field for field as the blob stores it (`ConfigWire`), except that the
/// formula may be left out when the document's `spec` text gives it, and `adapt` defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConfigDoc {
    /// Plant.
    pub dynamics: Bicycle,
    /// LSTM input mean `[x, y, ψ, V]`.
    pub input_mean: [f32; NX],
    /// LSTM input std.
    pub input_std: [f32; NX],
    /// Demonstration control mean `[a, δ]`.
    pub control_mean: [f32; NU],
    /// Demonstration control std.
    pub control_std: [f32; NU],
    /// Control steps per episode.
    pub horizon: u16,
    /// Environment parameter count.
    pub env_dim: u16,
    /// The spec as nodes in postfix order (root last); optional when `spec` is given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub formula: Option<Vec<Node>>,
    /// Signal maps at the zero environment and the environment terms.
    pub signals: SignalTemplate<HOST_NS, HOST_NT>,
    /// Adaptation defaults.
    #[serde(default)]
    pub adapt: AdaptConfig,
}

/// A whole document.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Doc {
    /// Always [`FORMAT`].
    pub format: String,
    /// [`DOC_VERSION`].
    pub version: u32,
    /// In safetensors metadata: the tensor naming, `tfstl` or `pytorch`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub layout: Option<String>,
    /// CNN image side (CNN models only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image_side: Option<usize>,
    /// The spec as text over the signal names (informative when `config.formula` is given;
    /// both must then print the same).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spec: Option<String>,
    /// The configuration.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub config: Option<ConfigDoc>,
    /// Provenance, carried into the blob unchanged.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provenance: Option<OwnedProvenance>,
    /// Tensors (JSON files only).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub tensors: Vec<TensorDoc>,
}

impl Doc {
    /// A document for `config` (tensors left empty).
    pub fn new(config: &HostConfig, provenance: &OwnedProvenance, image_side: usize) -> Doc {
        let names: Vec<String> = (0..config.signals.base.len())
            .map(|i| config.signals.base.name(i).unwrap_or("?").to_owned())
            .collect();
        Doc {
            format: FORMAT.into(),
            version: DOC_VERSION,
            layout: None,
            image_side: (image_side > 0).then_some(image_side),
            spec: Some(print(&config.formula, &names)),
            config: Some(ConfigDoc {
                dynamics: config.dynamics,
                input_mean: config.input.mean,
                input_std: config.input.std,
                control_mean: config.controls.mean,
                control_std: config.controls.std,
                horizon: config.horizon,
                env_dim: config.env_dim,
                formula: Some(config.formula.nodes().to_vec()),
                signals: config.signals.clone(),
                adapt: config.adapt,
            }),
            provenance: Some(provenance.clone()),
            tensors: Vec::new(),
        }
    }

    /// Checks `format` and `version`.
    pub fn check_format(&self) -> Result<(), String> {
        if self.format != FORMAT {
            return Err(format!(
                "`format` is \"{}\", expected \"{FORMAT}\"",
                self.format
            ));
        }
        if self.version != DOC_VERSION {
            return Err(format!(
                "document version {} is not supported (this build reads version {DOC_VERSION})",
                self.version
            ));
        }
        Ok(())
    }

    /// The configuration, checked; `None` when the document has none.
    pub fn host_config(&self) -> Result<Option<HostConfig>, String> {
        let Some(c) = &self.config else {
            return Ok(None);
        };
        let names: Vec<String> = (0..c.signals.base.len())
            .map(|i| c.signals.base.name(i).unwrap_or("?").to_owned())
            .collect();
        let from_text = match &self.spec {
            Some(text) => {
                let mut sn = SignalNames::fixed(names.iter().cloned());
                let f = parse_host(text, &mut sn)
                    .map_err(|e| format!("spec: {}", e.in_source(text)))?;
                Some(f)
            }
            None => None,
        };
        let formula: Formula<HOST_CAP> = match (&c.formula, from_text) {
            (Some(nodes), text) => {
                let f = Formula::from_nodes(nodes).map_err(|e| format!("config.formula: {e}"))?;
                if let Some(t) = text {
                    let (a, b) = (print(&f, &names), print(&t, &names));
                    if a != b {
                        return Err(format!(
                            "`spec` and `config.formula` disagree: `{b}` vs `{a}`"
                        ));
                    }
                }
                f
            }
            (None, Some(t)) => t,
            (None, None) => return Err("config has no formula and the document no spec".into()),
        };
        let config = HostConfig {
            dynamics: c.dynamics,
            input: Standardise {
                mean: c.input_mean,
                std: c.input_std,
            },
            controls: Standardise {
                mean: c.control_mean,
                std: c.control_std,
            },
            horizon: c.horizon,
            env_dim: c.env_dim,
            formula,
            signals: c.signals.clone(),
            adapt: c.adapt,
        };
        config.check().map_err(|e| format!("config: {e}"))?;
        Ok(Some(config))
    }

    /// The tensors as owned tensors.
    pub fn owned_tensors(&self) -> Vec<Tensor> {
        self.tensors
            .iter()
            .map(|t| Tensor {
                name: t.name.clone(),
                shape: t.shape.clone(),
                data: t.data.clone(),
            })
            .collect()
    }

    /// This document as JSON text: pretty, with each tensor on one line.
    pub fn to_json(&self) -> String {
        let head = Doc {
            tensors: Vec::new(),
            ..self.clone()
        };
        // Serialising plain data (finite floats, string keys) cannot fail.
        let mut s = serde_json::to_string_pretty(&head).expect("JSON document");
        if !self.tensors.is_empty() {
            s.truncate(s.trim_end().len() - 1); // the closing brace
            s.truncate(s.trim_end().len());
            s.push_str(",\n  \"tensors\": [\n");
            for (i, t) in self.tensors.iter().enumerate() {
                s.push_str("    ");
                s.push_str(&serde_json::to_string(t).expect("JSON tensor"));
                s.push_str(if i + 1 < self.tensors.len() {
                    ",\n"
                } else {
                    "\n"
                });
            }
            s.push_str("  ]\n}");
        }
        s.push('\n');
        s
    }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(20_000))]
        /// JSON numbers written by serde_json read back as the same f32 bits (the JSON
        /// layout's exactness rests on it).
        #[test]
        fn f32_json_round_trip_is_exact(bits in any::<u32>()) {
            let v = f32::from_bits(bits);
            prop_assume!(v.is_finite());
            let text = serde_json::to_string(&v).unwrap();
            let back: f32 = serde_json::from_str(&text).unwrap();
            prop_assert_eq!(back.to_bits(), v.to_bits(), "{}", text);
        }
    }
}
