//! The training config: the paper's defaults from a minimal file, a TOML round trip, the
//! logistic schedule's formula, strategy names, the data streams and minibatch cutting.

use tfstl::controller::Strategy;
use tfstl::rng::Rng;
use tfstl_tools::task::Task;
use tfstl_tools::train::TrainConfig;
use tfstl_tools::train::config::{EncoderKind, parse_strategy, strategy_name};
use tfstl_tools::train::data::{TrainSet, derive, epoch_batches, permutation};
use tfstl_tools::train::schedule::Schedule;

const MINIMAL: &str = "[model]\nencoder = \"mlp\"\nnh = 32\n[demos]\ngenerate = 32\n";

#[test]
fn minimal_config_has_the_papers_defaults_and_round_trips() {
    let c = TrainConfig::from_toml(MINIMAL, "minimal").unwrap();
    assert_eq!(c.model.encoder, EncoderKind::Mlp);
    assert_eq!((c.optim.lr, c.optim.weight_decay), (1e-3, 0.05));
    let s = &c.schedule;
    assert_eq!((s.full_epochs, s.rounds, s.round_epochs), (200, 5, 20));
    assert_eq!(c.total_epochs(), 300);
    assert_eq!(c.adversarial.n_adv, 128);
    assert_eq!(c.loss.gamma_imit, 0.5);
    assert_eq!(
        c.loss.open_loop, 0.0,
        "the paper's recipe has no open-loop loss"
    );
    assert_eq!(c.loss.gamma.end, 1.4);
    assert_eq!((c.loss.beta.start, c.loss.beta.end), (0.1, 50.0));
    assert_eq!((c.loss.p_own.start, c.loss.p_own.end), (0.1, 1.0));
    assert_eq!(c.data.envs * c.data.per_env, 128);
    assert_eq!(c.data.batch, 8);
    assert_eq!(c.strategies(), vec![Strategy::Tf, Strategy::TfStar(3)]);
    let back = TrainConfig::from_toml(&c.to_toml(), "round trip").unwrap();
    assert_eq!(back, c);
    for f in ["coverage-h32.toml", "coverage-h128-cnn.toml"] {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../weights")
            .join(f);
        let c = TrainConfig::from_path(&p).unwrap();
        assert_eq!(c.total_epochs(), 300, "{f}");
    }
}

#[test]
fn open_loop_weight_is_read_and_checked() {
    let c = TrainConfig::from_toml(&format!("{MINIMAL}[loss]\nopen_loop = 1.5\n"), "ol").unwrap();
    assert_eq!(c.loss.open_loop, 1.5);
    for v in ["-1.0", "nan", "inf"] {
        let e = TrainConfig::from_toml(&format!("{MINIMAL}[loss]\nopen_loop = {v}\n"), "ol")
            .unwrap_err()
            .to_string();
        assert!(e.contains("loss.open_loop"), "{v}: {e}");
    }
}

#[test]
fn logistic_schedule_follows_its_formula() {
    let s = Schedule::new(0.1, 50.0);
    let n = 200;
    let sigma = |z: f64| 1.0 / (1.0 + (-z).exp());
    for i in [0, 5, 9, 10, 15, 30, 199] {
        let want = 0.1 + (50.0 - 0.1) * sigma((i as f64 / n as f64 - 0.048) / 0.008);
        assert!((s.value(i, n) as f64 - want).abs() < 1e-4, "epoch {i}");
    }
    // The midpoint is at 0.048 n; the start is 0.25 % of the way; the end is reached.
    let mid = Schedule::new(0.0, 2.0).value(48, 1000);
    assert!((mid - 1.0).abs() < 1e-6, "{mid}");
    assert!((Schedule::new(0.0, 1.0).value(0, 200) - 0.002_472_6).abs() < 1e-6);
    assert!((s.value(199, 200) - 50.0).abs() < 1e-4);
    let constant = Schedule::new(0.93, 0.93);
    assert_eq!(constant.value(3, 20), 0.93);
}

#[test]
fn strategy_names_round_trip() {
    for s in [
        Strategy::Tf,
        Strategy::OpenLoop,
        Strategy::TfStar(1),
        Strategy::TfStar(3),
    ] {
        assert_eq!(parse_strategy(&strategy_name(s)), Some(s));
    }
    for bad in ["", "tf*0", "tf*", "TF", "tf*256", "tf* 3"] {
        assert_eq!(parse_strategy(bad), None, "{bad}");
    }
}

#[test]
fn streams_permutations_and_minibatches() {
    // Derived seeds differ by purpose and place, and are stable.
    assert_ne!(derive(1, &[4, 0]), derive(1, &[4, 1]));
    assert_ne!(derive(1, &[4, 0]), derive(2, &[4, 0]));
    assert_ne!(derive(1, &[4, 0, 1]), derive(1, &[4, 1, 0]));
    assert_eq!(derive(1, &[4, 7]), derive(1, &[4, 7]));
    let mut rng = Rng::new(3);
    let mut p = permutation(50, &mut rng);
    p.sort_unstable();
    assert_eq!(p, (0..50).collect::<Vec<_>>());

    let task = Task::coverage();
    let mut set = TrainSet::sample(&task, 5, 3, &mut Rng::new(1));
    set.groups[2].x0s.truncate(1);
    assert_eq!(set.len(), 13);
    let batches = epoch_batches(&set, 4, 3, 2, &mut Rng::new(2));
    // Whole groups, each exactly once, at least 4 samples per batch but the last.
    let mut seen: Vec<usize> = batches.iter().flat_map(|b| b.groups.clone()).collect();
    seen.sort_unstable();
    assert_eq!(seen, (0..5).collect::<Vec<_>>());
    for b in &batches[..batches.len() - 1] {
        assert!(
            b.groups
                .iter()
                .map(|&g| set.groups[g].x0s.len())
                .sum::<usize>()
                >= 4
        );
    }
    // Demonstrations dealt two per batch, cycling through all three.
    assert!(batches.iter().all(|b| b.demos.len() == 2));
    let dealt: Vec<usize> = batches.iter().flat_map(|b| b.demos.clone()).collect();
    for d in 0..3 {
        assert!(dealt.contains(&d));
    }
    for x0s in set.groups.iter().flat_map(|g| &g.x0s) {
        assert!(task.in_initial_set(x0s));
    }
}
