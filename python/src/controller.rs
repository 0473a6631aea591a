//! `tfstl.Controller`: a blob's controller stepped from Python with the runtime's exact
//! semantics — the same decode, LSTM pack, state type and `reset`/`step` calls as
//! `tfstl rollout`.
//!
//! The runtime's model views the blob's bytes and the controller views the model, so the
//! decoded controller lives on a worker thread that owns the bytes (no self-referential struct,
//! no unsafe): `reset` and `step` are messages to it, answered in order. The thread ends when
//! the Python object is dropped.

use crate::host::{
    self, EncoderInput, HorizonVisitor, HostModel, HostState, HostView, ModelVisitor, TfwFile,
};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex};
use tfstl::adapt::AdaptReport;
use tfstl::controller::{StepError, Strategy};
use tfstl::model::{NU, NX};

/// A message to the worker.
pub enum Cmd {
    /// Start an episode.
    Reset {
        env: Vec<f32>,
        input: EncoderInput,
        x0: [f32; NX],
        seed: u64,
    },
    /// Consume a state, produce a control.
    Step { x: [f32; NX] },
}

/// Why a call failed: the exception class and its message.
#[derive(Debug)]
pub enum Fail {
    /// Bad input (`ValueError`).
    Value(String),
    /// Wrong use, e.g. before `reset` or after the horizon (`RuntimeError`).
    Runtime(String),
}

impl From<Fail> for PyErr {
    fn from(f: Fail) -> PyErr {
        match f {
            Fail::Value(m) => PyValueError::new_err(m),
            Fail::Runtime(m) => PyRuntimeError::new_err(m),
        }
    }
}

/// What a step returned.
pub struct Stepped {
    u: [f32; NU],
    t: u16,
    adapt: Option<AdaptReport>,
}

type Reply = Result<Option<Stepped>, Fail>;

/// The worker's ends of the channels.
struct Ends {
    rx: Receiver<Cmd>,
    tx: Sender<Reply>,
}

/// Serves commands with the decoded blob until the controller is dropped.
struct Serve<'a> {
    strategy: Strategy,
    ends: &'a Ends,
}

impl ModelVisitor for Serve<'_> {
    type Output = Result<(), String>;

    fn visit<V: HostView<NE>, const NE: usize, const NH: usize>(
        self,
        model: &HostModel<'_, V, NH, NE>,
    ) -> Result<(), String> {
        let h = Horizon {
            model,
            strategy: self.strategy,
            ends: self.ends,
            scratch: V::scratch(),
        };
        host::with_horizon(model.config.horizon as usize, h).map_err(|e| e.0)?
    }
}

/// The decoded model at its horizon's const generics.
struct Horizon<'m, 'a, V: HostView<NE>, const NH: usize, const NE: usize> {
    model: &'m HostModel<'a, V, NH, NE>,
    strategy: Strategy,
    ends: &'m Ends,
    scratch: Box<V::Scratch>,
}

impl<V: HostView<NE>, const NH: usize, const NE: usize> HorizonVisitor
    for Horizon<'_, '_, V, NH, NE>
{
    type Output = Result<(), String>;

    fn run<const T: usize, const N: usize>(mut self) -> Result<(), String> {
        let model = self.model;
        let ctl = model.controller(self.strategy);
        let mut st: Box<HostState<NH, T, N>> = Box::new(HostState::new());
        // Decoded and allocated: the constructor may return.
        if self.ends.tx.send(Ok(None)).is_err() {
            return Ok(());
        }
        while let Ok(cmd) = self.ends.rx.recv() {
            let reply = match cmd {
                Cmd::Reset {
                    env,
                    input,
                    x0,
                    seed,
                } => V::input(&input).map_err(Fail::Value).and_then(|inp| {
                    model
                        .reset(&ctl, &mut st, &env, &inp, &x0, seed, &mut self.scratch)
                        .map(|()| None)
                        .map_err(|e| Fail::Value(format!("cannot start the episode: {e}")))
                }),
                Cmd::Step { x } => {
                    let t = st.time();
                    match ctl.step(&mut st, &x) {
                        Ok((u, r)) => Ok(Some(Stepped {
                            u,
                            t: r.t,
                            adapt: r.adapt,
                        })),
                        Err(e @ (StepError::NotReset | StepError::EpisodeOver)) => {
                            Err(Fail::Runtime(format!("step {t}: {e}")))
                        }
                        Err(e) => Err(Fail::Value(format!("step {t}: {e}"))),
                    }
                }
            };
            if self.ends.tx.send(reply).is_err() {
                break;
            }
        }
        Ok(())
    }
}

/// The Python side's ends of the channels.
struct Link {
    tx: Sender<Cmd>,
    rx: Receiver<Reply>,
}

impl Link {
    fn call(&self, cmd: Cmd) -> Reply {
        self.tx
            .send(cmd)
            .map_err(|_| Fail::Runtime("the controller's worker has stopped".into()))?;
        self.rx
            .recv()
            .map_err(|_| Fail::Runtime("the controller's worker has stopped".into()))?
    }
}

/// What a control step did.
#[pyclass(module = "tfstl._tfstl", name = "StepReport", frozen, get_all)]
pub struct StepReport {
    /// Index of the state that was consumed.
    t: u16,
    /// Whether adaptation took at least one optimiser step (TF* only).
    adapted: bool,
    /// Optimiser steps kept (0 without adaptation).
    steps: u8,
    /// E[ρ] with the head as it was on entry (TF* only, else `None`).
    rho_before: Option<f32>,
    /// E[ρ] with the head as it is on return (TF* only, else `None`).
    rho_after: Option<f32>,
    /// Whether a step was undone because something became non-finite.
    reverted: bool,
}

#[pymethods]
impl StepReport {
    fn __repr__(&self) -> String {
        let opt = |v: Option<f32>| v.map_or("None".to_owned(), |x| x.to_string());
        format!(
            "StepReport(t={}, adapted={}, steps={}, rho_before={}, rho_after={}, reverted={})",
            self.t,
            if self.adapted { "True" } else { "False" },
            self.steps,
            opt(self.rho_before),
            opt(self.rho_after),
            if self.reverted { "True" } else { "False" }
        )
    }
}

/// A blob's controller: `reset(env, x0, image=None)` once per episode, then `step(x)` once per
/// control period, exactly as the runtime (and `tfstl rollout`) runs it.
#[pyclass(module = "tfstl._tfstl", name = "Controller", frozen)]
pub struct Controller {
    file: Arc<TfwFile>,
    strategy: Strategy,
    seed: u64,
    link: Mutex<Link>,
}

/// A float sequence of exactly `K` values (the runtime judges their range and finiteness).
fn floats<const K: usize>(what: &str, v: Vec<f64>) -> PyResult<[f32; K]> {
    let a: [f64; K] = v.try_into().map_err(|v: Vec<f64>| {
        PyValueError::new_err(format!("{what}: expected {K} numbers, found {}", v.len()))
    })?;
    Ok(a.map(|x| x as f32))
}

impl Controller {
    /// Starts the worker for `file`.
    pub fn start(file: Arc<TfwFile>, strategy: Strategy, seed: u64) -> Result<Self, String> {
        let (tx, wrx) = channel::<Cmd>();
        let (wtx, rx) = channel::<Reply>();
        let f = Arc::clone(&file);
        std::thread::Builder::new()
            .name("tfstl-controller".into())
            .stack_size(host::WORKER_STACK)
            .spawn(move || {
                let ends = Ends { rx: wrx, tx: wtx };
                let served = host::with_model(
                    &f,
                    Serve {
                        strategy,
                        ends: &ends,
                    },
                );
                let err = match served {
                    Ok(Ok(())) => return,
                    Ok(Err(e)) => e,
                    Err(e) => e.0,
                };
                let _ = ends.tx.send(Err(Fail::Value(err)));
            })
            .map_err(|e| format!("cannot start the controller's worker thread: {e}"))?;
        match rx.recv() {
            Ok(Ok(_)) => {}
            Ok(Err(Fail::Value(m) | Fail::Runtime(m))) => return Err(m),
            Err(_) => return Err("the controller's worker stopped while decoding".into()),
        }
        Ok(Controller {
            file,
            strategy,
            seed,
            link: Mutex::new(Link { tx, rx }),
        })
    }

    fn call(&self, py: Python<'_>, cmd: Cmd) -> PyResult<Option<Stepped>> {
        py.detach(|| match self.link.lock() {
            Ok(l) => l.call(cmd),
            Err(_) => Err(Fail::Runtime(
                "the controller failed in another thread".into(),
            )),
        })
        .map_err(PyErr::from)
    }
}

#[pymethods]
impl Controller {
    #[new]
    #[pyo3(signature = (blob, strategy="tf", seed=0))]
    fn new(
        py: Python<'_>,
        blob: &Bound<'_, crate::blob::Blob>,
        strategy: &str,
        seed: u64,
    ) -> PyResult<Self> {
        let strategy = host::parse_strategy(strategy)
            .map_err(|e| PyValueError::new_err(format!("strategy: {e}")))?;
        let file = blob.get().file();
        py.detach(|| Controller::start(file, strategy, seed))
            .map_err(PyValueError::new_err)
    }

    /// The strategy's name (`open-loop`, `tf`, `tfstarN`).
    #[getter]
    fn strategy(&self) -> String {
        host::strategy_name(self.strategy)
    }

    /// Seed of the controller's own disturbance samples (TF*), used by `reset`.
    #[getter]
    fn seed(&self) -> u64 {
        self.seed
    }

    /// Control steps per episode.
    #[getter]
    fn horizon(&self) -> u16 {
        self.file.config.horizon
    }

    /// Starts an episode in environment `env` (a dict name -> value, or the values in order)
    /// from state `x0 = (x, y, psi, V)`; `image` (CNN blobs: uint8 or float32
    /// `[channels, side, side]`) replaces the task's rendering of `env`. `seed` overrides the
    /// controller's seed for this episode.
    #[pyo3(signature = (env, x0, image=None, seed=None))]
    fn reset(
        &self,
        py: Python<'_>,
        env: &Bound<'_, PyAny>,
        x0: Vec<f64>,
        image: Option<&Bound<'_, PyAny>>,
        seed: Option<u64>,
    ) -> PyResult<()> {
        let x0 = floats::<NX>("x0", x0)?;
        let (env, input) = crate::blob::encoder_input(py, &self.file, env, image)?;
        self.call(
            py,
            Cmd::Reset {
                env,
                input,
                x0,
                seed: seed.unwrap_or(self.seed),
            },
        )?;
        Ok(())
    }

    /// Consumes state `x = (x, y, psi, V)`; returns `(u, report)` with `u = (a, delta)` the
    /// control and `report` a [`StepReport`]. A rejected state raises `ValueError` and leaves
    /// the controller as it was.
    fn step(&self, py: Python<'_>, x: Vec<f64>) -> PyResult<((f32, f32), StepReport)> {
        let x = floats::<NX>("x", x)?;
        let s = self
            .call(py, Cmd::Step { x })?
            .ok_or_else(|| PyRuntimeError::new_err("step: no control returned"))?;
        let r = match s.adapt {
            Some(a) => StepReport {
                t: s.t,
                adapted: a.steps > 0,
                steps: a.steps,
                rho_before: Some(a.rho_before),
                rho_after: Some(a.rho_after),
                reverted: a.reverted,
            },
            None => StepReport {
                t: s.t,
                adapted: false,
                steps: 0,
                rho_before: None,
                rho_after: None,
                reverted: false,
            },
        };
        Ok(((s.u[0], s.u[1]), r))
    }

    fn __repr__(&self) -> String {
        format!(
            "Controller(strategy={:?}, seed={}, horizon={})",
            host::strategy_name(self.strategy),
            self.seed,
            self.file.config.horizon
        )
    }
}
