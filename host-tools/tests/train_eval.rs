//! The closed-loop evaluator against the training rollouts: a TF episode through
//! `Model::controller` / `Controller::step` with the plant simulated step by step gives the same
//! trajectory robustness as the training code's rollout under the same disturbance; TF*
//! adapts; strategies meet the same episodes; PyTorch-default weights are in their bounds.

use tfstl::controller::Strategy;
use tfstl::nn::ParamSet;
use tfstl::rng::Rng;
use tfstl_tools::demos;
use tfstl_tools::init;
use tfstl_tools::registry::{Encoder, Mlp};
use tfstl_tools::task::{NU, Task};
use tfstl_tools::train::batch::{EnvData, robustness_of};
use tfstl_tools::train::config::AdaptSection;
use tfstl_tools::train::eval::{episode_setup, evaluate, run_episode};
use tfstl_tools::train::setup;
use tfstl_tools::train::trainer::{Params, zeros};

type E = Mlp<1, 4>;
const NH: usize = 8;
const NE: usize = 4;
const SEED: u64 = 99;

fn setup() -> (
    Task,
    Box<Params<E, NH, NE>>,
    tfstl::model::ModelConfig<32, 8, 8>,
) {
    let task = Task::coverage();
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../weights/demos/coverage");
    let set = demos::load(&dir, &task).unwrap();
    let config = setup::model_config(&task, &set.stats, &AdaptSection::default()).unwrap();
    let mut p = zeros::<E, NH, NE>();
    init::pytorch_default(&mut *p, &mut Rng::new(4));
    (task, p, config)
}

#[test]
fn tf_episode_equals_the_training_rollout() {
    let (task, p, config) = setup();
    let model = E::model(&p, config.clone());
    for i in 0..6 {
        let ep =
            run_episode::<E, NH, NE>(&task, &p.encoder, &model, Strategy::Tf, SEED, i).unwrap();
        let (env, x0, mut plant) = episode_setup(&task, SEED, i);
        let std = task.dynamics().disturbance_std;
        let w: Vec<[f32; NU]> = (0..task.horizon())
            .map(|_| [std[0] * plant.gaussian(), std[1] * plant.gaussian()])
            .collect();
        let data = EnvData {
            input: E::input(&task, &env).unwrap(),
            signals: task.signals(&env).unwrap(),
        };
        let rho = robustness_of::<E, NH, NE>(&p, &config, &[(&data, vec![(x0, w)])]).unwrap();
        assert_eq!(ep.states.len(), task.horizon() + 1);
        assert_eq!(ep.states[0], x0);
        assert_eq!(ep.rho.to_bits(), rho[0][0].to_bits(), "episode {i}");
        assert_eq!(ep.rho, task.robustness(&env, &ep.states).unwrap());
    }
}

#[test]
fn strategies_meet_the_same_episodes_and_tf_star_adapts() {
    let (task, p, config) = setup();
    let (tf, a) = evaluate::<E, NH, NE>(&task, &p, &config, Strategy::Tf, 4, SEED).unwrap();
    let (star, b) =
        evaluate::<E, NH, NE>(&task, &p, &config, Strategy::TfStar(2), 4, SEED).unwrap();
    for (x, y) in a.iter().zip(&b) {
        assert_eq!((&x.env, x.states[0]), (&y.env, y.states[0]));
    }
    assert_eq!(tf.mean_adapt_steps, 0.0);
    // Untrained weights violate the spec everywhere, so TF* adapts (up to 2 steps per step).
    assert!(star.mean_adapt_steps > 0.0 && star.mean_adapt_steps <= 2.0 * 55.0);
    assert_eq!(tf.rhos.len(), 4);
    assert_eq!(tf.successes, tf.rhos.iter().filter(|&&r| r > 0.0).count());
    // Same seed, same numbers.
    let (again, _) = evaluate::<E, NH, NE>(&task, &p, &config, Strategy::Tf, 4, SEED).unwrap();
    assert_eq!(again, tf);
}

#[test]
fn pytorch_default_init_respects_its_bounds() {
    let (_, p, _) = setup();
    let names = init::names::<<E as Encoder<NE>>::Params>();
    assert_eq!(names.len(), Params::<E, NH, NE>::TENSORS);
    for (i, name) in names.iter().enumerate() {
        let bound = if name.starts_with("lstm.") || name.starts_with("head.") {
            1.0 / (NH as f32).sqrt()
        } else if name.starts_with("init.") && name.contains(".l0.") {
            1.0 / ((NE + 4) as f32).sqrt()
        } else if name.starts_with("init.") {
            1.0 / (NH as f32).sqrt()
        } else if name.starts_with("enc.l0.") {
            1.0
        } else {
            1.0 / (NE as f32).sqrt()
        };
        let t = p.tensor(i);
        assert!(
            t.iter().all(|v| v.abs() <= bound),
            "{name} outside ±{bound}"
        );
        if t.len() >= 16 {
            assert!(
                t.iter().any(|v| v.abs() > 0.8 * bound),
                "{name} never near ±{bound}"
            );
        }
    }
}
