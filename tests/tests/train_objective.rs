//! The training objective end to end — encoder → init nets → rollout → smooth STL loss plus
//! the imitation loss with teacher forcing — against central finite differences of every
//! parameter of the model.

use tfstl::dynamics::Dynamics;
use tfstl::encoder::MlpEncoderTape;
use tfstl::nn::ParamSet;
use tfstl_tests::tiny::{self, CAP, NE, NS, Params};
use tfstl_tools::train::objective::{Core, CoreGrads, Scratch};

const T: usize = 55;
const N: usize = 56;
const STEPS: usize = 16;
const BETA: f32 = 3.0;
const GAMMA: f32 = 0.7;
const GAMMA_IMIT: f32 = 0.5;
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
            &signals, &code, &c.x0, &c.w, BETA, 1.0, &mut s, &mut g, &mut dcode,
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
    stl.loss as f64 + GAMMA as f64 * imit as f64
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
