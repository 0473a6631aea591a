//! The engine against the brute-force f64 reference on random formulas: full traces (exact
//! bit-equal, smooth within tolerance), the exact first-wins subgradient and `explain`.

#[path = "support/gen.rs"]
mod gen_;
#[path = "support/reference.rs"]
mod reference;

use gen_::{CAP, case, signals, signals_with_infinities};
use proptest::prelude::*;
use reference::{RMode, exact_f32, subgradient, traces};
use tfstl::stl::{Formula, Mode, Signals, Step, Workspace, workspace_floats, workspace_indices};

/// Tolerance table (smooth traces, f32 engine vs f64 reference): `|Δ| ≤ ABS + REL · |ref|`.
const SMOOTH_ABS: f64 = 2e-4;
const SMOOTH_REL: f64 = 2e-5;
/// Temperatures tried in smooth mode.
const BETAS: [f32; 4] = [0.5, 2.0, 10.0, 100.0];

struct Ws {
    floats: Vec<f32>,
    idx: Vec<u32>,
}

impl Ws {
    fn new(f: &Formula<CAP>, n: usize) -> Self {
        Ws {
            floats: vec![f32::NAN; workspace_floats(f.len(), n)],
            idx: vec![0; workspace_indices(f.len(), n)],
        }
    }
    fn ws(&mut self) -> Workspace<'_> {
        Workspace::new(&mut self.floats, &mut self.idx)
    }
}

/// Exact-mode values must equal the reference (which only selects among f32 predicate values);
/// `==` so that +0 and −0 count as equal, infinities must match in sign.
fn check_exact(f: &Formula<CAP>, n: usize, sig: &[f32]) -> Result<(), TestCaseError> {
    let s = Signals::new(sig, n).unwrap();
    let want = exact_f32(f.nodes(), sig, n);
    let want = want.last().unwrap();
    let mut ws = Ws::new(f, n);
    let mut got = vec![0.0; n];
    f.trace(s, Mode::Exact, &mut ws.ws(), &mut got).unwrap();
    for t in 0..n {
        prop_assert!(got[t] == want[t], "t={} got {} want {}", t, got[t], want[t]);
    }
    prop_assert!(f.robustness(s, Mode::Exact, &mut ws.ws()).unwrap() == want[0]);
    // Subgradient and chain.
    let (rg, rchain) = subgradient(f.nodes(), sig, n);
    let mut grad = vec![f32::NAN; sig.len()];
    let rho = f.gradient(s, Mode::Exact, &mut ws.ws(), &mut grad).unwrap();
    prop_assert!(rho == want[0]);
    for i in 0..sig.len() {
        prop_assert_eq!(grad[i] as f64, rg[i], "sample {}", i);
    }
    let mut steps = [Step { node: 0, t: 0 }; CAP];
    let len = f.explain(s, &mut ws.ws(), &mut steps).unwrap();
    let got: Vec<(usize, usize)> = steps[..len]
        .iter()
        .map(|s| (s.node as usize, s.t as usize))
        .collect();
    prop_assert_eq!(got, rchain);
    prop_assert!(len <= f.depth());
    Ok(())
}

fn check_smooth(f: &Formula<CAP>, n: usize, sig: &[f32], beta: f32) -> Result<(), TestCaseError> {
    let s = Signals::new(sig, n).unwrap();
    let s64: Vec<f64> = sig.iter().map(|&v| v as f64).collect();
    let want = traces(f.nodes(), &s64, n, RMode::Smooth(beta as f64), true);
    let want = want.last().unwrap();
    let mut ws = Ws::new(f, n);
    let mut got = vec![0.0; n];
    f.trace(s, Mode::Smooth { beta }, &mut ws.ws(), &mut got)
        .unwrap();
    for t in 0..n {
        let (g, w) = (got[t] as f64, want[t]);
        if w.is_infinite() {
            prop_assert!(g == w, "t={} got {} want {}", t, g, w);
        } else {
            let tol = SMOOTH_ABS + SMOOTH_REL * w.abs();
            prop_assert!(
                (g - w).abs() <= tol,
                "β={} t={} got {} want {}",
                beta,
                t,
                g,
                w
            );
        }
    }
    let mut grad = vec![f32::NAN; sig.len()];
    let rho = f
        .gradient(s, Mode::Smooth { beta }, &mut ws.ws(), &mut grad)
        .unwrap();
    prop_assert!(rho == got[0] || (rho.is_nan() && got[0].is_nan()));
    prop_assert!(grad.iter().all(|g| g.is_finite()), "{:?}", grad);
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1024))]

    #[test]
    fn exact_traces_gradients_and_chains_match_reference((t, n, sig) in case(200, signals)) {
        check_exact(&t.build(), n, &sig)?;
    }

    #[test]
    fn smooth_traces_match_reference((t, n, sig) in case(200, signals)) {
        let f = t.build();
        for beta in BETAS {
            check_smooth(&f, n, &sig, beta)?;
        }
    }

    #[test]
    fn infinite_samples_match_reference((t, n, sig) in case(60, signals_with_infinities)) {
        let f = t.build();
        check_exact(&f, n, &sig)?;
        for beta in BETAS {
            check_smooth(&f, n, &sig, beta)?;
        }
    }
}
