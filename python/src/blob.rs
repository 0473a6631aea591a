//! `tfstl.Blob`: a checked `.tfw` weights blob.

use crate::host::{self, EncoderInput, EncoderShape, TfwFile};
use numpy::{
    PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods, dtype,
};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use std::path::PathBuf;
use std::sync::Arc;

/// A `.tfw` blob, checked as the runtime's decoder checks it (header, CRCs, configuration,
/// every tensor). `Blob.load(path)`, `Blob.from_bytes(b)`; bad bytes raise `ValueError`.
#[pyclass(module = "tfstl._tfstl", name = "Blob", frozen)]
pub struct Blob {
    file: Arc<TfwFile>,
    path: Option<PathBuf>,
}

impl Blob {
    /// The checked file.
    pub fn file(&self) -> Arc<TfwFile> {
        Arc::clone(&self.file)
    }

    /// The path it was loaded from.
    pub fn source_path(&self) -> Option<&PathBuf> {
        self.path.as_ref()
    }
}

#[pymethods]
impl Blob {
    /// Reads and checks the blob at `path`.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let bytes = std::fs::read(&path)?;
        let f = py
            .detach(|| host::parse_blob(bytes))
            .map_err(|e| PyValueError::new_err(format!("{}: {e}", path.display())))?;
        Ok(Blob {
            file: Arc::new(f),
            path: Some(path),
        })
    }

    /// Checks blob bytes.
    #[staticmethod]
    fn from_bytes(py: Python<'_>, data: &[u8]) -> PyResult<Self> {
        let bytes = data.to_vec();
        let f = py
            .detach(|| host::parse_blob(bytes))
            .map_err(PyValueError::new_err)?;
        Ok(Blob {
            file: Arc::new(f),
            path: None,
        })
    }

    /// The blob's bytes.
    fn to_bytes<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &self.file.bytes)
    }

    /// Writes the blob to `path`.
    fn save(&self, path: PathBuf) -> PyResult<()> {
        std::fs::write(&path, &self.file.bytes)?;
        Ok(())
    }

    /// The path it was loaded from (`None` for `from_bytes`).
    #[getter]
    fn path(&self) -> Option<PathBuf> {
        self.path.clone()
    }

    /// What `tfstl inspect --json` prints, as a dict; `samples` is its `--samples`.
    #[pyo3(signature = (samples=None))]
    fn info<'py>(&self, py: Python<'py>, samples: Option<usize>) -> PyResult<Bound<'py, PyAny>> {
        let shown = self
            .path
            .as_ref()
            .map_or_else(|| "<bytes>".to_owned(), |p| p.display().to_string());
        let json =
            host::inspect_json(&self.file, &shown, samples).map_err(PyValueError::new_err)?;
        py.import("json")?.call_method1("loads", (json,))
    }

    /// Control steps per episode.
    #[getter]
    fn horizon(&self) -> u16 {
        self.file.config.horizon
    }

    /// The spec's signal names, by index.
    #[getter]
    fn signals(&self) -> Vec<String> {
        self.file.signal_names()
    }

    /// The environment parameter names (`env0`, … where the blob's task is not built in).
    #[getter]
    fn env_names(&self) -> PyResult<Vec<String>> {
        host::env_names(&self.file).map_err(PyValueError::new_err)
    }

    /// One step of the blob's plant, `x' = step(x, actuate(u, w))` (the disturbance `w`
    /// defaults to zero), as `tfstl rollout` integrates it.
    #[pyo3(signature = (x, u, w=None))]
    fn plant_step(
        &self,
        x: Vec<f64>,
        u: Vec<f64>,
        w: Option<Vec<f64>>,
    ) -> PyResult<(f32, f32, f32, f32)> {
        let x = to_f32::<4>("x", x)?;
        let u = to_f32::<2>("u", u)?;
        let w = match w {
            Some(w) => to_f32::<2>("w", w)?,
            None => [0.0; 2],
        };
        let y = host::plant_step(&self.file, &x, &u, &w);
        Ok((y[0], y[1], y[2], y[3]))
    }

    fn __len__(&self) -> usize {
        self.file.bytes.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "Blob(NH={}, encoder={}, horizon={}, {} bytes)",
            self.file.shape.nh,
            self.file.shape.encoder.describe(),
            self.file.config.horizon,
            self.file.bytes.len()
        )
    }
}

fn to_f32<const K: usize>(what: &str, v: Vec<f64>) -> PyResult<[f32; K]> {
    let n = v.len();
    let a: [f64; K] = v
        .try_into()
        .map_err(|_| PyValueError::new_err(format!("{what}: expected {K} numbers, found {n}")))?;
    let out = a.map(|x| x as f32);
    if out.iter().any(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{what}: expected finite numbers, found {a:?}"
        )));
    }
    Ok(out)
}

/// The environment vector and the encoder's input for a reset: `env` a dict name -> value or
/// the values in order; `image` the CNN's input (`None`: rendered from the task).
pub fn encoder_input(
    py: Python<'_>,
    f: &TfwFile,
    env: &Bound<'_, PyAny>,
    image: Option<&Bound<'_, PyAny>>,
) -> PyResult<(Vec<f32>, EncoderInput)> {
    let (named, values) = if let Ok(d) = env.cast::<PyDict>() {
        let mut kv = Vec::with_capacity(d.len());
        for (k, v) in d.iter() {
            let k: String = k
                .extract()
                .map_err(|_| PyTypeError::new_err("env: keys must be parameter names (str)"))?;
            let v: f64 = v
                .extract()
                .map_err(|_| PyTypeError::new_err(format!("env: `{k}` must be a number")))?;
            kv.push((k, v as f32));
        }
        (Some(kv), None)
    } else {
        let v: Vec<f64> = env.extract().map_err(|_| {
            PyTypeError::new_err("env: expected a dict of name -> value or a sequence of numbers")
        })?;
        (None, Some(v.into_iter().map(|x| x as f32).collect()))
    };
    for v in named
        .iter()
        .flatten()
        .map(|(_, v)| v)
        .chain(values.iter().flatten())
    {
        if !v.is_finite() {
            return Err(PyValueError::new_err(format!(
                "env: expected finite numbers, found {v}"
            )));
        }
    }
    let (env, info) = host::environment(f, named, values).map_err(PyValueError::new_err)?;
    let Some(img) = image else {
        let input =
            host::encoder_input(f, &info, &env, None).map_err(|e| PyValueError::new_err(e.0))?;
        return Ok((env, input));
    };
    let EncoderShape::Cnn { channels, side, .. } = f.shape.encoder else {
        return Err(PyValueError::new_err(
            "image: this blob's encoder is an MLP over the environment parameters",
        ));
    };
    let a = img
        .cast::<PyUntypedArray>()
        .map_err(|_| PyTypeError::new_err("image: expected a numpy array (uint8 or float32)"))?;
    if a.shape() != [channels, side, side] {
        return Err(PyValueError::new_err(format!(
            "image: shape {:?}, the blob's CNN reads [{channels}, {side}, {side}]",
            a.shape()
        )));
    }
    let dt = a.dtype();
    let data: Vec<f32> = if dt.is_equiv_to(&dtype::<u8>(py)) {
        let a = a.cast::<PyArrayDyn<u8>>()?.try_readonly()?;
        a.as_array().iter().map(|&b| f32::from(b)).collect()
    } else if dt.is_equiv_to(&dtype::<f32>(py)) {
        let a = a.cast::<PyArrayDyn<f32>>()?.try_readonly()?;
        a.as_array().iter().copied().collect()
    } else {
        return Err(PyTypeError::new_err(format!(
            "image: dtype {}, expected uint8 or float32",
            dt.str()?
        )));
    };
    if data.iter().any(|v| !v.is_finite()) {
        return Err(PyValueError::new_err("image: holds NaN or infinity"));
    }
    Ok((env, EncoderInput::Image { channels, data }))
}
