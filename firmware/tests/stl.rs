//! On-target: STL robustness against hand-computed values (docs/spec.md semantics), the exact-mode
//! subgradient, the smooth-mode gradient against central differences, and smooth → exact.
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use tfstl::rng::Rng;
use tfstl::stl::{Cmp, Formula, FormulaError, Interval, Mode, NodeId, Signals, StlScratch};
use tfstl_firmware::check::Suite;

// Tolerance table: central differences (step H) of the f32 smooth robustness.
const H: f32 = 1e-3;
const TOL: (f32, f32) = (3e-3, 1e-2);

const CAP: usize = 8;
const N: usize = 8;
type F = Formula<CAP>;

fn build(g: impl FnOnce(&mut F) -> Result<NodeId, FormulaError>) -> F {
    let mut f = F::new();
    // A construction error leaves an invalid formula, which `rho` reports as NaN.
    let _ = g(&mut f);
    f
}

fn rho(f: &F, data: &[f32], n: usize, mode: Mode) -> f32 {
    let mut scratch = StlScratch::<CAP, N>::new();
    match Signals::new(data, n) {
        Ok(s) => f
            .robustness(s, mode, &mut scratch.workspace())
            .unwrap_or(f32::NAN),
        Err(_) => f32::NAN,
    }
}

fn grad(f: &F, data: &[f32], n: usize, mode: Mode, out: &mut [f32]) -> f32 {
    let mut scratch = StlScratch::<CAP, N>::new();
    match Signals::new(data, n) {
        Ok(s) => f
            .gradient(s, mode, &mut scratch.workspace(), out)
            .unwrap_or(f32::NAN),
        Err(_) => f32::NAN,
    }
}

#[entry]
fn main() -> ! {
    let mut s = Suite::new("stl");
    let x = Mode::Exact;
    let sig = [0.0, 1.0, 0.25];
    let ev = build(|f| {
        let p = f.pred(0, Cmp::Gt, 0.5)?;
        f.eventually(Interval::bounded(0, 2)?, p)
    });
    s.close("eventually", rho(&ev, &sig, 3, x), 0.5, 0.0);
    let mut g = [9.0; 3];
    let r = grad(&ev, &sig, 3, x, &mut g);
    s.check("eventually_subgradient", r == 0.5 && g == [0.0, 1.0, 0.0]);
    let al = build(|f| {
        let p = f.pred(0, Cmp::Gt, 0.5)?;
        f.always(Interval::ALL, p)
    });
    s.close("always", rho(&al, &sig, 3, x), -0.5, 0.0);
    let mut g = [9.0; 3];
    grad(&al, &sig, 3, x, &mut g);
    s.check("always_subgradient", g == [1.0, 0.0, 0.0]);
    let late = build(|f| {
        let p = f.pred(0, Cmp::Lt, 0.5)?;
        f.eventually(Interval::from(1), p)
    });
    s.close("eventually_from_1", rho(&late, &sig, 3, x), 0.25, 0.0);
    let empty_f = build(|f| {
        let p = f.pred(0, Cmp::Gt, 0.0)?;
        f.eventually(Interval::bounded(5, 6)?, p)
    });
    s.check(
        "empty_eventually_is_minus_inf",
        rho(&empty_f, &sig, 3, x) == f32::NEG_INFINITY,
    );
    let empty_g = build(|f| {
        let p = f.pred(0, Cmp::Gt, 0.0)?;
        f.always(Interval::bounded(5, 6)?, p)
    });
    s.check(
        "empty_always_is_plus_inf",
        rho(&empty_g, &sig, 3, x) == f32::INFINITY,
    );
    // (s0 > 0) U (s1 > 0) on s0 = [1, 2, −1], s1 = [−1, 3, 5]:
    // max(min(−1, 1), min(3, 1), min(5, −1)) = 1.
    let two = [1.0, 2.0, -1.0, -1.0, 3.0, 5.0];
    let until = build(|f| {
        let a = f.pred(0, Cmp::Gt, 0.0)?;
        let b = f.pred(1, Cmp::Gt, 0.0)?;
        f.until(Interval::ALL, a, b)
    });
    s.close("until", rho(&until, &two, 3, x), 1.0, 0.0);
    let bounded_until = build(|f| {
        let a = f.pred(0, Cmp::Gt, 0.0)?;
        let b = f.pred(1, Cmp::Gt, 4.0)?;
        f.until(Interval::bounded(0, 1)?, a, b)
    });
    // ψ = s1 − 4 = [−5, −1, 1] on [0, 1] only: max(min(−5, 1), min(−1, 1)) = −1.
    s.close("bounded_until", rho(&bounded_until, &two, 3, x), -1.0, 0.0);
    // (s0 > 0) & !(s1 > 2) at t = 0: min(1, −(−1 − 2)) = 1; (s0 > 0) -> (s1 > 0): max(−1, −1).
    let and_not = build(|f| {
        let a = f.pred(0, Cmp::Gt, 0.0)?;
        let b = f.pred(1, Cmp::Gt, 2.0)?;
        let nb = f.not(b)?;
        f.and(a, nb)
    });
    s.close("and_not", rho(&and_not, &two, 3, x), 1.0, 0.0);
    let imp = build(|f| {
        let a = f.pred(0, Cmp::Gt, 0.0)?;
        let b = f.pred(1, Cmp::Gt, 0.0)?;
        f.implies(a, b)
    });
    s.close("implies", rho(&imp, &two, 3, x), -1.0, 0.0);
    // Smooth mode: gradient against central differences on random signals, and convergence
    // to exact semantics within ln(k)/β.
    let spec = build(|f| {
        let a = f.pred(0, Cmp::Gt, 0.0)?;
        let ga = f.always(Interval::bounded(0, 2)?, a)?;
        let b = f.pred(1, Cmp::Lt, 0.5)?;
        let fb = f.eventually(Interval::ALL, b)?;
        let u = f.until(Interval::ALL, ga, fb)?;
        f.or(u, a)
    });
    let mut rng = Rng::new(5);
    let mut data = [0.0f32; 2 * N];
    for v in data.iter_mut() {
        *v = rng.uniform_in(-1.0, 1.0);
    }
    let smooth = Mode::Smooth { beta: 4.0 };
    let mut g = [0.0; 2 * N];
    let r = grad(&spec, &data, N, smooth, &mut g);
    s.close(
        "smooth_value_matches_gradient_call",
        r,
        rho(&spec, &data, N, smooth),
        0.0,
    );
    s.grad("smooth_gradient", &g, H, TOL, |i, d| {
        let mut dd = data;
        dd[i] += d;
        rho(&spec, &dd, N, smooth)
    });
    let exact = rho(&spec, &data, N, x);
    let sharp = rho(&spec, &data, N, Mode::Smooth { beta: 1000.0 });
    s.close("smooth_converges_to_exact", sharp, exact, 0.05);
    s.finish()
}
