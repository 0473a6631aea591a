//! Projected L-BFGS for box-constrained minimisation: the optimiser of the shooting baseline.
//!
//! Each iteration takes the L-BFGS direction (two-loop recursion over the last `memory`
//! curvature pairs, initial Hessian `sᵀy / yᵀy`) restricted to the *free* variables — those
//! not held at a bound by a gradient pointing out of the box — and backtracks along the
//! projected path `P(x + α d)` until the Armijo condition
//! `f(P(x + α d)) ≤ f(x) + c₁ ∇f(x)ᵀ (P(x + α d) − x)` holds. A direction that is not a
//! descent direction resets the memory to steepest descent. Every point handed to the
//! objective lies inside the box, so the objective never sees an infeasible control.
//!
//! Written here rather than taken from `argmin`, whose L-BFGS is unconstrained (it has no box
//! projection), while the baseline needs the controls kept in the actuator box.

use std::collections::VecDeque;
use std::fmt;

/// Settings of [`minimize`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LbfgsOptions {
    /// Curvature pairs kept.
    pub memory: usize,
    /// Iterations at most (each one accepted step).
    pub max_iter: usize,
    /// Stop when the infinity norm of the projected gradient is at most this.
    pub pg_tol: f64,
    /// Armijo constant c₁.
    pub c1: f64,
    /// Step halvings per line search before giving up.
    pub max_backtracks: usize,
}

impl Default for LbfgsOptions {
    /// Memory 10, 100 iterations, tolerance 1e-8, c₁ = 1e-4, 30 halvings.
    fn default() -> Self {
        LbfgsOptions {
            memory: 10,
            max_iter: 100,
            pg_tol: 1e-8,
            c1: 1e-4,
            max_backtracks: 30,
        }
    }
}

/// Why the iteration stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stop {
    /// Projected gradient below the tolerance (a KKT point of the box problem).
    Converged,
    /// The iteration budget ran out.
    MaxIterations,
    /// No step along the search direction decreased `f` enough (or stayed finite).
    LineSearch,
}

/// What [`minimize`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LbfgsReport {
    /// Accepted steps.
    pub iterations: usize,
    /// Objective evaluations (the start point included).
    pub evaluations: usize,
    /// Objective at the returned point.
    pub f: f64,
    /// Infinity norm of the projected gradient there.
    pub pg_norm: f64,
    /// Why it stopped.
    pub stop: Stop,
}

/// Why [`minimize`] could not start.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LbfgsError {
    /// `x`, `lo` and `hi` differ in length.
    Length,
    /// A bound is NaN, or `lo[i] > hi[i]`.
    Bounds {
        /// The variable.
        index: usize,
    },
    /// The objective or its gradient is not finite at the (projected) start point.
    NonFiniteStart,
    /// `memory` is zero.
    Memory,
}

impl fmt::Display for LbfgsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LbfgsError::Length => f.write_str("x, lo and hi differ in length"),
            LbfgsError::Bounds { index } => write!(f, "bounds of variable {index} are empty"),
            LbfgsError::NonFiniteStart => f.write_str("objective not finite at the start point"),
            LbfgsError::Memory => f.write_str("L-BFGS memory must be at least 1"),
        }
    }
}

impl std::error::Error for LbfgsError {}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn dot_free(a: &[f64], b: &[f64], free: &[bool]) -> f64 {
    a.iter()
        .zip(b)
        .zip(free)
        .filter(|(_, f)| **f)
        .map(|((x, y), _)| x * y)
        .sum()
}

fn project(x: &mut [f64], lo: &[f64], hi: &[f64]) {
    for i in 0..x.len() {
        x[i] = x[i].clamp(lo[i], hi[i]);
    }
}

/// Which variables may move: not at a bound with the gradient pushing out of the box.
fn free_set(x: &[f64], g: &[f64], lo: &[f64], hi: &[f64], free: &mut [bool]) {
    for i in 0..x.len() {
        free[i] = !((x[i] <= lo[i] && g[i] > 0.0) || (x[i] >= hi[i] && g[i] < 0.0));
    }
}

/// ‖P(x − g) − x‖∞: zero exactly at KKT points of the box problem.
pub fn projected_gradient_norm(x: &[f64], g: &[f64], lo: &[f64], hi: &[f64]) -> f64 {
    (0..x.len())
        .map(|i| ((x[i] - g[i]).clamp(lo[i], hi[i]) - x[i]).abs())
        .fold(0.0, f64::max)
}

fn finite(f: f64, g: &[f64]) -> bool {
    f.is_finite() && g.iter().all(|v| v.is_finite())
}

struct Pair {
    s: Vec<f64>,
    y: Vec<f64>,
}

/// Minimises `f` over the box `lo ≤ x ≤ hi` from `x` (projected first), in place.
///
/// `f(x, g)` returns the objective and writes its gradient into `g`; a non-finite value
/// rejects the trial point. Bounds may be infinite.
pub fn minimize<F: FnMut(&[f64], &mut [f64]) -> f64>(
    mut f: F,
    x: &mut [f64],
    lo: &[f64],
    hi: &[f64],
    opts: &LbfgsOptions,
) -> Result<LbfgsReport, LbfgsError> {
    let n = x.len();
    if lo.len() != n || hi.len() != n {
        return Err(LbfgsError::Length);
    }
    if let Some(index) = (0..n).find(|&i| lo[i].is_nan() || hi[i].is_nan() || lo[i] > hi[i]) {
        return Err(LbfgsError::Bounds { index });
    }
    if opts.memory == 0 {
        return Err(LbfgsError::Memory);
    }
    project(x, lo, hi);
    let mut g = vec![0.0; n];
    let mut fx = f(x, &mut g);
    let mut evaluations = 1;
    if !finite(fx, &g) {
        return Err(LbfgsError::NonFiniteStart);
    }
    let mut pairs: VecDeque<Pair> = VecDeque::with_capacity(opts.memory);
    let mut free = vec![true; n];
    let mut d = vec![0.0; n];
    let mut alpha = vec![0.0; opts.memory];
    let mut x_new = vec![0.0; n];
    let mut g_new = vec![0.0; n];
    let mut iterations = 0;
    let stop = loop {
        if projected_gradient_norm(x, &g, lo, hi) <= opts.pg_tol {
            break Stop::Converged;
        }
        if iterations >= opts.max_iter {
            break Stop::MaxIterations;
        }
        free_set(x, &g, lo, hi, &mut free);
        // Two-loop recursion on the free variables: d = −H g.
        for i in 0..n {
            d[i] = if free[i] { g[i] } else { 0.0 };
        }
        for (j, p) in pairs.iter().enumerate().rev() {
            let sy = dot_free(&p.s, &p.y, &free);
            if sy <= 0.0 {
                alpha[j] = 0.0;
                continue;
            }
            alpha[j] = dot_free(&p.s, &d, &free) / sy;
            for i in 0..n {
                if free[i] {
                    d[i] -= alpha[j] * p.y[i];
                }
            }
        }
        let scale = pairs.back().map_or(0.0, |p| {
            let yy = dot_free(&p.y, &p.y, &free);
            let sy = dot_free(&p.s, &p.y, &free);
            if yy > 0.0 && sy > 0.0 { sy / yy } else { 0.0 }
        });
        // Without curvature information, a first step of length 1 in the ∞-norm.
        let gmax = (0..n)
            .filter(|&i| free[i])
            .map(|i| g[i].abs())
            .fold(0.0, f64::max);
        let h0 = if scale > 0.0 {
            scale
        } else {
            1.0 / gmax.max(1.0)
        };
        for v in d.iter_mut() {
            *v *= h0;
        }
        for (j, p) in pairs.iter().enumerate() {
            let sy = dot_free(&p.s, &p.y, &free);
            if sy <= 0.0 {
                continue;
            }
            let beta = dot_free(&p.y, &d, &free) / sy;
            for i in 0..n {
                if free[i] {
                    d[i] += (alpha[j] - beta) * p.s[i];
                }
            }
        }
        for v in d.iter_mut() {
            *v = -*v;
        }
        let slope = dot(&g, &d);
        if slope.is_nan() || slope >= 0.0 {
            // Not a descent direction: forget the curvature pairs, take steepest descent.
            pairs.clear();
            for i in 0..n {
                d[i] = if free[i] { -g[i] / gmax.max(1.0) } else { 0.0 };
            }
        }
        // Backtracking along the projected path.
        let mut step = 1.0;
        let mut accepted = None;
        for _ in 0..=opts.max_backtracks {
            for i in 0..n {
                x_new[i] = (x[i] + step * d[i]).clamp(lo[i], hi[i]);
            }
            let moved: f64 = (0..n).map(|i| g[i] * (x_new[i] - x[i])).sum();
            if x_new.as_slice() == &*x {
                break;
            }
            let f_new = f(&x_new, &mut g_new);
            evaluations += 1;
            if finite(f_new, &g_new) && f_new <= fx + opts.c1 * moved {
                accepted = Some(f_new);
                break;
            }
            step *= 0.5;
        }
        let Some(f_new) = accepted else {
            break Stop::LineSearch;
        };
        let s: Vec<f64> = (0..n).map(|i| x_new[i] - x[i]).collect();
        let y: Vec<f64> = (0..n).map(|i| g_new[i] - g[i]).collect();
        let (sy, yy) = (dot(&s, &y), dot(&y, &y));
        if sy > 1e-12 * yy.max(f64::MIN_POSITIVE) && sy > 0.0 {
            if pairs.len() == opts.memory {
                pairs.pop_front();
            }
            pairs.push_back(Pair { s, y });
        }
        x.copy_from_slice(&x_new);
        g.copy_from_slice(&g_new);
        fx = f_new;
        iterations += 1;
    };
    Ok(LbfgsReport {
        iterations,
        evaluations,
        f: fx,
        pg_norm: projected_gradient_norm(x, &g, lo, hi),
        stop,
    })
}

#[cfg(test)]
mod tests {
    //! Known optima: a convex quadratic, Rosenbrock, and both with optima outside the box.
    use super::*;
    use proptest::prelude::*;

    /// Tolerances of this file.
    const X_TOL: f64 = 1e-6;
    const ROSEN_TOL: f64 = 1e-5;

    fn rosenbrock(x: &[f64], g: &mut [f64]) -> f64 {
        let (a, b) = (x[0], x[1]);
        g[0] = -2.0 * (1.0 - a) - 400.0 * a * (b - a * a);
        g[1] = 200.0 * (b - a * a);
        (1.0 - a).powi(2) + 100.0 * (b - a * a).powi(2)
    }

    /// `½ xᵀAx − bᵀx` with `A = MᵀM + I` (SPD).
    struct Quadratic {
        a: Vec<Vec<f64>>,
        b: Vec<f64>,
    }

    impl Quadratic {
        fn new(m: &[Vec<f64>], b: Vec<f64>) -> Self {
            let n = b.len();
            let a = (0..n)
                .map(|i| {
                    (0..n)
                        .map(|j| {
                            let mtm: f64 = (0..m.len()).map(|k| m[k][i] * m[k][j]).sum();
                            mtm + if i == j { 1.0 } else { 0.0 }
                        })
                        .collect()
                })
                .collect();
            Quadratic { a, b }
        }

        fn eval(&self, x: &[f64], g: &mut [f64]) -> f64 {
            let n = x.len();
            let mut f = 0.0;
            for i in 0..n {
                let ax: f64 = (0..n).map(|j| self.a[i][j] * x[j]).sum();
                g[i] = ax - self.b[i];
                f += 0.5 * x[i] * ax - self.b[i] * x[i];
            }
            f
        }

        /// A⁻¹b by Gaussian elimination with partial pivoting (the reference optimum).
        fn solve(&self) -> Vec<f64> {
            let n = self.b.len();
            let mut m: Vec<Vec<f64>> = (0..n)
                .map(|i| {
                    let mut r = self.a[i].clone();
                    r.push(self.b[i]);
                    r
                })
                .collect();
            for c in 0..n {
                let p = (c..n)
                    .max_by(|&i, &j| m[i][c].abs().total_cmp(&m[j][c].abs()))
                    .unwrap();
                m.swap(c, p);
                for r in 0..n {
                    if r != c {
                        let k = m[r][c] / m[c][c];
                        for j in c..=n {
                            m[r][j] -= k * m[c][j];
                        }
                    }
                }
            }
            (0..n).map(|i| m[i][n] / m[i][i]).collect()
        }
    }

    fn unbounded(n: usize) -> (Vec<f64>, Vec<f64>) {
        (vec![f64::NEG_INFINITY; n], vec![f64::INFINITY; n])
    }

    #[test]
    fn quadratic_reaches_the_solution_of_the_linear_system() {
        let m = vec![
            vec![1.0, 2.0, 0.0, -1.0, 0.5],
            vec![0.0, 1.0, 3.0, 0.0, -2.0],
            vec![2.0, 0.0, 1.0, 1.0, 0.0],
        ];
        let q = Quadratic::new(&m, vec![1.0, -2.0, 3.0, 0.5, -1.0]);
        let want = q.solve();
        let (lo, hi) = unbounded(5);
        let mut x = vec![0.0; 5];
        let r = minimize(
            |x, g| q.eval(x, g),
            &mut x,
            &lo,
            &hi,
            &LbfgsOptions::default(),
        )
        .unwrap();
        assert_eq!(r.stop, Stop::Converged);
        for i in 0..5 {
            assert!(
                (x[i] - want[i]).abs() < X_TOL,
                "x[{i}] {} vs {}",
                x[i],
                want[i]
            );
        }
    }

    #[test]
    fn rosenbrock_reaches_one_one() {
        let (lo, hi) = unbounded(2);
        let mut x = vec![-1.2, 1.0];
        let opts = LbfgsOptions {
            max_iter: 500,
            ..LbfgsOptions::default()
        };
        let r = minimize(rosenbrock, &mut x, &lo, &hi, &opts).unwrap();
        assert!(
            (x[0] - 1.0).abs() < ROSEN_TOL && (x[1] - 1.0).abs() < ROSEN_TOL,
            "{x:?} {r:?}"
        );
        assert!(r.iterations < 200, "{r:?}");
    }

    #[test]
    fn rosenbrock_with_the_optimum_cut_off_lands_on_the_bound() {
        // With x ≤ 0.5, y = x² is best for each x and (1 − x)² falls up to x = 1: (0.5, 0.25).
        let (lo, hi) = (vec![-2.0, -2.0], vec![0.5, 2.0]);
        let mut x = vec![-1.2, 1.0];
        let opts = LbfgsOptions {
            max_iter: 500,
            ..LbfgsOptions::default()
        };
        let mut inside = true;
        let r = minimize(
            |x, g| {
                inside &= (0..2).all(|i| x[i] >= lo[i] && x[i] <= hi[i]);
                rosenbrock(x, g)
            },
            &mut x,
            &lo,
            &hi,
            &opts,
        )
        .unwrap();
        assert!(inside, "the objective saw a point outside the box");
        assert_eq!(x[0], 0.5, "{r:?}");
        assert!((x[1] - 0.25).abs() < ROSEN_TOL, "{x:?} {r:?}");
    }

    #[test]
    fn separable_quadratic_outside_the_box_is_clipped() {
        let c = [3.0, -4.0, 0.25, 10.0];
        let (lo, hi) = (vec![-1.0; 4], vec![1.0; 4]);
        let mut x = vec![0.0; 4];
        let r = minimize(
            |x, g| {
                let mut f = 0.0;
                for i in 0..4 {
                    g[i] = 2.0 * (i + 1) as f64 * (x[i] - c[i]);
                    f += (i + 1) as f64 * (x[i] - c[i]).powi(2);
                }
                f
            },
            &mut x,
            &lo,
            &hi,
            &LbfgsOptions::default(),
        )
        .unwrap();
        assert_eq!(r.stop, Stop::Converged);
        assert_eq!(x[0], 1.0);
        assert_eq!(x[1], -1.0);
        assert!((x[2] - 0.25).abs() < X_TOL);
        assert_eq!(x[3], 1.0);
    }

    #[test]
    fn iteration_budget_is_respected() {
        let (lo, hi) = unbounded(2);
        let mut x = vec![-1.2, 1.0];
        let opts = LbfgsOptions {
            max_iter: 3,
            ..LbfgsOptions::default()
        };
        let mut f0 = [0.0; 2];
        let start = rosenbrock(&x, &mut f0);
        let r = minimize(rosenbrock, &mut x, &lo, &hi, &opts).unwrap();
        assert_eq!(r.iterations, 3);
        assert_eq!(r.stop, Stop::MaxIterations);
        assert!(r.f < start);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let mut x = vec![0.0; 2];
        let o = LbfgsOptions::default();
        assert_eq!(
            minimize(rosenbrock, &mut x, &[0.0], &[1.0, 1.0], &o),
            Err(LbfgsError::Length)
        );
        assert_eq!(
            minimize(rosenbrock, &mut x, &[0.0, 2.0], &[1.0, 1.0], &o),
            Err(LbfgsError::Bounds { index: 1 })
        );
        assert_eq!(
            minimize(|_, _| f64::NAN, &mut x, &[0.0; 2], &[1.0; 2], &o),
            Err(LbfgsError::NonFiniteStart)
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        /// A random SPD quadratic in a random box: the result is a KKT point, which for a
        /// convex problem is the optimum; it is no worse than any random feasible point.
        #[test]
        fn box_quadratic_ends_at_a_kkt_point(
            m in prop::collection::vec(prop::collection::vec(-2.0f64..2.0, 6), 3),
            b in prop::collection::vec(-5.0f64..5.0, 6),
            lo in prop::collection::vec(-2.0f64..0.0, 6),
            width in prop::collection::vec(0.0f64..2.0, 6),
            probe in prop::collection::vec(0.0f64..1.0, 6),
        ) {
            let q = Quadratic::new(&m, b);
            let hi: Vec<f64> = lo.iter().zip(&width).map(|(l, w)| l + w).collect();
            let mut x = vec![0.0; 6];
            let opts = LbfgsOptions { max_iter: 500, ..LbfgsOptions::default() };
            let r = minimize(|x, g| q.eval(x, g), &mut x, &lo, &hi, &opts).unwrap();
            prop_assert!(r.pg_norm < 1e-6, "{:?}", r);
            for i in 0..6 {
                prop_assert!(x[i] >= lo[i] && x[i] <= hi[i]);
            }
            let p: Vec<f64> = (0..6).map(|i| lo[i] + probe[i] * width[i]).collect();
            let mut g = vec![0.0; 6];
            prop_assert!(r.f <= q.eval(&p, &mut g) + 1e-9);
        }
    }
}
