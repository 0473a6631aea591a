//! The paper's specification `((F G[0,8] cov) U (F G goal)) & G !obs` with
//! `cov = d_cov < 0 & V < 2`, `goal = d_goal < 0 & V < 0.5`, `obs = d_obs < 0`, on small
//! hand-made traces whose robustness, deciding chain and gradient are worked out by hand.

use tfstl::stl::{Cmp, Formula, Interval, Mode, Signals, Step, StlScratch};

// Signal columns.
const D_COV: u16 = 0;
const D_GOAL: u16 = 1;
const D_OBS: u16 = 2;
const V: u16 = 3;
const N: usize = 12;

/// Node ids in build order: 0 c1, 1 c2, 2 cov, 3 G[0,8]cov, 4 F G cov, 5 g1, 6 g2, 7 goal,
/// 8 G goal, 9 F G goal, 10 U, 11 obs, 12 !obs, 13 G !obs, 14 root.
fn spec() -> Formula<16> {
    let mut f = Formula::new();
    let c1 = f.pred(D_COV, Cmp::Lt, 0.0).unwrap();
    let c2 = f.pred(V, Cmp::Lt, 2.0).unwrap();
    let cov = f.and(c1, c2).unwrap();
    let gcov = f.always(Interval::bounded(0, 8).unwrap(), cov).unwrap();
    let fgcov = f.eventually(Interval::ALL, gcov).unwrap();
    let g1 = f.pred(D_GOAL, Cmp::Lt, 0.0).unwrap();
    let g2 = f.pred(V, Cmp::Lt, 0.5).unwrap();
    let goal = f.and(g1, g2).unwrap();
    let ggoal = f.always(Interval::ALL, goal).unwrap();
    let fggoal = f.eventually(Interval::ALL, ggoal).unwrap();
    let u = f.until(Interval::ALL, fgcov, fggoal).unwrap();
    let obs = f.pred(D_OBS, Cmp::Lt, 0.0).unwrap();
    let nobs = f.not(obs).unwrap();
    let gnobs = f.always(Interval::ALL, nobs).unwrap();
    f.and(u, gnobs).unwrap();
    assert_eq!(f.len(), 15);
    f
}

/// The base trace (N = 12): inside the coverage disc at V = 1 for t = 0..9, then inside the
/// goal disc stopped (V = 0) for t = 10, 11; obstacle 3 away except 1.5 at t = 5.
fn base() -> [[f32; N]; 4] {
    let mut s = [[0.0; N]; 4];
    for t in 0..N {
        let late = t >= 10;
        s[D_COV as usize][t] = if late { 2.0 } else { -1.0 };
        s[D_GOAL as usize][t] = if late { -0.5 } else { 5.0 };
        s[D_OBS as usize][t] = if t == 5 { 1.5 } else { 3.0 };
        s[V as usize][t] = if late { 0.0 } else { 1.0 };
    }
    s
}

struct Out {
    rho: f32,
    grad: [f32; 4 * N],
    chain: Vec<(u16, u32)>,
}

fn eval(sig: &[[f32; N]; 4], mode: Mode) -> Out {
    let f = spec();
    let flat = sig.as_flattened();
    let s = Signals::new(flat, N).unwrap();
    let mut scratch = StlScratch::<16, N>::new();
    let mut grad = [0.0; 4 * N];
    let rho = f
        .gradient(s, mode, &mut scratch.workspace(), &mut grad)
        .unwrap();
    assert_eq!(
        f.robustness(s, mode, &mut scratch.workspace()).unwrap(),
        rho
    );
    let mut steps = [Step { node: 0, t: 0 }; 16];
    let len = f.explain(s, &mut scratch.workspace(), &mut steps).unwrap();
    let chain = steps[..len].iter().map(|s| (s.node, s.t)).collect();
    Out { rho, grad, chain }
}

fn at(signal: u16, t: usize) -> usize {
    signal as usize * N + t
}

#[test]
fn satisfied_with_margin_set_by_the_goal() {
    // cov(t) = min(−d_cov, 2 − V) = min(1, 1) = 1 for t ≤ 9, min(−2, 2) = −2 after.
    // G[0,8] cov = 1 at t = 0, 1 (windows [0,8], [1,9]); −2 from t = 2 (window reaches t = 10).
    // F G[0,8] cov = [1, 1, −2, …].
    // goal(t) = min(−d_goal, 0.5 − V) = min(−5, −0.5) = −5 for t ≤ 9, min(0.5, 0.5) = 0.5 after.
    // G goal = −5 for t ≤ 9, 0.5 at 10, 11;  F G goal = 0.5 everywhere.
    // U(0) = max_t' min(0.5, min φ[0..t']) = min(0.5, φ(0) = 1) = 0.5 at t' = 0.
    // G !obs = min d_obs = 1.5.  ρ = min(0.5, 1.5) = 0.5.
    let out = eval(&base(), Mode::Exact);
    assert_eq!(out.rho, 0.5);
    // Chain: root → U (0.5 ≤ 1.5) → at t' = 0 ψ wins its tie-free choice (0.5 ≤ 1) → F G goal
    // at 0 → first argmax t' = 10 → G goal: goal(10) = goal(11) = 0.5, first wins: 10 →
    // goal(10): −d_goal = 0.5 ties 0.5 − V = 0.5, left wins → d_goal < 0 at t = 10.
    assert_eq!(
        out.chain,
        [(14, 0), (10, 0), (9, 0), (8, 10), (7, 10), (5, 10)]
    );
    let mut want = [0.0; 4 * N];
    want[at(D_GOAL, 10)] = -1.0; // ρ = −d_goal(10)
    assert_eq!(out.grad, want);
}

#[test]
fn obstacle_contact_violates() {
    // d_obs(5) = −0.3: G !obs = −0.3 < U = 0.5, so ρ = −0.3 = d_obs(5), ∂ρ/∂d_obs(5) = +1.
    let mut s = base();
    s[D_OBS as usize][5] = -0.3;
    let out = eval(&s, Mode::Exact);
    assert_eq!(out.rho, -0.3);
    assert_eq!(out.chain, [(14, 0), (13, 0), (12, 5), (11, 5)]);
    let mut want = [0.0; 4 * N];
    want[at(D_OBS, 5)] = 1.0;
    assert_eq!(out.grad, want);
}

#[test]
fn coverage_too_short_violates() {
    // Inside the coverage disc only for t = 0..5: cov = 1 there, −2 from t = 6 on, so every
    // window [t, t+8] holds a −2: G[0,8] cov = F G[0,8] cov = −2 everywhere.
    // U(0) = max_t' min(0.5, −2) = −2; t' = 0 first, φ-min (−2) < ψ (0.5): φ at t = 0.
    // F G cov at 0: all −2, first t' = 0; G[0,8] cov at 0: first argmin in [0,8] is t = 6;
    // cov(6) = min(−d_cov = −2, 2 − V = 1) → d_cov < 0 at 6.  ρ = min(−2, 1.5) = −2.
    let mut s = base();
    for t in 6..10 {
        s[D_COV as usize][t] = 2.0;
    }
    let out = eval(&s, Mode::Exact);
    assert_eq!(out.rho, -2.0);
    assert_eq!(
        out.chain,
        [(14, 0), (10, 0), (4, 0), (3, 0), (2, 6), (0, 6)]
    );
    let mut want = [0.0; 4 * N];
    want[at(D_COV, 6)] = -1.0;
    assert_eq!(out.grad, want);
}

#[test]
fn never_stopping_in_the_goal_violates() {
    // V stays 1 at the end: goal(10) = goal(11) = min(0.5, 0.5 − 1) = −0.5, so G goal = −0.5 at
    // 10 and 11 (−5 before) and F G goal = −0.5 everywhere. U(0) = min(−0.5, φ(0) = 1) = −0.5,
    // decided by ψ at t' = 0 → F G goal: first argmax t' = 10 → G goal at 10: first argmin 10
    // → goal(10) = 0.5 − V(10): ρ = 0.5 − V(10), ∂ρ/∂V(10) = −1.
    let mut s = base();
    s[V as usize][10] = 1.0;
    s[V as usize][11] = 1.0;
    let out = eval(&s, Mode::Exact);
    assert_eq!(out.rho, -0.5);
    assert_eq!(
        out.chain,
        [(14, 0), (10, 0), (9, 0), (8, 10), (7, 10), (6, 10)]
    );
    let mut want = [0.0; 4 * N];
    want[at(V, 10)] = -1.0;
    assert_eq!(out.grad, want);
}

#[test]
fn smooth_mode_approaches_the_hand_values() {
    // At β = 1000 every ln(k)/β term is below 1e-2 (k ≤ 12; the until recursion ≤ 24 ln 2/β).
    for (s, exact) in [(base(), 0.5f32), (obstacle(), -0.3)] {
        let out = eval(&s, Mode::Smooth { beta: 1000.0 });
        assert!((out.rho - exact).abs() < 3e-2, "{} vs {exact}", out.rho);
        // The gradient is a convex combination: its entries sum (with the predicates' signs)
        // to at most 1 in magnitude, and it is finite.
        let l1: f32 = out.grad.iter().map(|g| g.abs()).sum();
        assert!(
            out.grad.iter().all(|g| g.is_finite()) && l1 <= 1.0 + 1e-4,
            "{l1}"
        );
    }
    // At β = 1000 the obstacle case is decided by d_obs(5) alone (next margin 3.3 away).
    let out = eval(&obstacle(), Mode::Smooth { beta: 1000.0 });
    assert!((out.grad[at(D_OBS, 5)] - 1.0).abs() < 1e-4);
}

fn obstacle() -> [[f32; N]; 4] {
    let mut s = base();
    s[D_OBS as usize][5] = -0.3;
    s
}

#[test]
fn smooth_min_of_a_tie_by_hand() {
    // G[0,1] (x > 0) on x = [1, 1]: min_β(1, 1) = 1 − ln 2 / β, gradient 1/2 on each sample.
    let mut f = Formula::<2>::new();
    let p = f.pred(0, Cmp::Gt, 0.0).unwrap();
    f.always(Interval::bounded(0, 1).unwrap(), p).unwrap();
    let mut scratch = StlScratch::<2, 2>::new();
    let mut g = [0.0; 2];
    let x = [1.0, 1.0];
    let rho = f
        .gradient(
            Signals::new(&x, 2).unwrap(),
            Mode::Smooth { beta: 4.0 },
            &mut scratch.workspace(),
            &mut g,
        )
        .unwrap();
    assert!((rho - (1.0 - core::f32::consts::LN_2 / 4.0)).abs() < 1e-6);
    assert_eq!(g, [0.5, 0.5]);
}
