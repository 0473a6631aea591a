//! Experiments 1 and 2: the γ and K ablations. Each model runs π_θ in closed loop (TF, no
//! adaptation) under the plant's disturbance on the same random samples; we report the
//! robustness distribution and which side of the obstacle the runs pass.

use super::models::{
    self, AblationModel, AblationSpec, GAMMA_DEFAULT, GAMMAS, ROUNDS, ROUNDS_DEFAULT,
};
use super::{ReportError, ReportOptions, Section, Sizes, evaluate, link, num};
use crate::closed_loop::StrategyKind;
use crate::figure::{self, EndMark, Line, Panel};
use crate::simulate::{Trial, TrialResult, TrialSpec, sample_trials};
use crate::stats::{median, quantile};
use crate::table::{Align, Table};
use crate::task::{Env, Shape, Task};
use std::path::Path;
use std::time::Instant;
use tfstl::controller::Strategy;

/// Seed offset of the ablations' samples (distinct from the other experiments').
const SEED_OFFSET: u64 = 1_000;
/// Environments of the trajectory figure.
pub const FIGURE_ENVS: [f32; 3] = [2.5, 5.5, 8.5];

/// Every model both ablations need: γ ∈ [`GAMMAS`] at K = 5 and K ∈ [`ROUNDS`] at γ = 1.4
/// (ten distinct; `quick`: tiny versions of the same ten). `done` hears about each model as it
/// is ready.
pub fn obtain_models(
    quick: bool,
    shipped: &Path,
    work: &Path,
    threads: usize,
    done: &mut dyn FnMut(&AblationModel),
) -> Result<Vec<AblationModel>, ReportError> {
    let mut specs: Vec<AblationSpec> = GAMMAS
        .iter()
        .map(|&gamma| AblationSpec {
            gamma,
            rounds: ROUNDS_DEFAULT,
        })
        .collect();
    for &rounds in &ROUNDS {
        let s = AblationSpec {
            gamma: GAMMA_DEFAULT,
            rounds,
        };
        if !specs.contains(&s) {
            specs.push(s);
        }
    }
    let mut out = Vec::with_capacity(specs.len());
    for s in &specs {
        let m = models::obtain(s, quick, shipped, work, threads)?;
        done(&m);
        out.push(m);
    }
    Ok(out)
}

/// Which side of a disc a path passes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// At the first sample level with or above the centre, left of it.
    Left,
    /// Right of it.
    Right,
    /// The path never gets level with the centre.
    Never,
}

/// The side of the disc `(centre, _)` that `states` pass: `x` against the centre's at the first
/// sample with `y ≥` the centre's.
pub fn side(centre: [f32; 2], states: &[[f32; 4]]) -> Side {
    match states.iter().find(|x| x[1] >= centre[1]) {
        Some(x) if x[0] < centre[0] => Side::Left,
        Some(_) => Side::Right,
        None => Side::Never,
    }
}

/// The disc the task's driver avoids (the obstacle) in `env`.
fn obstacle(task: &Task, env: &Env) -> Option<[f32; 2]> {
    let i = task.driver()?.avoid;
    match task.region(env, i)? {
        Shape::Disc { centre, .. } => Some(centre),
        Shape::Box { lo, hi } => Some([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])]),
    }
}

/// Robustness statistics of one model.
#[derive(Clone, Debug, PartialEq)]
pub struct RhoStats {
    /// Runs.
    pub n: usize,
    /// Runs with ρ > 0.
    pub successes: usize,
    /// Mean ρ.
    pub mean: f64,
    /// Median ρ.
    pub median: f64,
    /// 10th percentile ([`crate::stats::quantile`]).
    pub p10: f64,
    /// Runs passing left / right of the obstacle / never level with it.
    pub sides: [usize; 3],
}

/// Statistics of the TF runs in `results`.
pub fn rho_stats(task: &Task, results: &[TrialResult]) -> RhoStats {
    let mut rho: Vec<f64> = Vec::new();
    let mut sides = [0usize; 3];
    for r in results {
        for run in &r.runs {
            rho.push(f64::from(run.rho));
            let s = obstacle(task, &r.trial.env).map_or(Side::Never, |c| side(c, &run.states));
            sides[match s {
                Side::Left => 0,
                Side::Right => 1,
                Side::Never => 2,
            }] += 1;
        }
    }
    rho.sort_by(f64::total_cmp);
    let n = rho.len();
    RhoStats {
        n,
        successes: rho.iter().filter(|&&v| v > 0.0).count(),
        mean: if n == 0 {
            f64::NAN
        } else {
            rho.iter().sum::<f64>() / n as f64
        },
        median: median(&rho).unwrap_or(f64::NAN),
        p10: quantile(&rho, 0.1).unwrap_or(f64::NAN),
        sides,
    }
}

fn rho_values(results: &[TrialResult]) -> Vec<f64> {
    results
        .iter()
        .flat_map(|r| r.runs.iter().map(|run| f64::from(run.rho)))
        .collect()
}

const TF: [StrategyKind; 1] = [StrategyKind::Runtime(Strategy::Tf)];

/// The ablations' `sizes.ablation_samples` (environment, initial state, disturbance) samples.
pub fn samples(task: &Task, o: &ReportOptions, sizes: &Sizes) -> Vec<Trial> {
    sample_trials(
        task,
        &TrialSpec {
            trials: sizes.ablation_samples,
            seed: o.seed + SEED_OFFSET,
            env: None,
            disturbance: true,
        },
        task.horizon(),
    )
}

fn stats_row(
    label: String,
    paper: &str,
    s: &RhoStats,
    m: &AblationModel,
    base: &Path,
) -> Vec<String> {
    vec![
        label,
        paper.to_owned(),
        format!(
            "{}/{} ({:.0} %)",
            s.successes,
            s.n,
            100.0 * s.successes as f64 / s.n.max(1) as f64
        ),
        num(s.mean),
        num(s.median),
        num(s.p10),
        format!("{} / {} / {}", s.sides[0], s.sides[1], s.sides[2]),
        format!("`{}`", link(base, &m.blob)),
    ]
}

const HEADER: [&str; 8] = [
    "model",
    "paper",
    "success (ρ > 0)",
    "mean ρ",
    "median ρ",
    "p10 ρ",
    "obstacle left / right / never",
    "blob",
];

/// Left-aligns the text columns of [`HEADER`].
fn text_columns(mut t: Table) -> Table {
    for i in [1, 6, 7] {
        t.align[i] = Align::Left;
    }
    t
}

/// Experiment 1: γ ∈ {0, 0.35, 0.7, 1.4, 2.8} at K = 5.
pub fn gamma_section(
    task: &Task,
    models: &[AblationModel],
    trials: &[Trial],
    sizes: &Sizes,
    o: &ReportOptions,
    threads: usize,
) -> Result<Section, ReportError> {
    let t = Instant::now();
    let rows = GAMMAS.map(|gamma| {
        let paper = if gamma == 0.0 {
            "passes the obstacle on one side only"
        } else if gamma == GAMMA_DEFAULT {
            "best"
        } else {
            ""
        };
        (format!("γ = {gamma}"), paper, gamma, ROUNDS_DEFAULT)
    });
    let (table, groups) = tf_rows(task, models, trials, &rows, o, threads)?;
    let mut panels = Vec::new();
    for (label, _, gamma, rounds) in &rows {
        let m = find(models, *gamma, *rounds)?;
        panels.extend(path_panels(task, m, label, sizes, o, threads)?);
    }
    let box_png = o.out.join("gamma_ablation.png");
    box_figure(
        &box_png,
        &format!(
            "γ ablation: robustness of {} closed-loop TF runs per model (K = {ROUNDS_DEFAULT})",
            trials.len()
        ),
        &groups,
    )?;
    let traj_png = o.out.join("gamma_trajectories.png");
    trajectory_figure(
        &traj_png,
        task,
        &panels,
        "γ ablation: TF runs (rows: γ; columns: x_cov)",
    )?;
    let body = format!(
        "Controllers trained with imitation weight γ ∈ {{0, 0.35, 0.7, 1.4, 2.8}} (K = {ROUNDS_DEFAULT} adversarial rounds), each run as TF (π_θ in closed loop, no adaptation) under the plant disturbance on the same {} random (environment, initial state, disturbance) samples. The paper reports that with γ = 0 (no imitation) the controller only passes the obstacle on one side, and that γ = 1.4 is best; the `left / right / never` column counts on which side of the obstacle's centre the runs are when they first get level with it.\n\n{}\n![γ ablation: robustness]({})\n\n![γ ablation: trajectories]({})\n",
        trials.len(),
        table.to_markdown(),
        link(&o.out, &box_png),
        link(&o.out, &traj_png)
    );
    Ok(Section {
        title: "γ ablation".into(),
        body,
        figures: vec![box_png, traj_png],
        seconds: t.elapsed().as_secs_f64(),
    })
}

/// Experiment 2: K ∈ {0, …, 5} at γ = 1.4.
pub fn k_section(
    task: &Task,
    models: &[AblationModel],
    trials: &[Trial],
    o: &ReportOptions,
    threads: usize,
) -> Result<Section, ReportError> {
    let t = Instant::now();
    let rows = ROUNDS.map(|k| (format!("K = {k}"), "", GAMMA_DEFAULT, k));
    let (table, groups) = tf_rows(task, models, trials, &rows, o, threads)?;
    let png = o.out.join("k_ablation.png");
    box_figure(
        &png,
        &format!(
            "K ablation: robustness of {} closed-loop TF runs per model (γ = {GAMMA_DEFAULT})",
            trials.len()
        ),
        &groups,
    )?;
    let body = format!(
        "Controllers trained with K ∈ {{0, …, 5}} rounds of adversarial sample search and retraining at γ = {GAMMA_DEFAULT}, evaluated like the γ ablation on the same samples. The paper shows this ablation as a figure; it quotes no numbers to set beside ours.\n\n{}\n![K ablation]({})\n",
        table.to_markdown(),
        link(&o.out, &png)
    );
    Ok(Section {
        title: "K ablation".into(),
        body,
        figures: vec![png],
        seconds: t.elapsed().as_secs_f64(),
    })
}

/// TF runs of the model of each row `(label, paper's remark, γ, K)` on `trials`: the table
/// (a row per model) and the box-plot groups (one per model, every run's ρ).
fn tf_rows(
    task: &Task,
    models: &[AblationModel],
    trials: &[Trial],
    rows: &[(String, &str, f32, usize)],
    o: &ReportOptions,
    threads: usize,
) -> Result<(Table, Vec<(String, Vec<f64>)>), ReportError> {
    let mut table = text_columns(Table::new(HEADER));
    let mut groups = Vec::new();
    for (label, paper, gamma, rounds) in rows {
        let m = find(models, *gamma, *rounds)?;
        let res = evaluate(&m.blob, task, trials, &TF, threads)?;
        let s = rho_stats(task, &res);
        table.push(stats_row(label.clone(), paper, &s, m, &o.out));
        groups.push((label.clone(), rho_values(&res)));
    }
    Ok((table, groups))
}

/// A titled box plot of ρ per group, 900 × 560.
fn box_figure(path: &Path, title: &str, groups: &[(String, Vec<f64>)]) -> Result<(), ReportError> {
    figure::png(path, (900, 560), |root| {
        let body = figure::titled(root, title)?;
        figure::boxplot(&body, "ρ", groups, &[])
    })?;
    Ok(())
}

fn find(
    models: &[AblationModel],
    gamma: f32,
    rounds: usize,
) -> Result<&AblationModel, ReportError> {
    models
        .iter()
        .find(|m| m.spec.gamma == gamma && m.spec.rounds == rounds)
        .ok_or_else(|| ReportError(format!("no ablation model γ = {gamma}, K = {rounds}")))
}

/// A row of panels for model `m`: one per environment of [`FIGURE_ENVS`], each with
/// `sizes.ablation_paths` TF runs from random initial states.
fn path_panels(
    task: &Task,
    m: &AblationModel,
    label: &str,
    sizes: &Sizes,
    o: &ReportOptions,
    threads: usize,
) -> Result<Vec<Panel>, ReportError> {
    let mut out = Vec::new();
    for (j, &x) in FIGURE_ENVS.iter().enumerate() {
        let env = task.env(&[x]).map_err(|e| ReportError(e.to_string()))?;
        let trials = sample_trials(
            task,
            &TrialSpec {
                trials: sizes.ablation_paths,
                seed: o.seed + SEED_OFFSET + 1 + j as u64,
                env: Some(env.clone()),
                disturbance: true,
            },
            task.horizon(),
        );
        let res = evaluate(&m.blob, task, &trials, &TF, threads)?;
        let ok = res.iter().filter(|r| r.runs[0].rho > 0.0).count();
        out.push(Panel {
            env,
            caption: format!("{label}, x_cov = {x}: {ok}/{} ρ > 0", res.len()),
            lines: res
                .iter()
                .enumerate()
                .map(|(i, r)| Line {
                    colour: crate::figure::style::run_colour(i),
                    states: r.runs[0].states.clone(),
                    end: EndMark::Colour,
                })
                .collect(),
        });
    }
    Ok(out)
}

fn trajectory_figure(
    path: &Path,
    task: &Task,
    panels: &[Panel],
    title: &str,
) -> Result<(), ReportError> {
    let cols = FIGURE_ENVS.len();
    let rows = panels.len().div_ceil(cols).max(1);
    figure::png(path, (cols as u32 * 300, rows as u32 * 320 + 40), |root| {
        let body = figure::titled(root, title)?;
        figure::map_grid(&body, task, panels, cols)
    })?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sides_of_a_disc() {
        let c = [5.0, 9.0];
        let left = [
            [5.0, 0.0, 0.0, 0.0],
            [3.0, 9.5, 0.0, 0.0],
            [5.0, 13.0, 0.0, 0.0],
        ];
        let right = [[5.0, 0.0, 0.0, 0.0], [7.0, 9.0, 0.0, 0.0]];
        let never = [[5.0, 0.0, 0.0, 0.0], [5.0, 8.9, 0.0, 0.0]];
        assert_eq!(side(c, &left), Side::Left);
        assert_eq!(side(c, &right), Side::Right);
        assert_eq!(side(c, &never), Side::Never);
    }
}
