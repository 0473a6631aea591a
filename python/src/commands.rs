//! The CLI's commands as functions: `rollout`, `simulate`, `convert` (the Python wrappers in
//! `tfstl/__init__.py` give them their keyword arguments and turn paths and blobs into files).

use crate::host::{self, RolloutArgs, SimulateArgs};
use numpy::IntoPyArray;
use numpy::ndarray::Array2;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::path::PathBuf;

/// `tfstl rollout`: returns `{"states": (K+1, 4), "controls": (K, 2), "rho": float}`.
#[pyfunction]
#[pyo3(signature = (weights, x0, env, image=None, task=None, strategy="tf", disturbance="zero", steps=None, seed=0))]
pub fn _rollout<'py>(
    py: Python<'py>,
    weights: PathBuf,
    x0: Vec<f64>,
    env: Vec<(Option<String>, f64)>,
    image: Option<PathBuf>,
    task: Option<String>,
    strategy: &str,
    disturbance: &str,
    steps: Option<usize>,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let x0: [f64; 4] = x0.try_into().map_err(|v: Vec<f64>| {
        PyValueError::new_err(format!("x0: expected 4 numbers, found {}", v.len()))
    })?;
    let x0 = x0.map(|v| v as f32);
    if x0.iter().any(|v| !v.is_finite()) {
        return Err(PyValueError::new_err("x0: expected four finite numbers"));
    }
    let strategy = host::parse_strategy(strategy)
        .map_err(|e| PyValueError::new_err(format!("strategy: {e}")))?;
    let env = env.into_iter().map(|(n, v)| (n, v as f32)).collect();
    let a = RolloutArgs {
        weights,
        x0,
        env,
        image,
        task,
        strategy,
        disturbance: disturbance.to_owned(),
        steps,
        seed,
    };
    let (states, controls, rho) = py
        .detach(|| host::rollout(a))
        .map_err(PyValueError::new_err)?;
    let d = PyDict::new(py);
    let k = states.len();
    let s = Array2::from_shape_vec((k, 4), states.into_iter().flatten().collect())
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let kc = controls.len();
    let c = Array2::from_shape_vec((kc, 2), controls.into_iter().flatten().collect())
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    d.set_item("states", s.into_pyarray(py))?;
    d.set_item("controls", c.into_pyarray(py))?;
    d.set_item("rho", rho)?;
    Ok(d)
}

/// `tfstl simulate --json` as JSON text.
#[pyfunction]
#[pyo3(signature = (weights, task, strategies, trials, seed, x_cov, threads, progress))]
pub fn _simulate(
    py: Python<'_>,
    weights: PathBuf,
    task: String,
    strategies: String,
    trials: usize,
    seed: u64,
    x_cov: Option<f64>,
    threads: usize,
    progress: bool,
) -> PyResult<String> {
    let x_cov = x_cov.map(|x| x as f32);
    if x_cov.is_some_and(|x| !x.is_finite()) {
        return Err(PyValueError::new_err("x_cov: expected a finite number"));
    }
    let a = SimulateArgs {
        weights,
        task,
        strategies,
        trials,
        seed,
        x_cov,
        threads,
        progress,
    };
    py.detach(|| host::simulate(a))
        .map_err(PyValueError::new_err)
}

/// Writes `tensors` (a list of `(name, dtype, shape, bytes)` with numpy dtype strings such as
/// `<f4`) as a safetensors file at `path`.
#[pyfunction]
pub fn _write_safetensors(tensors: &Bound<'_, PyList>, path: PathBuf) -> PyResult<()> {
    use safetensors::Dtype;
    let mut out = Vec::with_capacity(tensors.len());
    for item in tensors.iter() {
        let (name, dt, shape, data): (String, String, Vec<usize>, Vec<u8>) = item.extract()?;
        let dtype = match dt.as_str() {
            "<f4" | "=f4" | "f4" => Dtype::F32,
            "<f8" | "=f8" | "f8" => Dtype::F64,
            "<f2" | "=f2" => Dtype::F16,
            "<i8" | "=i8" => Dtype::I64,
            "<i4" | "=i4" => Dtype::I32,
            "<i2" | "=i2" => Dtype::I16,
            "|i1" | "i1" => Dtype::I8,
            "|u1" | "u1" => Dtype::U8,
            "<u2" | "=u2" => Dtype::U16,
            "<u4" | "=u4" => Dtype::U32,
            "<u8" | "=u8" => Dtype::U64,
            "|b1" | "b1" => Dtype::BOOL,
            other => {
                return Err(PyTypeError::new_err(format!(
                    "{name}: dtype {other} cannot be converted (expected float32)"
                )));
            }
        };
        out.push((name, dtype, shape, data));
    }
    host::write_safetensors(&out, &path).map_err(PyValueError::new_err)
}

/// `tfstl convert --from pytorch PATH`, recording `source` as the blob's provenance source.
#[pyfunction]
#[pyo3(signature = (path, source, task=None, stats=None, image_side=None, note=None))]
pub fn _convert<'py>(
    py: Python<'py>,
    path: PathBuf,
    source: String,
    task: Option<String>,
    stats: Option<PathBuf>,
    image_side: Option<usize>,
    note: Option<String>,
) -> PyResult<Bound<'py, pyo3::types::PyBytes>> {
    let bytes = py
        .detach(|| host::convert(&path, &source, task, stats, image_side, note))
        .map_err(PyValueError::new_err)?;
    Ok(pyo3::types::PyBytes::new(py, &bytes))
}
