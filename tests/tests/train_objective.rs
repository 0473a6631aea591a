//! The training objective end to end — encoder → init nets → rollout → smooth STL loss, the
//! open-loop loss (the undisturbed plan executed blind) and the imitation loss with teacher
//! forcing — against central finite differences of every parameter of the model.

use tfstl::dynamics::Dynamics;
use tfstl::encoder::MlpEncoderTape;
use tfstl::nn::ParamSet;
use tfstl_tests::tiny::{self, CAP, NE, NS, Params};
use tfstl_tools::train::objective::{Core, CoreGrads, Execution, Scratch};

const T: usize = 55;
const N: usize = 56;
const STEPS: usize = 16;
const BETA: f32 = 3.0;
const GAMMA: f32 = 0.7;
const GAMMA_IMIT: f32 = 0.5;
const OPEN_LOOP: f32 = 0.6;
/// `|analytic − fd| ≤ ATOL + RTOL · |fd|` for f32 evaluations differenced at `H`.
const H: f32 = 1e-3;
const ATOL: f64 = 2e-3;
const RTOL: f64 = 3e-2;

struct Case {
    env: [f32; 1],
    x0: [f32; 4],
    w: Vec<[f32; 2]>,
    demo_x: Vec<[f32; 4]>,
    demo_u: Vec<[f32; 2]>,
    forced: Vec<bool>,
}

fn case() -> Case {
    let b = tfstl::dynamics::Bicycle::PAPER;
    let mut rng = tfstl::rng::Rng::new(3);
    let w = (0..STEPS)
        .map(|_| [0.05 * rng.gaussian(), 0.02 * rng.gaussian()])
        .collect();
    let mut x = [4.0, -3.0, 1.4, 0.8];
    let (mut demo_x, mut demo_u) = (vec![x], vec![]);
    for k in 0..STEPS {
        let u = [1.0 - 0.15 * k as f32, 0.2 * (0.4 * k as f32).sin()];
        x = b.step(&x, &b.actuate(&u, &[0.0, 0.0]));
        demo_x.push(x);
        demo_u.push(u);
    }
    Case {
        env: [5.5],
        x0: [4.6, -2.4, 1.2, 1.1],
        w,
        demo_x,
        demo_u,
        forced: (0..STEPS).map(|k| k % 3 == 2).collect(),
    }
}

/// γ-weighted total loss; with `grads`, the analytic gradient of every model tensor.
fn loss(p: &Params, c: &Case, grads: Option<&mut Params>) -> f64 {
    let cfg = tiny::config();
    let model = p.model(cfg.clone());
    let core = Core::<4, NE, CAP> {
        init: model.init,
        policy: &model.policy,
        dynamics: &cfg.dynamics,
        formula: &cfg.formula,
        controls: cfg.controls,
    };
    let mut signals = tfstl::stl::SignalSet::<NS>::new();
    model.signals(&c.env, &mut signals).unwrap();
    let mut tape = MlpEncoderTape::zeros();
    model.encoder.forward(&c.env, &mut tape);
    let code = tape.code;
    let mut s = Scratch::<4, T, N, NS, CAP>::boxed();
    let mut g = CoreGrads::<4, NE>::boxed();
    let mut dcode = [0.0; NE];
    let stl = core
        .stl(
            &signals,
            &code,
            &c.x0,
            &c.w,
            Execution::ClosedLoop,
            BETA,
            1.0,
            &mut s,
            &mut g,
            &mut dcode,
        )
        .unwrap();
    let blind = core
        .stl(
            &signals,
            &code,
            &c.x0,
            &c.w,
            Execution::Blind,
            BETA,
            OPEN_LOOP,
            &mut s,
            &mut g,
            &mut dcode,
        )
        .unwrap();
    let imit = core
        .imitation(
            &code, &c.demo_x, &c.demo_u, &c.forced, GAMMA_IMIT, GAMMA, &mut s, &mut g, &mut dcode,
        )
        .unwrap();
    if let Some(out) = grads {
        out.zero();
        model
            .encoder
            .vjp(&c.env, &tape, &dcode, None, Some(&mut out.encoder));
        out.init.clone_from(&g.init);
        out.lstm.clone_from(&g.lstm);
        out.head.clone_from(&g.head);
    }
    stl.loss as f64 + OPEN_LOOP as f64 * blind.loss as f64 + GAMMA as f64 * imit as f64
}

#[test]
fn every_parameter_gradient_matches_finite_differences() {
    let p = tiny::params();
    let c = case();
    let mut g = tiny::params();
    let l0 = loss(&p, &c, Some(&mut g));
    assert!(l0.is_finite() && l0 > 0.0);
    let mut q = p.clone();
    let mut checked = 0;
    for i in 0..Params::TENSORS {
        for k in 0..p.tensor(i).len() {
            let v = p.tensor(i)[k];
            q.tensor_mut(i)[k] = v + H;
            let fp = loss(&q, &c, None);
            q.tensor_mut(i)[k] = v - H;
            let fm = loss(&q, &c, None);
            q.tensor_mut(i)[k] = v;
            let fd = (fp - fm) / (2.0 * H as f64);
            let a = g.tensor(i)[k] as f64;
            assert!(
                (a - fd).abs() <= ATOL + RTOL * fd.abs(),
                "tensor {i}[{k}]: analytic {a}, fd {fd}"
            );
            checked += 1;
        }
    }
    assert_eq!(checked, p.num_params());
}

/// The batch loss of `tfstl train` — two environments with two STL samples and one open-loop sample each and one
/// demonstration with scheduled sampling, through the paper's CNN on 4 × 64 × 64 rendered
/// images, the chunked parallel reduction and the weights `1/B` and `γ/D` — against central
/// differences of every trainable scalar (the BatchNorm running statistics must get none).
mod batch {
    use super::{ATOL, BETA, Execution, GAMMA, GAMMA_IMIT, H, OPEN_LOOP, RTOL};
    use tfstl::nn::ParamSet;
    use tfstl::rng::Rng;
    use tfstl_tools::demos;
    use tfstl_tools::init;
    use tfstl_tools::registry::{CnnEnc, Encoder};
    use tfstl_tools::task::{Env, Task};
    use tfstl_tools::train::batch::{self, Buffers, EnvData, EnvJobs, Job, Weights};
    use tfstl_tools::train::config::AdaptSection;
    use tfstl_tools::train::setup;
    use tfstl_tools::train::trainer::{Params, disturbance, zeros};

    type E = CnnEnc<64, 17, 4, 2>;
    const NH: usize = 4;
    const NE: usize = 4;
    /// Central differences whose one-sided halves disagree by more than this straddle a kink
    /// (max-pool choice, ReLU, clamp) and are not compared; at most [`MAX_KINKS`] of them.
    const KINK: f64 = 0.05;
    const MAX_KINKS: f64 = 0.01;

    struct Case {
        task: Task,
        demos: demos::DemoSet,
        envs: Vec<EnvData<<E as Encoder<NE>>::Input>>,
        jobs: Vec<Vec<Job>>,
    }

    fn case() -> Case {
        let task = Task::coverage();
        let dir =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../weights/demos/coverage");
        let mut demos = demos::load(&dir, &task).unwrap();
        demos.demos.truncate(1);
        let mut rng = Rng::new(11);
        let std = task.dynamics().disturbance_std;
        let data = |env: &Env| EnvData {
            input: <E as Encoder<NE>>::input(&task, env).unwrap(),
            signals: task.signals(env).unwrap(),
        };
        let mut envs = Vec::new();
        let mut jobs = Vec::new();
        for x_cov in [3.0, 7.5] {
            envs.push(data(&Env::new(vec![x_cov])));
            jobs.push(
                [
                    Execution::ClosedLoop,
                    Execution::ClosedLoop,
                    Execution::Blind,
                ]
                .into_iter()
                .map(|exec| Job::Stl {
                    x0: task.sample_x0(&mut rng),
                    w: disturbance(&mut rng, std),
                    exec,
                })
                .collect(),
            );
        }
        envs.push(data(&demos.demos[0].env));
        jobs.push(vec![Job::Imitation {
            demo: 0,
            forced: (0..55).map(|k| k % 4 == 1).collect(),
        }]);
        Case {
            task,
            demos,
            envs,
            jobs,
        }
    }

    fn loss(p: &Params<E, NH, NE>, c: &Case, grad: &mut Params<E, NH, NE>) -> f64 {
        let config =
            setup::model_config(&c.task, &c.demos.stats, &AdaptSection::default()).unwrap();
        let envs: Vec<EnvJobs<'_, _>> = c
            .envs
            .iter()
            .zip(&c.jobs)
            .map(|(env, jobs)| EnvJobs {
                env,
                jobs: jobs.clone(),
            })
            .collect();
        let w = Weights {
            stl: 0.25,
            open_loop: 0.5 * OPEN_LOOP,
            imitation: GAMMA,
            beta: BETA,
            gamma_imit: GAMMA_IMIT,
        };
        let mut bufs = Buffers::<E, NH, NE>::default();
        let (stats, _) =
            batch::gradient::<E, NH, NE>(p, &config, &envs, &c.demos.demos, &w, &mut bufs, grad)
                .unwrap();
        assert_eq!(
            (stats.n_stl, stats.n_open_loop, stats.n_imitation),
            (4, 2, 1)
        );
        stats.loss
    }

    #[test]
    fn batch_gradient_through_the_cnn_matches_finite_differences() {
        let c = case();
        let mut p = zeros::<E, NH, NE>();
        init::pytorch_default(&mut *p, &mut Rng::new(5));
        let mut g = zeros::<E, NH, NE>();
        let l0 = loss(&p, &c, &mut g);
        assert!(l0.is_finite() && l0 > 0.0);
        let mut scratch = zeros::<E, NH, NE>();
        let (mut checked, mut kinks) = (0usize, 0usize);
        for i in 0..Params::<E, NH, NE>::TENSORS {
            if !p.trainable(i) {
                assert!(
                    g.tensor(i).iter().all(|&v| v == 0.0),
                    "buffer {i} got a gradient"
                );
                continue;
            }
            for k in 0..p.tensor(i).len() {
                let v = p.tensor(i)[k];
                p.tensor_mut(i)[k] = v + H;
                let fp = loss(&p, &c, &mut scratch);
                p.tensor_mut(i)[k] = v - H;
                let fm = loss(&p, &c, &mut scratch);
                p.tensor_mut(i)[k] = v;
                let h = H as f64;
                let (fwd, bwd) = ((fp - l0) / h, (l0 - fm) / h);
                let fd = (fp - fm) / (2.0 * h);
                checked += 1;
                if (fwd - bwd).abs() > KINK * (1.0 + fd.abs()) {
                    kinks += 1;
                    continue;
                }
                let a = g.tensor(i)[k] as f64;
                assert!(
                    (a - fd).abs() <= ATOL + RTOL * fd.abs(),
                    "tensor {i}[{k}]: analytic {a}, fd {fd}"
                );
            }
        }
        assert!(
            (kinks as f64) <= MAX_KINKS * checked as f64,
            "{kinks} of {checked} differences straddle a kink"
        );
    }
}
