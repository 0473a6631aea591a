//! Every failure classified: could any controller have succeeded on that trial, or did ours
//! miss?
//!
//! A trial is **feasible** when a control sequence exists whose trajectory, under the trial's
//! own disturbance realisation, satisfies the spec (exact ρ > 0). That is the strongest
//! standard a controller can be held to and the weakest it can be excused by: a trial where no
//! sequence reaches ρ > 0 even knowing every future disturbance is one no causal controller
//! could win ("no controller could"); a failure on a feasible trial is a miss. Feasibility is
//! certified by any strategy's success on the trial; where every strategy failed it is decided
//! by [`super::solve`] from many starts: the executed controls of the strategies, the zero
//! plan, the scripted driver's runs and random plans. The undisturbed answer (`w = 0`) is
//! reported beside it.

use super::solve::{Problem, SolveError, SolveOptions, signals};
use crate::demos::driver::{DriverVersion, Style, drive};
use crate::simulate::Trial;
use crate::table::Table;
use crate::task::Task;
use crate::tfw::HostConfig;
use tfstl::model::NU;
use tfstl::rng::Rng;

/// Scripted-driver runs (each with its own style) used as starts.
pub const DRIVER_STARTS: usize = 4;

/// The feasibility of one trial.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Verdict {
    /// Trial index.
    pub index: usize,
    /// Best exact ρ found under the trial's disturbance.
    pub rho: f32,
    /// Best exact ρ found without disturbance.
    pub rho_zero: f32,
    /// The start that gave `rho`: a strategy name, `zero`, `driverK` or `randomK`.
    pub start: String,
    /// The controls that gave `rho`.
    #[serde(skip)]
    pub controls: Vec<[f32; NU]>,
}

impl Verdict {
    /// ρ > 0 reached under the trial's disturbance.
    pub fn feasible(&self) -> bool {
        self.rho > 0.0
    }
}

/// Names of the starts [`feasibility`] tries, in order, after `given` given ones.
fn start_names(given: usize, random: usize) -> Vec<String> {
    let mut v: Vec<String> = (0..given).map(|k| format!("strategy{k}")).collect();
    v.push("zero".into());
    v.extend((0..DRIVER_STARTS).map(|k| format!("driver{k}")));
    v.extend((0..random).map(|k| format!("random{k}")));
    v
}

/// The starts: the given controls, the zero plan, the driver's runs.
fn starts(task: &Task, trial: &Trial, given: &[Vec<[f32; NU]>]) -> Vec<Vec<[f32; NU]>> {
    let t = trial.w.len();
    let mut v: Vec<Vec<[f32; NU]>> = given.to_vec();
    v.push(vec![[0.0; NU]; t]);
    if let Some(roles) = task.driver() {
        let mut rng = Rng::new(0xd41e ^ trial.seed);
        for _ in 0..DRIVER_STARTS {
            let style = Style::sample(&mut rng, DriverVersion::V2);
            let mut c = drive(task, roles, &trial.env, trial.x0, &style, &mut rng)
                .map(|run| run.controls)
                .unwrap_or_default();
            c.resize(t, [0.0; NU]);
            v.push(c);
        }
    } else {
        v.extend((0..DRIVER_STARTS).map(|_| vec![[0.0; NU]; t]));
    }
    v
}

/// Decides the feasibility of `trial` for the blob's spec, starting from the `given` control
/// sequences (e.g. the strategies' executed ones) among others.
pub fn feasibility(
    config: &HostConfig,
    task: &Task,
    trial: &Trial,
    given: &[Vec<[f32; NU]>],
    opts: &SolveOptions,
) -> Result<Verdict, SolveError> {
    let sig = signals(config, trial.env.params())?;
    let st = starts(task, trial, given);
    let names = start_names(given.len(), opts.random_starts);
    let zero_w = vec![[0.0f32; NU]; trial.w.len()];
    let solve = |w: &[[f32; NU]]| {
        Problem {
            dynamics: &config.dynamics,
            formula: &config.formula,
            signals: &sig,
            x0: trial.x0,
            w,
            prefix: &[],
        }
        .solve(&st, opts)
    };
    let with_w = solve(&trial.w)?;
    let zero = solve(&zero_w)?;
    Ok(Verdict {
        index: trial.index,
        rho: with_w.rho,
        rho_zero: zero.rho,
        start: names.get(with_w.start).cloned().unwrap_or_default(),
        controls: with_w.controls,
    })
}

/// One strategy's failures by class.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct ClassCounts {
    /// The strategy's name.
    pub strategy: String,
    /// Trials.
    pub trials: usize,
    /// Successes (ρ > 0).
    pub successes: usize,
    /// Failures on infeasible trials: no controller could.
    pub infeasible: usize,
    /// Of the infeasible, those feasible without the disturbance.
    pub infeasible_zero_feasible: usize,
    /// Failures on feasible trials: missed.
    pub missed: usize,
    /// The missed trials' indices.
    pub missed_trials: Vec<usize>,
    /// Failures on trials without a verdict where no strategy succeeded.
    pub unclassified: usize,
}

/// Counts per class per strategy: `rho[i][j]` is strategy `j`'s ρ on trial `i`; a trial where
/// some strategy succeeded is feasible, the others are judged by `verdicts` (by trial index).
pub fn count(
    names: &[String],
    rho: &[Vec<f32>],
    verdicts: &std::collections::HashMap<usize, &Verdict>,
) -> Vec<ClassCounts> {
    names
        .iter()
        .enumerate()
        .map(|(j, name)| {
            let mut c = ClassCounts {
                strategy: name.clone(),
                trials: rho.len(),
                successes: 0,
                infeasible: 0,
                infeasible_zero_feasible: 0,
                missed: 0,
                missed_trials: Vec::new(),
                unclassified: 0,
            };
            for (i, r) in rho.iter().enumerate() {
                let Some(&me) = r.get(j) else { continue };
                if me > 0.0 {
                    c.successes += 1;
                    continue;
                }
                let certified = r.iter().any(|&v| v > 0.0);
                match (certified, verdicts.get(&i)) {
                    (true, _) => {
                        c.missed += 1;
                        c.missed_trials.push(i);
                    }
                    (false, Some(v)) if v.feasible() => {
                        c.missed += 1;
                        c.missed_trials.push(i);
                    }
                    (false, Some(v)) => {
                        c.infeasible += 1;
                        c.infeasible_zero_feasible += usize::from(v.rho_zero > 0.0);
                    }
                    (false, None) => c.unclassified += 1,
                }
            }
            c
        })
        .collect()
}

/// The classification table: per strategy, successes, failures where no controller could
/// succeed and failures that were missed.
pub fn table(rows: &[ClassCounts]) -> Table {
    let mut t = Table::new([
        "strategy",
        "success",
        "failed",
        "no controller could",
        "(feasible at w = 0)",
        "missed",
    ]);
    for c in rows {
        let failed = c.trials - c.successes;
        t.push([
            c.strategy.clone(),
            format!("{} / {}", c.successes, c.trials),
            failed.to_string(),
            c.infeasible.to_string(),
            c.infeasible_zero_feasible.to_string(),
            c.missed.to_string(),
        ]);
    }
    t
}
