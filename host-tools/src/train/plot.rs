//! Closed-loop trajectories of a trained controller as small multiples (the demonstrations'
//! drawing: regions, path with a dot per sample, start ring, end dot, ρ in the caption).

use super::TrainError;
use super::eval::Episode;
use crate::demos::{Demo, plot::plot_titled};
use crate::task::{Env, Task};
use std::path::Path;

/// Draws `episodes` into the PNG file `out` under `title`.
pub fn episodes(
    task: &Task,
    episodes: &[Episode],
    title: &str,
    out: &Path,
) -> Result<(), TrainError> {
    let runs: Vec<Demo> = episodes
        .iter()
        .map(|e| Demo {
            env: Env::new(e.env.clone()),
            states: e.states.clone(),
            controls: e.controls.clone(),
            rho: e.rho,
        })
        .collect();
    plot_titled(task, &runs, title, out).map_err(|e| TrainError::Plot(e.to_string()))
}
