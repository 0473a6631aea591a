//! `tfstl.Spec`: a parsed STL spec and its robustness, trace, gradient and explanation on numpy
//! signals, computed by the runtime's engine with the GIL released.

use crate::host::{self, HostFormula};
use crate::signals::{Gathered, gather};
use numpy::{IntoPyArray, PyArray1, ndarray::Array2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use std::sync::Mutex;
use std::time::Instant;
use tfstl::stl::{Mode, Signals, StlError, Workspace, workspace_floats};

/// What an evaluation computes.
#[derive(Clone, Copy, PartialEq, Eq)]
enum What {
    Rho,
    Trace,
    Grad,
}

/// Results, per batch element.
struct Out {
    rho: Vec<f32>,
    /// `[b][t]` (for `What::Trace`).
    trace: Vec<f32>,
    /// `[signal][b][t]` (for `What::Grad`).
    grad: Vec<f32>,
}

/// An STL specification (the syntax of `tfstl spec`).
///
/// `Spec(text)` parses `text`; a bad spec raises `ValueError` with the CLI's one-line message.
/// Signals are a dict of name -> array: `(N,)` for one trace, `(B, N)` for a batch of B
/// traces, float32 or float64 (computed in float32, the engine's precision); every sample a
/// call reads must be finite (exact `robustness` reads the first `horizon + 1` samples only).
#[pyclass(module = "tfstl._tfstl", name = "Spec", frozen)]
pub struct Spec {
    formula: Box<HostFormula>,
    names: Vec<String>,
    source: String,
    /// Reused workspace (uncontended in the common case; a second thread gets a fresh one).
    scratch: Mutex<Vec<f32>>,
}

fn stl_err(e: StlError) -> PyErr {
    PyValueError::new_err(format!("evaluation failed: {e}"))
}

impl Spec {
    /// Runs `what` on every batch element of `g` (no Python objects touched: called with the
    /// GIL released).
    fn run(
        &self,
        g: &Gathered,
        mode: Mode,
        what: What,
        ws: &mut Vec<f32>,
    ) -> Result<Out, StlError> {
        let f = &*self.formula;
        let (n, count, bs) = (g.n, g.count, g.elements());
        let need = workspace_floats(f.len(), n);
        if ws.len() < need {
            *ws = vec![0.0; need];
        }
        let mut out = Out {
            rho: vec![0.0; bs],
            trace: if what == What::Trace {
                vec![0.0; bs * n]
            } else {
                Vec::new()
            },
            grad: if what == What::Grad {
                vec![0.0; bs * count * n]
            } else {
                Vec::new()
            },
        };
        let mut grad = if what == What::Grad {
            vec![0.0; count * n]
        } else {
            Vec::new()
        };
        for b in 0..bs {
            let s = Signals::new(&g.data[b * count * n..(b + 1) * count * n], n)?;
            let mut w = Workspace::new(&mut ws[..need], &mut []);
            out.rho[b] = match what {
                What::Rho => f.robustness(s, mode, &mut w)?,
                What::Trace => {
                    let t = &mut out.trace[b * n..(b + 1) * n];
                    f.trace(s, mode, &mut w, t)?;
                    t[0]
                }
                What::Grad => {
                    let r = f.gradient(s, mode, &mut w, &mut grad)?;
                    for i in 0..count {
                        out.grad[(i * bs + b) * n..(i * bs + b + 1) * n]
                            .copy_from_slice(&grad[i * n..(i + 1) * n]);
                    }
                    r
                }
            };
        }
        Ok(out)
    }

    /// Samples that suffice: exact ρ(0) depends on the first `horizon + 1` samples only (every
    /// window it reads ends there, and exact min/max of the same samples are the same bits).
    /// Smooth until reads its recursion to the end of the signal, traces and gradients need
    /// every sample: those take all.
    fn take(&self, mode: Mode, what: What) -> Option<usize> {
        match (mode, what) {
            (Mode::Exact, What::Rho) => self
                .formula
                .horizon()
                .and_then(|h| usize::try_from(h).ok())
                .and_then(|h| h.checked_add(1)),
            _ => None,
        }
    }

    /// Gathers `signals`, runs `what` without the GIL.
    fn eval(
        &self,
        py: Python<'_>,
        signals: &Bound<'_, PyAny>,
        smooth: Option<f64>,
        what: What,
    ) -> PyResult<(Gathered, Out)> {
        let mode = host::mode(smooth).map_err(PyValueError::new_err)?;
        let mut g = gather(py, &self.names, signals, self.take(mode, what))?;
        let data = std::mem::take(&mut g.data);
        let (g, out) = py.detach(|| {
            let g = Gathered { data, ..g };
            let out = match self.scratch.try_lock() {
                Ok(mut ws) => self.run(&g, mode, what, &mut ws),
                Err(_) => self.run(&g, mode, what, &mut Vec::new()),
            };
            (g, out)
        });
        Ok((g, out.map_err(stl_err)?))
    }

    fn rho_object<'py>(
        py: Python<'py>,
        g: &Gathered,
        rho: Vec<f32>,
    ) -> PyResult<Bound<'py, PyAny>> {
        Ok(match g.batch {
            None => rho[0].into_pyobject(py)?.into_any(),
            Some(_) => PyArray1::from_vec(py, rho).into_any(),
        })
    }

    /// A `(N,)` or `(B, N)` float32 array from `[b][t]` data.
    fn rows<'py>(py: Python<'py>, g: &Gathered, v: Vec<f32>) -> PyResult<Bound<'py, PyAny>> {
        Ok(match g.batch {
            None => PyArray1::from_vec(py, v).into_any(),
            Some(b) => Array2::from_shape_vec((b, g.n), v)
                .map_err(|e| PyValueError::new_err(e.to_string()))?
                .into_pyarray(py)
                .into_any(),
        })
    }
}

#[pymethods]
impl Spec {
    #[new]
    fn new(text: &str) -> PyResult<Self> {
        let p = host::parse_spec(text).map_err(PyValueError::new_err)?;
        Ok(Spec {
            formula: p.formula,
            names: p.names,
            source: text.to_owned(),
            scratch: Mutex::new(Vec::new()),
        })
    }

    /// The signals the spec reads, in order of first appearance.
    #[getter]
    fn signals(&self) -> Vec<String> {
        self.names.clone()
    }

    /// Samples after `t` that ρ(t) depends on; `None` when an interval is unbounded.
    #[getter]
    fn horizon(&self) -> Option<u32> {
        self.formula.horizon()
    }

    /// Number of formula nodes.
    #[getter]
    fn nodes(&self) -> usize {
        self.formula.len()
    }

    /// Nesting depth (a predicate has depth 1).
    #[getter]
    fn depth(&self) -> usize {
        self.formula.depth()
    }

    /// The text the spec was made from.
    #[getter]
    fn source(&self) -> String {
        self.source.clone()
    }

    fn __str__(&self) -> String {
        host::spec_text(&self.formula, &self.names)
    }

    fn __repr__(&self) -> String {
        format!("Spec({:?})", host::spec_text(&self.formula, &self.names))
    }

    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let py = slf.py();
        let cls = slf.get_type().into_any();
        let args = PyTuple::new(py, [slf.get().source.clone()])?;
        Ok((cls, args))
    }

    /// ρ at t = 0: a float, or a float32 array `(B,)` for a batch. Exact semantics reads (and
    /// checks) the first `horizon + 1` samples only.
    #[pyo3(signature = (signals, smooth=None))]
    fn robustness<'py>(
        &self,
        py: Python<'py>,
        signals: &Bound<'py, PyAny>,
        smooth: Option<f64>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (g, out) = self.eval(py, signals, smooth, What::Rho)?;
        Self::rho_object(py, &g, out.rho)
    }

    /// ρ(t) at every sample: float32 `(N,)`, or `(B, N)` for a batch.
    #[pyo3(signature = (signals, smooth=None))]
    fn trace<'py>(
        &self,
        py: Python<'py>,
        signals: &Bound<'py, PyAny>,
        smooth: Option<f64>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (g, out) = self.eval(py, signals, smooth, What::Trace)?;
        Self::rows(py, &g, out.trace)
    }

    /// `(ρ, grad)`: ρ at t = 0 as `robustness` gives it, and a dict of signal name -> ∂ρ/∂signal
    /// (float32, the signal's shape). Exact semantics give the "first wins" subgradient.
    #[pyo3(signature = (signals, smooth=None))]
    fn robustness_and_grad<'py>(
        &self,
        py: Python<'py>,
        signals: &Bound<'py, PyAny>,
        smooth: Option<f64>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyDict>)> {
        let (g, mut out) = self.eval(py, signals, smooth, What::Grad)?;
        let per = g.elements() * g.n;
        let mut parts = Vec::with_capacity(self.names.len());
        for i in (0..self.names.len()).rev() {
            parts.push(out.grad.split_off(i * per));
        }
        let d = PyDict::new(py);
        for (name, v) in self.names.iter().zip(parts.into_iter().rev()) {
            d.set_item(name, Self::rows(py, &g, v)?)?;
        }
        Ok((Self::rho_object(py, &g, out.rho)?, d))
    }

    /// Which predicate and sample decide ρ(0) (exact semantics), as `tfstl spec eval
    /// --explain --json` reports it: `{"rho", "steps", "decided_by", "lines"}`.
    fn explain<'py>(
        &self,
        py: Python<'py>,
        signals: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let g = gather(py, &self.names, signals, None)?;
        if g.batch.is_some() {
            return Err(PyValueError::new_err(
                "explain takes one trace per signal (1-D arrays), not a batch",
            ));
        }
        let (f, names, n) = (&*self.formula, &self.names, g.n);
        let data = g.data;
        let json = py
            .detach(|| host::explain_json(f, names, n, data, false).map(|v| v.to_string()))
            .map_err(PyValueError::new_err)?;
        py.import("json")?.call_method1("loads", (json,))
    }

    /// Times the engine alone on `signals` (already gathered): `repeat` calls, returns each
    /// call's seconds (benchmarks compare it with the Python call).
    #[pyo3(signature = (signals, smooth=None, grad=false, repeat=10))]
    fn _engine_seconds(
        &self,
        py: Python<'_>,
        signals: &Bound<'_, PyAny>,
        smooth: Option<f64>,
        grad: bool,
        repeat: usize,
    ) -> PyResult<Vec<f64>> {
        let mode = host::mode(smooth).map_err(PyValueError::new_err)?;
        let what = if grad { What::Grad } else { What::Rho };
        let g = gather(py, &self.names, signals, self.take(mode, what))?;
        py.detach(|| {
            let mut ws = Vec::new();
            // One untimed call sizes the workspace, as a Spec's first call does.
            self.run(&g, mode, what, &mut ws)?;
            let mut times = Vec::with_capacity(repeat);
            for _ in 0..repeat {
                let t0 = Instant::now();
                let out = self.run(&g, mode, what, &mut ws)?;
                std::hint::black_box(&out.rho);
                times.push(t0.elapsed().as_secs_f64());
            }
            Ok(times)
        })
        .map_err(stl_err)
    }
}
