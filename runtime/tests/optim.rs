//! `tfstl::optim` against f64 transcriptions of `torch.optim.Adam`, `AdamW` and `SGD`
//! (`torch/optim/adam.py` `_single_tensor_adam`, `sgd.py` `_single_tensor_sgd`).

use tfstl::optim::{Adam, OptimError, Optimizer, Sgd};

/// Relative tolerance of the f32 trajectory against the f64 reference (after `STEPS` steps).
const TOL_REL: f64 = 2e-5;
const STEPS: u32 = 25;

fn close(got: f32, want: f64) -> bool {
    (got as f64 - want).abs() <= TOL_REL * (1.0 + want.abs())
}

/// A deterministic gradient of the quadratic 0.5·Σ c_i (p_i − 1)² plus a step-dependent wiggle,
/// so the moments see sign changes.
fn grad(t: u32, p: &[f64]) -> Vec<f64> {
    p.iter()
        .enumerate()
        .map(|(i, &x)| (1.0 + i as f64) * (x - 1.0) + 0.3 * ((t as f64) * 1.7 + i as f64).sin())
        .collect()
}

fn init() -> Vec<f64> {
    vec![0.5, -1.25, 3.0, 0.0, 2e-3, -7.5, 1.0]
}

struct TorchAdam {
    lr: f64,
    b1: f64,
    b2: f64,
    eps: f64,
    wd: f64,
    decoupled: bool,
}

impl TorchAdam {
    fn from(a: &Adam) -> Self {
        TorchAdam {
            lr: a.lr as f64,
            b1: a.beta1 as f64,
            b2: a.beta2 as f64,
            eps: a.eps as f64,
            wd: a.weight_decay as f64,
            decoupled: a.decoupled_weight_decay,
        }
    }

    fn step(&self, t: u32, p: &mut [f64], g: &[f64], m: &mut [f64], v: &mut [f64]) {
        for i in 0..p.len() {
            let mut g = g[i];
            if self.decoupled {
                p[i] *= 1.0 - self.lr * self.wd;
            } else {
                g += self.wd * p[i];
            }
            m[i] += (g - m[i]) * (1.0 - self.b1); // exp_avg.lerp_(grad, 1 - beta1)
            v[i] = v[i] * self.b2 + (1.0 - self.b2) * g * g;
            let bc1 = 1.0 - self.b1.powi(t as i32);
            let bc2 = 1.0 - self.b2.powi(t as i32);
            let step_size = self.lr / bc1;
            let denom = v[i].sqrt() / bc2.sqrt() + self.eps;
            p[i] -= step_size * m[i] / denom;
        }
    }
}

fn run_adam(a: Adam) {
    let r = TorchAdam::from(&a);
    let mut p64 = init();
    let n = p64.len();
    let (mut m64, mut v64) = (vec![0.0; n], vec![0.0; n]);
    let mut p: Vec<f32> = p64.iter().map(|&x| x as f32).collect();
    let (mut m, mut v) = (vec![0.0f32; n], vec![0.0f32; n]);
    for t in 1..=STEPS {
        // Both sides see the same gradient: the reference's, rounded to f32.
        let g64: Vec<f64> = grad(t, &p64).iter().map(|&x| x as f32 as f64).collect();
        let g: Vec<f32> = g64.iter().map(|&x| x as f32).collect();
        r.step(t, &mut p64, &g64, &mut m64, &mut v64);
        a.step(t, &mut p, &g, &mut m, &mut v);
        for i in 0..n {
            assert!(
                close(p[i], p64[i]),
                "{a:?} t {t} p[{i}] {} vs {}",
                p[i],
                p64[i]
            );
            assert!(
                close(m[i], m64[i]),
                "{a:?} t {t} m[{i}] {} vs {}",
                m[i],
                m64[i]
            );
            assert!(
                close(v[i], v64[i]),
                "{a:?} t {t} v[{i}] {} vs {}",
                v[i],
                v64[i]
            );
        }
    }
    // The run must actually move the parameters (a no-op would match nothing above anyway,
    // but make the intent explicit).
    assert!(
        p.iter()
            .zip(init())
            .any(|(&a, b)| (a as f64 - b).abs() > 1e-3 * a.abs().max(1e-3) as f64)
    );
}

#[test]
fn adam_defaults_match_torch() {
    let a = Adam::default();
    assert_eq!(
        (a.lr, a.beta1, a.beta2, a.eps, a.weight_decay),
        (1e-3, 0.9, 0.999, 1e-8, 0.0)
    );
    assert!(!a.decoupled_weight_decay);
    run_adam(a);
}

#[test]
fn adam_large_lr_and_l2_weight_decay_match_torch() {
    run_adam(Adam {
        lr: 0.1,
        weight_decay: 0.05,
        ..Adam::default()
    });
}

#[test]
fn adamw_decoupled_weight_decay_matches_torch() {
    run_adam(Adam {
        lr: 0.05,
        weight_decay: 0.05,
        decoupled_weight_decay: true,
        ..Adam::default()
    });
}

#[test]
fn adam_other_betas_match_torch() {
    run_adam(Adam {
        lr: 0.01,
        beta1: 0.5,
        beta2: 0.9,
        eps: 1e-6,
        ..Adam::default()
    });
}

#[test]
fn adam_first_step_is_lr_times_sign() {
    // With zero moments the first bias-corrected step is lr·g/(|g| + ε) ≈ lr·sign(g).
    let a = Adam {
        lr: 0.01,
        ..Adam::default()
    };
    let mut p = [1.0f32, 1.0, 1.0];
    let (mut m, mut v) = ([0.0f32; 3], [0.0f32; 3]);
    a.step(1, &mut p, &[3.0, -0.25, 0.0], &mut m, &mut v);
    assert!(
        (p[0] - 0.99).abs() < 1e-6 && (p[1] - 1.01).abs() < 1e-6 && p[2] == 1.0,
        "{p:?}"
    );
}

fn torch_sgd(s: &Sgd, p: &mut [f64], g: &[f64], buf: &mut [f64]) {
    let (lr, mu, wd) = (s.lr as f64, s.momentum as f64, s.weight_decay as f64);
    for i in 0..p.len() {
        let mut d = g[i] + wd * p[i];
        if mu != 0.0 {
            buf[i] = mu * buf[i] + d;
            d = if s.nesterov { d + mu * buf[i] } else { buf[i] };
        }
        p[i] -= lr * d;
    }
}

fn run_sgd(s: Sgd) {
    let mut p64 = init();
    let n = p64.len();
    let mut b64 = vec![0.0; n];
    let mut p: Vec<f32> = p64.iter().map(|&x| x as f32).collect();
    let mut b = if s.momentum == 0.0 {
        Vec::new()
    } else {
        vec![0.0f32; n]
    };
    for t in 1..=STEPS {
        let g64: Vec<f64> = grad(t, &p64).iter().map(|&x| x as f32 as f64).collect();
        let g: Vec<f32> = g64.iter().map(|&x| x as f32).collect();
        torch_sgd(&s, &mut p64, &g64, &mut b64);
        s.step(&mut p, &g, &mut b);
        for i in 0..n {
            assert!(
                close(p[i], p64[i]),
                "{s:?} t {t} p[{i}] {} vs {}",
                p[i],
                p64[i]
            );
        }
    }
}

#[test]
fn sgd_variants_match_torch() {
    run_sgd(Sgd {
        lr: 0.05,
        ..Sgd::default()
    });
    run_sgd(Sgd {
        lr: 0.05,
        weight_decay: 0.1,
        ..Sgd::default()
    });
    run_sgd(Sgd {
        lr: 0.03,
        momentum: 0.9,
        ..Sgd::default()
    });
    run_sgd(Sgd {
        lr: 0.03,
        momentum: 0.8,
        weight_decay: 0.01,
        nesterov: true,
    });
}

#[test]
fn optimizer_enum_dispatches() {
    let a = Adam {
        lr: 0.02,
        ..Adam::default()
    };
    let (mut p1, mut p2) = ([0.3f32, -0.7], [0.3f32, -0.7]);
    let (mut m1, mut v1, mut m2, mut v2) = ([0.0f32; 2], [0.0f32; 2], [0.0f32; 2], [0.0f32; 2]);
    for t in 1..4 {
        a.step(t, &mut p1, &[0.5, -2.0], &mut m1, &mut v1);
        Optimizer::Adam(a).step(t, &mut p2, &[0.5, -2.0], &mut m2, &mut v2);
    }
    assert_eq!(p1, p2);
    let s = Sgd {
        lr: 0.1,
        momentum: 0.5,
        ..Sgd::default()
    };
    let (mut q1, mut q2) = ([1.0f32], [1.0f32]);
    let (mut b1, mut b2, mut unused) = ([0.0f32], [0.0f32], [0.0f32]);
    for t in 1..4 {
        s.step(&mut q1, &[1.0], &mut b1);
        Optimizer::Sgd(s).step(t, &mut q2, &[1.0], &mut b2, &mut unused);
    }
    assert_eq!(q1, q2);
    assert_eq!(unused, [0.0]);
}

#[test]
fn check_rejects_bad_hyper_parameters() {
    assert_eq!(Adam::default().check(), Ok(()));
    assert_eq!(Sgd::default().check(), Ok(()));
    let bad = [
        (
            Adam {
                lr: f32::NAN,
                ..Adam::default()
            },
            OptimError::NotFinite { field: "lr" },
        ),
        (
            Adam {
                lr: -1.0,
                ..Adam::default()
            },
            OptimError::OutOfRange { field: "lr" },
        ),
        (
            Adam {
                beta1: 1.0,
                ..Adam::default()
            },
            OptimError::OutOfRange { field: "beta1" },
        ),
        (
            Adam {
                beta2: -0.1,
                ..Adam::default()
            },
            OptimError::OutOfRange { field: "beta2" },
        ),
        (
            Adam {
                eps: 0.0,
                ..Adam::default()
            },
            OptimError::OutOfRange { field: "eps" },
        ),
        (
            Adam {
                weight_decay: f32::INFINITY,
                ..Adam::default()
            },
            OptimError::NotFinite {
                field: "weight_decay",
            },
        ),
    ];
    for (a, e) in bad {
        assert_eq!(a.check(), Err(e), "{a:?}");
        assert_eq!(Optimizer::Adam(a).check(), Err(e));
    }
    assert_eq!(
        Sgd {
            nesterov: true,
            ..Sgd::default()
        }
        .check(),
        Err(OptimError::OutOfRange { field: "nesterov" })
    );
    assert_eq!(
        Sgd {
            momentum: -0.5,
            ..Sgd::default()
        }
        .check(),
        Err(OptimError::OutOfRange { field: "momentum" })
    );
}

#[test]
fn step_zero_is_treated_as_one() {
    // t = 0 would divide by zero in the bias correction; it behaves as t = 1.
    let a = Adam::default();
    let (mut p0, mut p1) = ([1.0f32, -2.0], [1.0f32, -2.0]);
    let (mut m0, mut v0, mut m1, mut v1) = ([0.0f32; 2], [0.0f32; 2], [0.0f32; 2], [0.0f32; 2]);
    a.step(0, &mut p0, &[1.0, 0.5], &mut m0, &mut v0);
    a.step(1, &mut p1, &[1.0, 0.5], &mut m1, &mut v1);
    assert_eq!(p0, p1);
    assert_ne!(p0, [1.0, -2.0]);
}
