//! Experiment 3: the out-of-distribution environment `x_cov = 11` (training saw
//! `x_cov ∈ [1, 10]`), all five strategies: one run from the centre of the initial set (the
//! paper's figure shows one run per strategy), and the distribution over random initial states.

use super::{ReportError, ReportOptions, Section, Sizes, evaluate, link, num};
use crate::closed_loop::{ALL_STRATEGIES, StrategyKind};
use crate::figure::{self, EndMark, Line, Panel};
use crate::simulate::plot::rho_groups;
use crate::simulate::{TrialSpec, sample_trials, stats, x_cov_env};
use crate::table::Table;
use crate::task::Task;
use std::path::Path;
use std::time::Instant;

/// The out-of-distribution coverage centre.
pub const X_COV: f32 = 11.0;
/// Seed offset of this experiment's trials.
pub const SEED_OFFSET: u64 = 2_000;

/// The paper's robustness of its one run per strategy at `x_cov = 11`.
pub fn paper_rho(s: StrategyKind) -> Option<f64> {
    match s.name().as_str() {
        "open-loop" => Some(-1.08),
        "baseline" => Some(0.27),
        "tf" => Some(-0.29),
        "tfstar1" => Some(0.13),
        "tfstar3" => Some(0.42),
        _ => None,
    }
}

/// Runs the experiment with the blob at `main`.
pub fn section(
    task: &Task,
    main: &Path,
    sizes: &Sizes,
    o: &ReportOptions,
    threads: usize,
) -> Result<Section, ReportError> {
    let t = Instant::now();
    let env = x_cov_env(task, X_COV)?;
    let mut trials = sample_trials(
        task,
        &TrialSpec {
            trials: sizes.ood_trials + 1,
            seed: o.seed + SEED_OFFSET,
            env: Some(env.clone()),
            disturbance: true,
        },
        task.horizon(),
    );
    // Trial 0 starts at the centre of the initial set.
    let (lo, hi) = task.initial_set();
    trials[0].x0 = core::array::from_fn(|i| 0.5 * (lo[i] + hi[i]));
    let res = evaluate(main, task, &trials, &ALL_STRATEGIES, threads)?;
    let (shown, rest) = res
        .split_first()
        .ok_or_else(|| ReportError("no trials".into()))?;
    let summary = stats::summarise(&ALL_STRATEGIES, rest);
    let mut table = Table::new([
        "strategy",
        "paper ρ (one run)",
        "ours ρ (run from the centre)",
        "ours success (random x0)",
        "median ρ",
        "min ρ",
    ]);
    for (s, sum) in ALL_STRATEGIES.iter().zip(&summary) {
        let run = shown.runs.iter().find(|r| r.strategy == *s);
        table.push([
            s.label(),
            paper_rho(*s).map_or("–".into(), num),
            run.map_or("–".into(), |r| num(f64::from(r.rho))),
            format!(
                "{}/{} ({:.0} %)",
                sum.successes,
                sum.trials,
                100.0 * sum.success_rate
            ),
            num(sum.median_rho),
            num(sum.min_rho),
        ]);
    }
    let png = o.out.join("ood.png");
    let x0 = shown.trial.x0;
    let panel = Panel {
        env: env.clone(),
        caption: format!(
            "x_cov = {X_COV}, x0 = ({:.1}, {:.1}, {:.2}, {:.1})",
            x0[0], x0[1], x0[2], x0[3]
        ),
        lines: shown
            .runs
            .iter()
            .enumerate()
            .map(|(i, r)| Line {
                colour: figure::strategy_colour(&r.strategy.name(), i),
                states: r.states.clone(),
                end: EndMark::Colour,
            })
            .collect(),
    };
    let legend: Vec<_> = shown
        .runs
        .iter()
        .enumerate()
        .map(|(i, r)| {
            (
                format!("{} ρ={:+.2}", r.strategy.label(), r.rho),
                figure::strategy_colour(&r.strategy.name(), i),
            )
        })
        .collect();
    let groups = rho_groups(rest, &ALL_STRATEGIES);
    let paper: Vec<Option<f64>> = ALL_STRATEGIES.iter().map(|s| paper_rho(*s)).collect();
    figure::png(&png, (1400, 640), |root| {
        let body = figure::titled(
            root,
            &format!(
                "out of distribution, x_cov = {X_COV}: one run per strategy (left); ρ over {} random initial states, paper's values as red diamonds (right)",
                rest.len()
            ),
        )?;
        // The legend spans the figure: five labels with their ρ do not fit above the map.
        let (top, rest) = body.split_vertically(30);
        let (map, right) = rest.split_horizontally(620);
        figure::legend(&top, &legend)?;
        figure::map_panel(&map, task, &panel)?;
        figure::boxplot(&right, "ρ", &groups, &paper)
    })?;
    let body = format!(
        "`x_cov = {X_COV}` lies outside the training range [1, 10]. Every strategy of `{}` runs from the centre of the initial set under one disturbance sequence (the paper's figure shows one run per strategy: open-loop −1.08, baseline 0.27, TF −0.29, TF*-1 0.13, TF*-3 0.42), and from {} random initial states for the success column.\n\n{}\n![out of distribution]({})\n",
        main.display(),
        rest.len(),
        table.to_markdown(),
        link(&o.out, &png)
    );
    Ok(Section {
        title: format!("Out of distribution: x_cov = {X_COV}"),
        body,
        figures: vec![png],
        seconds: t.elapsed().as_secs_f64(),
    })
}
