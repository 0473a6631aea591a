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
//! `static`s.
#![no_std]
#![cfg_attr(docsrs, feature(doc_cfg))]

#[cfg(feature = "std")]
extern crate std;

pub mod adapt;
pub mod controller;
pub mod dynamics;
pub mod encoder;
pub mod model;
pub mod nn;
pub mod optim;
pub mod policy;
pub mod rng;
pub mod robustness;
pub mod rollout;
pub mod stl;
pub mod weights;
