//! # tfstl — trajectory-feedback STL controllers for microcontrollers
//!
//! `#![no_std]`, allocation-free, fixed-size. The crate flies the controllers of
//! Leung & Pavone, *Semi-Supervised Trajectory-Feedback Controller Synthesis for Signal Temporal
//! Logic Specifications* (ACC 2022): an LSTM reads the visited states, an MLP head turns its
//! output into a control, and when a Monte-Carlo rollout predicts a violation of the STL
//! specification the head takes a few gradient steps — inside the control period.
//!
//! Configuration (weights, spec) is read-only and separate from state (LSTM h/c, tape,
//! optimiser moments, scratch), which the caller owns, so firmware can keep everything in
//! `static`s; [`footprint`] gives the byte size of each such type for shapes known at run time.
//!
//! # Example: fly a controller from a blob
//!
//! A `.tfw` blob ([`weights`]) carries the weights, the plant, the STL spec and its signal
//! maps. Decoding checks everything and views the weights in place (keep the blob 16-byte
//! aligned, e.g. in flash); the caller owns the controller state.
//!
//! ```
//! use tfstl::controller::Strategy;
//! use tfstl::dynamics::Dynamics;
//! use tfstl::encoder::{MlpEncoder, MlpEncoderTape};
//! use tfstl::model::ModelState;
//! use tfstl::weights;
//!
//! #[repr(C, align(16))]
//! struct Aligned<T: ?Sized>(T);
//! static BLOB: &Aligned<[u8]> = &Aligned(*include_bytes!("../../tests/golden/tiny.tfw"));
//!
//! // Shapes are const generics checked against the blob's header: an MLP encoder over one
//! // environment parameter (code 3), hidden size 4, capacities for the spec.
//! const NH: usize = 4;
//! const CAP: usize = 32; // formula nodes
//! const NS: usize = 4; // signals
//! const NT: usize = 4; // signal-template terms
//! let model = weights::decode::<MlpEncoder<1, 3>, NH, 3, CAP, NS, NT>(&BLOB.0)?.model;
//! let ctl = model.controller(Strategy::TfStar(3));
//!
//! // The caller's capacities: the blob's T = 55 steps (N = T + 1 states), up to M = 4
//! // disturbance samples. On a device this is a `static` (its constructor is `const`).
//! const T: usize = 55;
//! const M: usize = 4;
//! type State = ModelState<NH, T, { T + 1 }, M, NS, CAP>;
//! let mut state = Box::new(State::new());
//! let env = [5.0]; // x_cov: where the coverage disc is
//! let mut x = [5.0, -3.0, 1.57, 0.5];
//! let mut scratch = MlpEncoderTape::zeros();
//! model.reset(&ctl, &mut state, &env, &env, &x, 42, &mut scratch)?;
//!
//! let plant = model.config.dynamics;
//! for _ in 0..5 {
//!     let (u, report) = match ctl.step(&mut state, &x) {
//!         Ok(step) => step,
//!         // A bad state is an error, never a NaN control: brake, wheel straight.
//!         Err(_) => (ctl.fallback(), Default::default()),
//!     };
//!     if let Some(a) = report.adapt {
//!         assert!(a.steps <= 3);
//!     }
//!     x = plant.step(&x, &plant.actuate(&u, &[0.0, 0.0]));
//! }
//! # Ok::<(), Box<dyn core::error::Error>>(())
//! ```
#![no_std]
#![cfg_attr(docsrs, feature(doc_cfg))]

#[cfg(feature = "std")]
extern crate std;

pub mod adapt;
pub mod controller;
pub mod dynamics;
pub mod encoder;
pub mod footprint;
pub mod model;
pub mod nn;
pub mod optim;
pub mod policy;
pub mod rng;
pub mod robustness;
pub mod rollout;
pub mod stl;
pub mod weights;
