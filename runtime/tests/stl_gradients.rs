//! Gradients against central finite differences of the f64 reference, smooth → exact as β
//! grows (within the documented ln(k)/β bound), and infinities.

#[path = "support/gen.rs"]
mod gen_;
#[path = "support/reference.rs"]
mod reference;

use gen_::{CAP, case, signals, signals_continuous};
use proptest::prelude::*;
use reference::{RMode, rho0};
use tfstl::stl::{Cmp, Formula, Interval, Mode, Node, Signals, Step, Workspace, workspace_floats};

/// Tolerance table.
/// Smooth gradient vs central differences (entries are convex-combination weights, |g| ≤ 1).
const FD_SMOOTH_ABS: f64 = 1e-3;
/// Exact subgradient vs central differences (entries are 0 or ±1).
const FD_EXACT_ABS: f64 = 1e-6;
/// f32 rounding slack added to the smooth-vs-exact bound: `ABS + REL · |exact|`.
const CONV_ABS: f64 = 1e-4;
const CONV_REL: f64 = 2e-5;

fn ws_buf(f: &Formula<CAP>, n: usize) -> Vec<f32> {
    vec![f32::NAN; workspace_floats(f.len(), n)]
}

fn grad(f: &Formula<CAP>, sig: &[f32], n: usize, mode: Mode) -> Vec<f32> {
    let mut buf = ws_buf(f, n);
    let mut g = vec![f32::NAN; sig.len()];
    f.gradient(
        Signals::new(sig, n).unwrap(),
        mode,
        &mut Workspace::new(&mut buf, &mut []),
        &mut g,
    )
    .unwrap();
    g
}

/// Central difference of the f64 reference (f64 predicates) at every sample.
fn fd(nodes: &[Node], sig: &[f32], n: usize, mode: RMode, h: f64) -> Vec<f64> {
    let mut x: Vec<f64> = sig.iter().map(|&v| v as f64).collect();
    (0..x.len())
        .map(|i| {
            let v = x[i];
            x[i] = v + h;
            let up = rho0(nodes, &x, n, mode, false);
            x[i] = v - h;
            let down = rho0(nodes, &x, n, mode, false);
            x[i] = v;
            if up.is_infinite() && up == down {
                0.0
            } else {
                (up - down) / (2.0 * h)
            }
        })
        .collect()
}

/// Upper bound on |smooth − exact| for node traces: ln(k)/β per k-element min/max along the
/// worst path; the until recursion costs 2 ln 2/β per step.
fn bound(nodes: &[Node], n: usize, beta: f64) -> f64 {
    let l = |k: usize| (k.max(1) as f64).ln() / beta;
    let width = |iv: Interval| match iv.b {
        Some(b) => ((b - iv.a) as usize + 1).min(n),
        None => n,
    };
    let mut e: Vec<f64> = Vec::new();
    for node in nodes {
        let v = match *node {
            Node::Pred { .. } => 0.0,
            Node::Not(a) => e[a as usize],
            Node::And(a, b) | Node::Or(a, b) | Node::Implies(a, b) => {
                l(2) + e[a as usize].max(e[b as usize])
            }
            Node::Eventually(iv, a) | Node::Always(iv, a) => l(width(iv)) + e[a as usize],
            Node::Until(iv, a, b) => {
                let (ea, eb) = (e[a as usize], e[b as usize]);
                let er = ea.max(eb) + 2.0 * n as f64 * l(2);
                let ef = l(width(iv)) + eb;
                l(iv.a as usize + 2) + ea.max(ef).max(er)
            }
        };
        e.push(v);
    }
    *e.last().unwrap()
}

fn trace(f: &Formula<CAP>, sig: &[f32], n: usize, mode: Mode) -> Vec<f32> {
    let mut buf = ws_buf(f, n);
    let mut out = vec![0.0; n];
    f.trace(
        Signals::new(sig, n).unwrap(),
        mode,
        &mut Workspace::new(&mut buf, &mut []),
        &mut out,
    )
    .unwrap();
    out
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn smooth_gradient_matches_finite_differences((t, n, sig) in case(30, signals_continuous)) {
        let f = t.build();
        for beta in [0.5f32, 2.0, 10.0] {
            let g = grad(&f, &sig, n, Mode::Smooth { beta });
            let want = fd(f.nodes(), &sig, n, RMode::Smooth(beta as f64), 1e-4);
            for i in 0..sig.len() {
                prop_assert!((g[i] as f64 - want[i]).abs() <= FD_SMOOTH_ABS,
                    "β={} sample {}: {} vs fd {}", beta, i, g[i], want[i]);
            }
        }
    }

    #[test]
    fn exact_gradient_matches_finite_differences((t, n, sig) in case(40, signals_continuous)) {
        let f = t.build();
        let g = grad(&f, &sig, n, Mode::Exact);
        let a = fd(f.nodes(), &sig, n, RMode::Exact, 1e-6);
        let b = fd(f.nodes(), &sig, n, RMode::Exact, 1e-7);
        // A kink within h of a sample (a near-tie) shows as disagreeing step sizes: skip those.
        prop_assume!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-6));
        for i in 0..sig.len() {
            prop_assert!((g[i] as f64 - a[i]).abs() <= FD_EXACT_ABS, "sample {}: {} vs {}", i, g[i], a[i]);
        }
    }

    #[test]
    fn smooth_converges_to_exact_within_bound((t, n, sig) in case(120, signals)) {
        let f = t.build();
        let exact = trace(&f, &sig, n, Mode::Exact);
        for beta in [1.0f32, 10.0, 100.0, 1e3, 1e4] {
            let sm = trace(&f, &sig, n, Mode::Smooth { beta });
            let b = bound(f.nodes(), n, beta as f64);
            for i in 0..n {
                let (s, e) = (sm[i] as f64, exact[i] as f64);
                if e.is_infinite() {
                    prop_assert!(s == e);
                } else {
                    prop_assert!((s - e).abs() <= b + CONV_ABS + CONV_REL * e.abs(),
                        "β={} t={}: smooth {} exact {} bound {}", beta, i, s, e, b);
                }
            }
        }
    }
}

#[test]
fn error_shrinks_as_beta_grows() {
    // F[0,9] (x > 0) ∧ G (y < 1) on a fixed trace: the error falls monotonically towards 0.
    let mut f = Formula::<CAP>::new();
    let p = f.pred(0, Cmp::Gt, 0.0).unwrap();
    let fp = f.eventually(Interval::bounded(0, 9).unwrap(), p).unwrap();
    let q = f.pred(1, Cmp::Lt, 1.0).unwrap();
    let gq = f.always(Interval::ALL, q).unwrap();
    f.until(Interval::bounded(1, 4).unwrap(), fp, gq).unwrap();
    let n = 20;
    let sig: Vec<f32> = (0..2 * n)
        .map(|i| ((i * 7) % 5) as f32 * 0.25 - 0.5)
        .collect();
    let exact = trace(&f, &sig, n, Mode::Exact)[0];
    let mut last = f64::INFINITY;
    for beta in [1.0f32, 4.0, 16.0, 64.0, 256.0, 1024.0] {
        let err = (trace(&f, &sig, n, Mode::Smooth { beta })[0] - exact).abs() as f64;
        assert!(err < last, "β={beta}: {err} ≥ {last}");
        assert!(err <= bound(f.nodes(), n, beta as f64) + CONV_ABS);
        last = err;
    }
    assert!(last < 1e-2);
}

#[test]
fn large_beta_times_range_is_stable() {
    let mut f = Formula::<CAP>::new();
    let p = f.pred(0, Cmp::Gt, 0.0).unwrap();
    let q = f.pred(1, Cmp::Lt, 0.0).unwrap();
    let u = f.until(Interval::ALL, p, q).unwrap();
    f.eventually(Interval::bounded(0, 3).unwrap(), u).unwrap();
    let n = 8;
    let sig = [
        100.0, -100.0, 50.0, 100.0, 3.0, 1e4, -1e4, 7.0, //
        1e4, 20.0, -100.0, 100.0, 5.0, -1e4, 9.0, 1.0,
    ];
    let exact = trace(&f, &sig, n, Mode::Exact);
    for beta in [1e3f32, 1e6, 1e30] {
        let sm = trace(&f, &sig, n, Mode::Smooth { beta });
        for t in 0..n {
            assert!(
                (sm[t] - exact[t]).abs() <= 1e-2,
                "β={beta} t={t}: {} vs {}",
                sm[t],
                exact[t]
            );
        }
        let g = grad(&f, &sig, n, Mode::Smooth { beta });
        assert!(g.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn infinities_empty_windows_and_their_gradients() {
    let inf = f32::INFINITY;
    // G (x > 0) with +∞ samples: they never decide a min.
    let mut f = Formula::<CAP>::new();
    let p = f.pred(0, Cmp::Gt, 0.0).unwrap();
    f.always(Interval::ALL, p).unwrap();
    let sig = [inf, 2.0, inf, 1.5];
    assert_eq!(trace(&f, &sig, 4, Mode::Exact), [1.5, 1.5, 1.5, 1.5]);
    assert_eq!(grad(&f, &sig, 4, Mode::Exact), [0.0, 0.0, 0.0, 1.0]);
    let sm = trace(&f, &sig, 4, Mode::Smooth { beta: 10.0 });
    let want = 1.5 - (1.0 + (-5.0f32).exp()).ln() / 10.0;
    assert!((sm[0] - want).abs() < 1e-6, "{} vs {want}", sm[0]);
    let g = grad(&f, &sig, 4, Mode::Smooth { beta: 10.0 });
    assert_eq!(g[0], 0.0);
    assert_eq!(g[2], 0.0);
    assert!((g[1] + g[3] - 1.0).abs() < 1e-6);

    // F[5,6] on 3 samples: empty window, −∞, zero gradient, chain ends at the F node.
    let mut f = Formula::<CAP>::new();
    let p = f.pred(0, Cmp::Gt, 0.0).unwrap();
    let e = f.eventually(Interval::bounded(5, 6).unwrap(), p).unwrap();
    let sig = [1.0, 2.0, 3.0];
    assert_eq!(trace(&f, &sig, 3, Mode::Exact), [-inf; 3]);
    assert_eq!(trace(&f, &sig, 3, Mode::Smooth { beta: 3.0 }), [-inf; 3]);
    assert_eq!(grad(&f, &sig, 3, Mode::Exact), [0.0; 3]);
    assert_eq!(grad(&f, &sig, 3, Mode::Smooth { beta: 3.0 }), [0.0; 3]);
    let mut buf = ws_buf(&f, 3);
    let mut steps = [Step { node: 0, t: 0 }; 4];
    let len = f
        .explain(
            Signals::new(&sig, 3).unwrap(),
            &mut Workspace::new(&mut buf, &mut []),
            &mut steps,
        )
        .unwrap();
    assert_eq!(&steps[..len], &[Step { node: e, t: 0 }]);

    // G[4, inf] on 3 samples: +∞; its negation −∞.
    let mut f = Formula::<CAP>::new();
    let p = f.pred(0, Cmp::Gt, 0.0).unwrap();
    let g = f.always(Interval::from(4), p).unwrap();
    f.not(g).unwrap();
    assert_eq!(trace(&f, &sig, 3, Mode::Exact), [-inf; 3]);

    // x U y with y = −∞ everywhere: −∞; y = +∞ at t = 2 and x > 0 there: min of x on [0, 2].
    let mut f = Formula::<CAP>::new();
    let x = f.pred(0, Cmp::Gt, 0.0).unwrap();
    let y = f.pred(1, Cmp::Gt, 0.0).unwrap();
    f.until(Interval::ALL, x, y).unwrap();
    let sig = [3.0, 1.0, 2.0, 4.0, -inf, -inf, -inf, -inf];
    for mode in [Mode::Exact, Mode::Smooth { beta: 5.0 }] {
        assert_eq!(trace(&f, &sig, 4, mode), [-inf; 4]);
        assert!(grad(&f, &sig, 4, mode).iter().all(|v| v.is_finite()));
    }
    let sig = [3.0, 1.0, 2.0, 4.0, -inf, -inf, inf, -inf];
    assert_eq!(trace(&f, &sig, 4, Mode::Exact), [1.0, 1.0, 2.0, -inf]);
    assert_eq!(
        grad(&f, &sig, 4, Mode::Exact),
        [0., 1., 0., 0., 0., 0., 0., 0.]
    );
}
