//! The JSON training report: per-epoch loss curves, robustness distributions on a fixed
//! validation set after each phase, adversarial search results, timings, the config echo and
//! the closed-loop evaluation.

use super::eval::Evaluation;
use crate::stats::Quantiles;
use serde::{Deserialize, Serialize};

/// One epoch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    /// Epoch index (0-based, over the whole schedule).
    pub epoch: usize,
    /// 0 for the full phase, `k` for round `k`.
    pub round: usize,
    /// β.
    pub beta: f32,
    /// γ.
    pub gamma: f32,
    /// Probability of feeding back the model's own prediction.
    pub p_own: f32,
    /// Adam step size.
    pub lr: f32,
    /// Training samples.
    pub samples: usize,
    /// Minibatches (optimiser steps).
    pub batches: usize,
    /// Minibatches whose gradient was not finite (no step taken).
    pub skipped: usize,
    /// Mean batch loss.
    pub loss: f64,
    /// Mean `LeakyReLU(−ρ_β)`.
    pub stl_loss: f64,
    /// Mean imitation loss.
    pub imitation: f64,
    /// Mean smooth robustness of the training rollouts.
    pub rho_smooth: f64,
    /// Mean exact robustness of the training rollouts.
    pub rho: f64,
    /// Fraction of training rollouts with exact ρ > 0.
    pub satisfied: f64,
    /// Fraction of the open-loop jobs (the same rollouts' plans executed blind) with exact
    /// ρ > 0; absent without the open-loop loss.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub open_loop_satisfied: Option<f64>,
    /// Wall seconds of the epoch.
    pub seconds: f64,
    /// Of which: encoder forward passes.
    pub encoder_forward_s: f64,
    /// Encoder backward passes.
    pub encoder_backward_s: f64,
    /// Objectives (rollouts, robustness, imitation and their backward passes).
    pub objectives_s: f64,
    /// Gradient reduction and optimiser.
    pub update_s: f64,
}

/// The validation robustness after a phase, and (for rounds) the search before it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RoundRecord {
    /// 0: before training / after the full phase (see `when`); `k`: round `k`.
    pub round: usize,
    /// `initial`, `full`, `round`.
    pub when: String,
    /// Epochs done.
    pub epoch: usize,
    /// Candidates drawn by the adversarial search (rounds only).
    pub candidates: usize,
    /// Violating candidates found.
    pub found: usize,
    /// Samples added to the training set.
    pub added: usize,
    /// Environments (groups) added.
    pub added_envs: usize,
    /// Seconds the search took.
    pub search_s: f64,
    /// Exact robustness on the validation set (with disturbance).
    pub validation: Quantiles,
}

/// Timings of the whole run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    /// Threads used (of the last session, for a resumed run).
    pub threads: usize,
    /// Training wall seconds over all sessions (epochs, searches, validation).
    pub train_s: f64,
    /// Of which epochs.
    pub epochs_s: f64,
    /// Of which adversarial searches.
    pub search_s: f64,
    /// Of which validation.
    pub validation_s: f64,
    /// Seconds of the closed-loop evaluation.
    pub eval_s: f64,
    /// Load average (1, 5, 15 min) at the start of the last session, where the OS tells.
    pub load_start: Option<[f64; 3]>,
    /// Load average at the end.
    pub load_end: Option<[f64; 3]>,
}

/// The whole report.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Model name (the config file's stem).
    pub name: String,
    /// The config as TOML.
    pub config: String,
    /// Master seed.
    pub seed: u64,
    /// Parameter count (trainable and buffers).
    pub parameters: usize,
    /// Demonstrations used.
    pub demos: usize,
    /// Per epoch.
    pub epochs: Vec<EpochRecord>,
    /// After each phase.
    pub rounds: Vec<RoundRecord>,
    /// Timings.
    pub timings: Timings,
    /// Blob path and size (set at the end).
    pub blob: Option<(String, usize)>,
    /// Closed-loop evaluation (set at the end).
    #[serde(default, skip_deserializing)]
    pub eval: Vec<Evaluation>,
}

/// `/proc/loadavg`, where there is one.
pub fn load_average() -> Option<[f64; 3]> {
    let s = std::fs::read_to_string("/proc/loadavg").ok()?;
    let mut it = s.split_whitespace().map(|v| v.parse::<f64>().ok());
    Some([it.next()??, it.next()??, it.next()??])
}
