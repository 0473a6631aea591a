//! Experiment 4: 100 random environments and initial states under disturbance, every
//! strategy — success, robustness and per-step compute time (one thread, so each step has a
//! core to itself). The trials are `tfstl simulate`'s for the same seed.

use super::{ReportError, ReportOptions, Section, Sizes, evaluate, link, num};
use crate::closed_loop::{ALL_STRATEGIES, StrategyKind};
use crate::figure;
use crate::simulate::plot::{legend, panels, rho_groups, time_groups};
use crate::simulate::stats::{self, ms};
use crate::simulate::{TrialSpec, sample_trials};
use crate::table::Table;
use crate::task::Task;
use std::path::Path;
use std::time::Instant;

/// The paper's success rate (%) over its 100 random trials.
pub fn paper_success(s: StrategyKind) -> Option<f64> {
    match s.name().as_str() {
        "open-loop" => Some(48.0),
        "tf" => Some(91.0),
        "tfstar1" => Some(100.0),
        "tfstar3" => Some(100.0),
        "baseline" => Some(93.0),
        _ => None,
    }
}

/// A step slower than this is counted (the paper: "a few TF* steps > 300 ms").
pub const SLOW_MS: f64 = 300.0;

/// Runs the experiment with the blob at `main`.
pub fn section(
    task: &Task,
    main: &Path,
    sizes: &Sizes,
    o: &ReportOptions,
) -> Result<Section, ReportError> {
    let t = Instant::now();
    let trials = sample_trials(
        task,
        &TrialSpec {
            trials: sizes.trials,
            seed: o.seed,
            env: None,
            disturbance: true,
        },
        task.horizon(),
    );
    let res = evaluate(main, task, &trials, &ALL_STRATEGIES, 1)?;
    let summary = stats::summarise(&ALL_STRATEGIES, &res);
    let mut table = Table::new([
        "strategy",
        "paper success",
        "ours success",
        "mean ρ",
        "median ρ",
        "wall median ms",
        "wall p99 ms",
        "wall max ms",
        "CPU p99 ms",
        "steps > 300 ms",
        "adapted steps",
    ]);
    for (s, sum) in ALL_STRATEGIES.iter().zip(&summary) {
        let slow = stats::step_ns(&res, *s)
            .iter()
            .filter(|&&n| n as f64 * 1e-6 > SLOW_MS)
            .count();
        table.push([
            s.label(),
            paper_success(*s).map_or("–".into(), |p| format!("{p:.0} %")),
            format!(
                "{}/{} ({:.0} %)",
                sum.successes,
                sum.trials,
                100.0 * sum.success_rate
            ),
            num(sum.mean_rho),
            num(sum.median_rho),
            ms(sum.timing.wall.median_ms),
            ms(sum.timing.wall.p99_ms),
            ms(sum.timing.wall.max_ms),
            ms(sum.timing.cpu.p99_ms),
            slow.to_string(),
            format!("{}/{}", sum.adapted_steps, sum.steps),
        ]);
    }
    let png = o.out.join("trials.png");
    let bars: Vec<(String, f64, Option<f64>)> = ALL_STRATEGIES
        .iter()
        .zip(&summary)
        .map(|(s, sum)| (s.name(), 100.0 * sum.success_rate, paper_success(*s)))
        .collect();
    let rho = rho_groups(&res, &ALL_STRATEGIES);
    let times = time_groups(&res, &ALL_STRATEGIES, true);
    figure::png(&png, (1800, 600), |root| {
        let body = figure::titled(
            root,
            &format!(
                "{} random trials: success (ours filled, paper grey), robustness, compute time per step (one thread)",
                res.len()
            ),
        )?;
        let (top, rest) = body.split_vertically(30);
        figure::legend(&top, &legend(&ALL_STRATEGIES))?;
        let cells = rest.split_evenly((1, 3));
        figure::bars(&cells[0], "success %", &bars)?;
        figure::boxplot(&cells[1], "ρ", &rho, &[])?;
        figure::ecdf(&cells[2], "CPU ms per step (thread time)", &times)
    })?;
    let traj = o.out.join("trials_trajectories.png");
    let ps = panels(&res, &ALL_STRATEGIES, 8);
    let cols = ps.len().clamp(1, 4);
    let rows = ps.len().div_ceil(cols).max(1);
    figure::png(&traj, (cols as u32 * 320, rows as u32 * 340 + 70), |root| {
        let body = figure::titled(root, &format!("the first {} trials", ps.len()))?;
        let (top, maps) = body.split_vertically(30);
        figure::legend(&top, &legend(&ALL_STRATEGIES))?;
        figure::map_grid(&maps, task, &ps, cols)
    })?;
    let body = format!(
        "`{}` on {} random environments (`x_cov ~ U[1, 10]`) and initial states with the plant disturbance; all strategies of a trial share the environment, the initial state and the disturbance sequence (`tfstl simulate --weights {} --seed {}` gives the same trajectories). Step times are measured around each strategy's step call on one host thread, as wall-clock time and as the thread's CPU time (the figure shows the latter: on a shared machine the wall clock also counts time spent waiting for a core); the paper measured its PyTorch code on a desktop GPU, where about 10 % of the baseline's steps took ≈ 1000 ms and a few TF* steps more than 300 ms.\n\n{}\n![100 trials]({})\n\n![trajectories]({})\n",
        main.display(),
        res.len(),
        main.display(),
        o.seed,
        table.to_markdown(),
        link(&o.out, &png),
        link(&o.out, &traj)
    );
    Ok(Section {
        title: format!("{} random trials", res.len()),
        body,
        figures: vec![png, traj],
        seconds: t.elapsed().as_secs_f64(),
    })
}
