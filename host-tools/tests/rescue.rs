//! The adaptation study: its closed loop against `tfstl simulate` bit for bit, the line-search
//! variant rescuing a feasible episode the paper's TF*-3 loses, and the variant never lowering
//! the estimate it adapts on.

use std::path::Path;
use tfstl_tools::rescue;
use tfstl_tools::rescue::episode::{Adaptation, run};
use tfstl_tools::rescue::variant::{LineSearch, SCALES};
use tfstl_tools::simulate::{
    RunOptions, StrategyKind, Trial, TrialSpec, run_trials, sample_trials,
};
use tfstl_tools::task::Task;

use tfstl::controller::Strategy;
use tfstl::optim::Optimizer;
use tfstl_tools::tfw::TfwFile;

/// A trial of `tfstl simulate --weights weights/coverage-h32.tfw --seed 1` that TF*-3 fails
/// (ρ ≈ −0.015): one step of lr 1e-3 at t = 0 lifts the 4-sample estimate to +0.025, adaptation
/// stops, and when the estimate turns negative again (t = 23) the violation lies in the
/// observed past, where no gradient reaches.
const RESCUED: usize = 86;

fn blob() -> TfwFile {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../weights/coverage-h32.tfw");
    TfwFile::read(&p).unwrap()
}

fn trials(file: &TfwFile, n: usize) -> Vec<Trial> {
    let spec = TrialSpec {
        trials: n,
        seed: 1,
        env: None,
        disturbance: true,
    };
    sample_trials(&Task::coverage(), &spec, file.config.horizon as usize)
}

fn line_search(file: &TfwFile, n: u8) -> LineSearch {
    let Optimizer::Adam(adam) = file.config.adapt.optimizer else {
        panic!("the shipped blob adapts with Adam");
    };
    LineSearch::new(file.config.adapt.samples, file.config.adapt.mode, adam, n)
}

#[test]
fn the_study_loop_is_the_runtime_controller_bit_for_bit() {
    let file = blob();
    let all = trials(&file, RESCUED + 1);
    let picked: Vec<Trial> = [0, 1, 2, 3, RESCUED]
        .iter()
        .map(|&i| all[i].clone())
        .collect();
    let task = Task::coverage();
    let sim = run_trials(
        &file,
        &task,
        &picked,
        &RunOptions {
            strategies: vec![
                StrategyKind::Runtime(Strategy::Tf),
                StrategyKind::Runtime(Strategy::TfStar(3)),
            ],
            threads: 1,
            progress: false,
        },
    )
    .unwrap();
    let ours = run(
        &file,
        &task,
        &picked,
        &[Adaptation::None, Adaptation::paper(&file.config.adapt, 3)],
        false,
    )
    .unwrap();
    for (s, o) in sim.iter().zip(&ours) {
        for j in 0..2 {
            assert_eq!(s.runs[j].hash, o[j].hash, "trial {}", s.trial.index);
            assert_eq!(s.runs[j].rho.to_bits(), o[j].rho.to_bits());
            assert_eq!(s.runs[j].adapted_steps, o[j].adapted_steps);
        }
    }
}

#[test]
fn the_line_search_rescues_a_feasible_episode_tf_star_3_loses() {
    let file = blob();
    let task = Task::coverage();
    let t = trials(&file, RESCUED + 1).swap_remove(RESCUED);
    let ls = line_search(&file, 3);
    let r = run(
        &file,
        &task,
        std::slice::from_ref(&t),
        &[
            Adaptation::paper(&file.config.adapt, 3),
            Adaptation::LineSearch(ls),
        ],
        true,
    )
    .unwrap();
    let (paper, ours) = (&r[0][0], &r[0][1]);
    assert!(paper.rho <= 0.0, "TF*-3 now succeeds: {}", paper.rho);
    // Feasible: the offline solver finds controls with ρ > 0 under the trial's disturbance.
    let v = rescue::classify::feasibility(
        &file.config,
        &task,
        &t,
        std::slice::from_ref(&paper.controls),
        &rescue::solve::SolveOptions::default(),
    )
    .unwrap();
    assert!(v.feasible(), "solver: {}", v.rho);
    assert!(ours.rho > 0.0, "line search: {}", ours.rho);
    // The documented worst case of one control step.
    let m = u32::from(ls.samples);
    let n = u32::from(ls.max_steps);
    assert!(ours.worst.0 <= m * (1 + n * (1 + SCALES as u32)));
    assert!(ours.worst.1 <= m * n);
}

#[test]
fn the_line_search_never_lowers_the_estimate_and_stops_when_it_cannot_rise() {
    let file = blob();
    let task = Task::coverage();
    let picked: Vec<Trial> = trials(&file, 240)
        .into_iter()
        .filter(|t| [RESCUED, 181, 232].contains(&t.index))
        .collect();
    let ls = line_search(&file, 3);
    let r = run(&file, &task, &picked, &[Adaptation::LineSearch(ls)], true).unwrap();
    let (mut adapting, mut stuck) = (0, 0);
    for e in r.iter().map(|v| &v[0]) {
        for s in &e.trace {
            assert!(s.rho_after >= s.rho_before, "{s:?}");
            if s.steps > 0 {
                assert!(s.rho_after > s.rho_before, "{s:?}");
                adapting += 1;
            }
            // Below the target with steps to spare only after a gradient none of whose
            // multiples raised ρ: one more gradient than steps kept.
            if s.rho_after < ls.target && s.steps < ls.max_steps {
                let m = u32::from(ls.samples);
                assert_eq!(s.backwards, m * (u32::from(s.steps) + 1), "{s:?}");
                stuck += 1;
            }
        }
    }
    assert!(
        adapting > 3 && stuck > 3,
        "adapting {adapting}, stuck {stuck}"
    );
}
