//! `tfstl simulate --plots DIR`: trajectories of the first trials, the robustness distribution
//! and the step-time distribution of every strategy.

use super::{Simulation, StrategyKind, TrialResult, stats};
use crate::figure::{self, EndMark, FigureError, Line, MapLook, Panel};
use crate::task::Task;
use std::path::{Path, PathBuf};

/// Trials drawn in `trajectories.png` at most.
pub const MAX_PANELS: usize = 12;

/// The panels of `results` (first `max` trials), one path per strategy.
pub fn panels(results: &[TrialResult], strategies: &[StrategyKind], max: usize) -> Vec<Panel> {
    results
        .iter()
        .take(max)
        .map(|r| {
            let env = r
                .trial
                .env
                .params()
                .iter()
                .map(|v| format!("{v:.2}"))
                .collect::<Vec<_>>()
                .join(",");
            let ok = r.runs.iter().filter(|run| run.rho > 0.0).count();
            Panel {
                env: r.trial.env.clone(),
                caption: format!(
                    "trial {} env {env}: {ok}/{} ρ > 0",
                    r.trial.index,
                    r.runs.len()
                ),
                lines: r
                    .runs
                    .iter()
                    .map(|run| Line {
                        colour: figure::strategy_colour(
                            &run.strategy.name(),
                            strategies
                                .iter()
                                .position(|s| *s == run.strategy)
                                .unwrap_or(0),
                        ),
                        states: run.states.clone(),
                        end: EndMark::Colour,
                    })
                    .collect(),
            }
        })
        .collect()
}

/// Legend entries for `strategies`.
pub fn legend(strategies: &[StrategyKind]) -> Vec<(String, plotters::style::RGBColor)> {
    strategies
        .iter()
        .enumerate()
        .map(|(i, s)| (s.label(), figure::strategy_colour(&s.name(), i)))
        .collect()
}

/// Robustness per strategy, as box-plot groups.
pub fn rho_groups(results: &[TrialResult], strategies: &[StrategyKind]) -> Vec<(String, Vec<f64>)> {
    strategies
        .iter()
        .map(|&s| {
            (
                s.name(),
                stats::rhos(results, s).into_iter().map(f64::from).collect(),
            )
        })
        .collect()
}

/// Step times (ms) per strategy: the stepping thread's CPU time (`cpu`) or wall-clock time.
pub fn time_groups(
    results: &[TrialResult],
    strategies: &[StrategyKind],
    cpu: bool,
) -> Vec<(String, Vec<f64>)> {
    strategies
        .iter()
        .map(|&s| {
            (
                s.name(),
                if cpu {
                    stats::step_cpu_ns(results, s)
                } else {
                    stats::step_ns(results, s)
                }
                .into_iter()
                .map(|n| n as f64 * 1e-6)
                .collect(),
            )
        })
        .collect()
}

/// Writes `trajectories.png`, `robustness.png` and `step_times.png` into `dir`.
pub fn write_plots(sim: &Simulation, task: &Task, dir: &Path) -> Result<Vec<PathBuf>, FigureError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| FigureError(format!("{}: cannot create: {e}", dir.display())))?;
    let n = sim.results.len();
    let ps = panels(&sim.results, &sim.strategies, MAX_PANELS);
    let cols = ps.len().clamp(1, 4);
    let rows = ps.len().div_ceil(cols).max(1);
    let traj = dir.join("trajectories.png");
    // Axes in metres, a legend for the strategies and one for the regions; paths nested
    // (first strategy widest) so strategies with the same trajectory all show.
    let look = MapLook {
        axes: true,
        nested: true,
    };
    figure::png(
        &traj,
        (cols as u32 * 340, rows as u32 * 370 + 100),
        |root| {
            let body = figure::titled(
                root,
                &format!(
                    "{} — first {} of {n} trials (paths drawn first are wider)",
                    sim.weights,
                    ps.len()
                ),
            )?;
            let (top, maps) = body.split_vertically(60);
            let (strategies, regions) = top.split_vertically(30);
            figure::legend(&strategies, &legend(&sim.strategies))?;
            figure::legend(&regions, &figure::region_legend(task))?;
            figure::map_grid_with(&maps, task, &ps, cols, look)
        },
    )?;
    let rho = dir.join("robustness.png");
    figure::png(&rho, (900, 560), |root| {
        let body = figure::titled(
            root,
            &format!("robustness of the executed trajectory, {n} trials (ρ > 0: success)"),
        )?;
        figure::boxplot(&body, "ρ", &rho_groups(&sim.results, &sim.strategies), &[])
    })?;
    let times = dir.join("step_times.png");
    figure::png(&times, (900, 560), |root| {
        let body = figure::titled(
            root,
            &format!(
                "compute time per control step: CPU time of the stepping thread ({} thread(s))",
                sim.threads
            ),
        )?;
        figure::ecdf(
            &body,
            "CPU ms per step",
            &time_groups(&sim.results, &sim.strategies, true),
        )
    })?;
    Ok(vec![traj, rho, times])
}
