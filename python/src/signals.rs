//! Signals from Python: a mapping of name → numpy array (`(N,)`, or `(B, N)` for a batch of B),
//! float32 or float64, checked and gathered into the engine's `[b][signal][t]` float32 layout.

use numpy::{
    PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods, dtype,
};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Signals gathered for the engine.
pub struct Gathered {
    /// `Some(B)` for a batch, `None` for one trace.
    pub batch: Option<usize>,
    /// Samples per signal.
    pub n: usize,
    /// Number of signals.
    pub count: usize,
    /// `[b][signal][t]`.
    pub data: Vec<f32>,
}

impl Gathered {
    /// Batch elements (1 for one trace).
    pub fn elements(&self) -> usize {
        self.batch.unwrap_or(1)
    }
}

/// A numpy array of `obj`, converting sequences with `numpy.asarray` (never copying an array).
fn as_array<'py>(py: Python<'py>, obj: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyUntypedArray>> {
    if let Ok(a) = obj.cast::<PyUntypedArray>() {
        return Ok(a.clone());
    }
    let np = py.import("numpy")?;
    let a = np.call_method1("asarray", (obj,))?;
    Ok(a.cast_into::<PyUntypedArray>()?)
}

/// Copies the first `n` samples of each row of `a` (shape `(N,)` or `(B, N)`) into
/// `out[b][slot][t]`, converting to f32; rejects a copied sample that is not finite as f32
/// (samples past `n` are neither read by the engine nor checked).
fn copy_into<T: numpy::Element + Copy + Into<f64>>(
    a: &Bound<'_, PyArrayDyn<T>>,
    name: &str,
    slot: usize,
    count: usize,
    n: usize,
    out: &mut [f32],
    conv: impl Fn(T) -> f32,
) -> PyResult<()> {
    let ro = a.try_readonly().map_err(|e| {
        PyValueError::new_err(format!("signal `{name}`: cannot read the array: {e}"))
    })?;
    let view = ro.as_array();
    let one = view.ndim() == 1;
    let rows = if one { 1 } else { view.shape()[0] };
    let full = view.shape()[view.ndim() - 1];
    let flat = view.as_slice();
    for b in 0..rows {
        let dst = &mut out[(b * count + slot) * n..(b * count + slot + 1) * n];
        match flat {
            Some(s) => {
                let row = &s[b * full..(b + 1) * full];
                for (d, &v) in dst.iter_mut().zip(row) {
                    *d = conv(v);
                }
            }
            None => {
                let row = if one {
                    view.view()
                } else {
                    view.index_axis(numpy::ndarray::Axis(0), b)
                };
                for (d, &v) in dst.iter_mut().zip(row.iter()) {
                    *d = conv(v);
                }
            }
        }
        // A branch-free fold over the converted samples, so the check of a long row vectorises.
        let finite = dst.iter().fold(true, |ok, v| ok & v.is_finite());
        if !finite {
            let row = if one {
                view.view()
            } else {
                view.index_axis(numpy::ndarray::Axis(0), b)
            };
            let (t, v) = row
                .iter()
                .take(n)
                .enumerate()
                .find(|(_, v)| !conv(**v).is_finite())
                .map_or((0, f64::NAN), |(t, &v)| (t, v.into()));
            let at = if one {
                format!("t={t}")
            } else {
                format!("[{b}, {t}]")
            };
            let (shown, why) = if v.is_nan() {
                ("nan".to_owned(), "")
            } else if v.is_finite() {
                (v.to_string(), " (not finite as float32)")
            } else {
                (if v > 0.0 { "inf" } else { "-inf" }.to_owned(), "")
            };
            return Err(PyValueError::new_err(format!(
                "signal `{name}`: expected finite samples, found {shown} at {at}{why}"
            )));
        }
    }
    Ok(())
}

/// Gathers the signals `names` from the mapping `signals`, keeping the first `take` samples
/// (all when `None`); every kept sample is checked.
pub fn gather(
    py: Python<'_>,
    names: &[String],
    signals: &Bound<'_, PyAny>,
    take: Option<usize>,
) -> PyResult<Gathered> {
    if !signals.is_instance_of::<PyDict>() && !signals.hasattr("__getitem__").unwrap_or(false) {
        return Err(PyTypeError::new_err(format!(
            "signals: expected a dict of signal name -> array, found {}",
            signals.get_type().name()?
        )));
    }
    let mut arrays = Vec::with_capacity(names.len());
    let mut shape: Option<(Vec<usize>, String)> = None;
    for name in names {
        let obj = match signals.get_item(name) {
            Ok(o) => o,
            Err(e) if e.is_instance_of::<pyo3::exceptions::PyKeyError>(py) => {
                return Err(PyValueError::new_err(format!(
                    "signals: missing `{name}` (the spec reads {})",
                    names.join(", ")
                )));
            }
            Err(e) => return Err(e),
        };
        let a = as_array(py, &obj)?;
        let dt = a.dtype();
        let f32_ = dt.is_equiv_to(&dtype::<f32>(py));
        let f64_ = dt.is_equiv_to(&dtype::<f64>(py));
        if !f32_ && !f64_ {
            return Err(PyTypeError::new_err(format!(
                "signal `{name}`: dtype {}, expected float32 or float64",
                dt.str()?
            )));
        }
        let sh = a.shape().to_vec();
        if sh.is_empty() || sh.len() > 2 {
            return Err(PyValueError::new_err(format!(
                "signal `{name}`: shape {sh:?}, expected (N,) or (B, N)"
            )));
        }
        if sh[sh.len() - 1] == 0 {
            return Err(PyValueError::new_err(format!(
                "signal `{name}`: no samples (shape {sh:?})"
            )));
        }
        match &shape {
            None => shape = Some((sh.clone(), name.clone())),
            Some((s, first)) if *s != sh => {
                return Err(PyValueError::new_err(format!(
                    "signals: `{first}` has shape {s:?} but `{name}` has shape {sh:?}; all signals need the same shape"
                )));
            }
            Some(_) => {}
        }
        arrays.push((a, f32_));
    }
    let (sh, _) = shape.ok_or_else(|| PyValueError::new_err("the spec reads no signals"))?;
    let (batch, n) = match sh[..] {
        [n] => (None, n),
        [b, n] => (Some(b), n),
        _ => unreachable!("checked above"),
    };
    let n = take.map_or(n, |k| k.clamp(1, n));
    let count = names.len();
    let total = batch
        .unwrap_or(1)
        .checked_mul(count)
        .and_then(|x| x.checked_mul(n))
        .ok_or_else(|| PyValueError::new_err("signals: too many samples"))?;
    let mut data = vec![0.0f32; total];
    for (slot, ((a, is_f32), name)) in arrays.iter().zip(names).enumerate() {
        if *is_f32 {
            let a = a.cast::<PyArrayDyn<f32>>()?;
            copy_into(a, name, slot, count, n, &mut data, |v| v)?;
        } else {
            let a = a.cast::<PyArrayDyn<f64>>()?;
            copy_into(a, name, slot, count, n, &mut data, |v| v as f32)?;
        }
    }
    Ok(Gathered {
        batch,
        n,
        count,
        data,
    })
}
