//! What a rollout reads besides the blob: environment values (by name), the encoder's input
//! (parameter vector or image), and the disturbance sequence.

use super::Disturbance;
use crate::convert::task::built_in_task_of;
use crate::registry::EncoderInput;
use crate::spec::csv::SignalTable;
use crate::task::Task;
use crate::tfw::{EncoderShape, TfwFile, WeightsError};
use safetensors::{Dtype, SafeTensors};
use std::path::Path;
use tfstl::dynamics::{Bicycle, Dynamics};
use tfstl::rng::Rng;

/// One `--env` item: `NAME=VALUE`, or a bare `VALUE` (parameters in order).
#[derive(Clone, Debug, PartialEq)]
pub struct EnvArg {
    /// Parameter name, if given.
    pub name: Option<String>,
    /// Value.
    pub value: f32,
}

/// `x_cov=5.0` or `5.0`; several separated by commas.
pub fn parse_env_arg(s: &str) -> Result<Vec<EnvArg>, String> {
    s.split(',')
        .map(|item| {
            let item = item.trim();
            let (name, v) = match item.split_once('=') {
                Some((n, v)) => (Some(n.trim().to_owned()), v.trim()),
                None => (None, item),
            };
            match v.parse::<f32>() {
                Ok(value) if value.is_finite() && name.as_ref().is_none_or(|n| !n.is_empty()) => {
                    Ok(EnvArg { name, value })
                }
                _ => Err(format!(
                    "expected NAME=VALUE (a finite number), found `{item}`"
                )),
            }
        })
        .collect()
}

/// What is known about the blob's environment.
pub struct EnvInfo {
    /// Parameter names (`env0`, `env1`, … when no task names them).
    pub names: Vec<String>,
    /// The task that renders the CNN's image and draws trials, if one is known.
    pub task: Option<Task>,
}

/// Names and task of the blob's environment: from `--task`, else from the built-in task whose
/// plant, spec and signals the blob carries, else generic names `env0`, `env1`, ….
pub fn env_info(f: &TfwFile, task: Option<&str>) -> Result<EnvInfo, WeightsError> {
    let task = match task {
        Some(arg) => {
            let t = Task::load(arg).map_err(|e| WeightsError(format!("--task: {e}")))?;
            if t.env_names().len() != f.config.env_dim as usize {
                return Err(WeightsError(format!(
                    "--task {arg}: the task has {} environment parameters, the blob {}",
                    t.env_names().len(),
                    f.config.env_dim
                )));
            }
            Some(t)
        }
        None => built_in_task_of(&f.config),
    };
    Ok(match task {
        Some(t) => EnvInfo {
            names: t.env_names().to_vec(),
            task: Some(t),
        },
        None => EnvInfo {
            names: (0..f.config.env_dim).map(|i| format!("env{i}")).collect(),
            task: None,
        },
    })
}

/// The environment vector from `--env` items.
pub fn env_values(info: &EnvInfo, args: &[EnvArg]) -> Result<Vec<f32>, WeightsError> {
    let n = info.names.len();
    let list = info.names.join(", ");
    let mut out: Vec<Option<f32>> = vec![None; n];
    let named = args.iter().filter(|a| a.name.is_some()).count();
    if named != 0 && named != args.len() {
        return Err(WeightsError(
            "--env: give every value as NAME=VALUE, or none".into(),
        ));
    }
    if named == 0 {
        if args.len() != n {
            let usage: Vec<String> = info.names.iter().map(|m| format!("{m}=VALUE")).collect();
            return Err(WeightsError(format!(
                "--env: the environment has {n} parameter(s) ({list}), {} given: pass --env {}",
                args.len(),
                usage.join(",")
            )));
        }
        return Ok(args.iter().map(|a| a.value).collect());
    }
    for a in args {
        let name = a.name.as_deref().unwrap_or_default();
        let i = info.names.iter().position(|m| m == name).ok_or_else(|| {
            WeightsError(format!(
                "--env: unknown parameter `{name}` (this blob's: {list})"
            ))
        })?;
        if out[i].replace(a.value).is_some() {
            return Err(WeightsError(format!("--env: `{name}` given twice")));
        }
    }
    out.iter()
        .enumerate()
        .map(|(i, v)| {
            v.ok_or_else(|| {
                WeightsError(format!(
                    "--env: missing `{}` (give --env {}=VALUE)",
                    info.names[i], info.names[i]
                ))
            })
        })
        .collect()
}

/// The disturbance of each of `steps` steps.
pub fn disturbances(
    d: &Disturbance,
    bike: &Bicycle,
    steps: usize,
) -> Result<Vec<[f32; 2]>, WeightsError> {
    Ok(match d {
        Disturbance::Zero => vec![[0.0; 2]; steps],
        Disturbance::Seed(seed) => {
            let std = Dynamics::<4, 2>::disturbance_std(bike);
            let mut rng = Rng::new(*seed);
            (0..steps)
                .map(|_| {
                    let a = std[0] * rng.gaussian();
                    let d = std[1] * rng.gaussian();
                    [a, d]
                })
                .collect()
        }
        Disturbance::File(p) => {
            let t = SignalTable::from_path(p).map_err(|e| WeightsError(e.to_string()))?;
            let col = |n: &str| {
                t.names()
                    .iter()
                    .position(|c| c == n)
                    .and_then(|i| t.signal(i))
                    .ok_or_else(|| {
                        WeightsError::at(
                            p.display(),
                            format!(
                                "needs columns `a` and `delta`, has {}",
                                t.names().join(", ")
                            ),
                        )
                    })
            };
            let (a, delta) = (col("a")?, col("delta")?);
            if t.len() < steps {
                return Err(WeightsError::at(
                    p.display(),
                    format!("{} rows, the rollout needs {steps}", t.len()),
                ));
            }
            (0..steps).map(|k| [a[k], delta[k]]).collect()
        }
    })
}

/// Reads the tensor `image` (`[channels, side, side]`, uint8 or float32) of a safetensors file.
pub fn read_image(path: &Path, channels: usize, side: usize) -> Result<Vec<f32>, WeightsError> {
    let shown = path.display().to_string();
    let bytes =
        std::fs::read(path).map_err(|e| WeightsError::at(&shown, format!("cannot read: {e}")))?;
    let st = SafeTensors::deserialize(&bytes)
        .map_err(|e| WeightsError::at(&shown, format!("not a safetensors file: {e}")))?;
    let t = st
        .tensor("image")
        .map_err(|_| WeightsError::at(&shown, "has no tensor named `image`"))?;
    if t.shape() != [channels, side, side] {
        return Err(WeightsError::at(
            &shown,
            format!(
                "image has shape {:?}, the blob's CNN reads [{channels}, {side}, {side}]",
                t.shape()
            ),
        ));
    }
    let data: Vec<f32> = match t.dtype() {
        Dtype::U8 => t.data().iter().map(|&b| f32::from(b)).collect(),
        Dtype::F32 => t
            .data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect(),
        d => {
            return Err(WeightsError::at(
                &shown,
                format!("image is {d:?}, expected uint8 or float32"),
            ));
        }
    };
    if data.iter().any(|v| !v.is_finite()) {
        return Err(WeightsError::at(&shown, "image holds NaN or infinity"));
    }
    Ok(data)
}

/// The encoder's input for `env`: the parameter vector (MLP), or the image from `image` or
/// rendered from the task (CNN).
pub fn encoder_input(
    f: &TfwFile,
    info: &EnvInfo,
    env: &[f32],
    image: Option<&Path>,
) -> Result<EncoderInput, WeightsError> {
    match f.shape.encoder {
        EncoderShape::Mlp { np, .. } => {
            if image.is_some() {
                return Err(WeightsError("--image is for CNN blobs; this blob's encoder is an MLP over the environment parameters".into()));
            }
            if np != env.len() {
                return Err(WeightsError(format!(
                    "the blob's MLP encoder reads {np} parameters but its environment has {}",
                    env.len()
                )));
            }
            Ok(EncoderInput::Params(env.to_vec()))
        }
        EncoderShape::Cnn { channels, side, .. } => {
            if let Some(p) = image {
                return read_image(p, channels, side)
                    .map(|data| EncoderInput::Image { channels, data });
            }
            let task = info.task.as_ref().ok_or_else(|| {
                WeightsError("this blob's task is not built in, so its image cannot be rendered: pass --image IMG.safetensors or --task FILE.toml".into())
            })?;
            let e = task.env(env).map_err(|e| WeightsError(e.to_string()))?;
            let img = task
                .render(&e, side)
                .map_err(|e| WeightsError(e.to_string()))?;
            if img.channels != channels {
                return Err(WeightsError(format!(
                    "the task renders {} image channels, the blob's CNN reads {channels}",
                    img.channels
                )));
            }
            Ok(EncoderInput::Image {
                channels,
                data: img.data.into_iter().map(f32::from).collect(),
            })
        }
    }
}
