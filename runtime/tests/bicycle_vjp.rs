//! Finite-difference checks of `Bicycle::step_vjp` and `actuate_vjp`: the analytic f32
//! Jacobian against f64 central (or, at a kink, one-sided) differences of the independent
//! f64 reference in `common`.

mod bicycle_ref;

use bicycle_ref::{FLOOR, Points, Ref, TWISTY};
use tfstl::dynamics::{Bicycle, Dynamics};

// ---- tolerance table (this file) ----
/// Finite-difference step (f64, absolute).
const H: f64 = 1e-6;
/// |analytic − FD| ≤ ATOL + RTOL·|FD| for every Jacobian entry.
const ATOL: f64 = 2e-5;
const RTOL: f64 = 1e-4;
/// Continuity across β → 0 and across the sinc switch: |J(z) − J(z')| ≤ LIP·|z − z'| + ATOL.
const LIP: f64 = 20.0;
/// Random points per parameter set; kinks closer than this (in V or V + aΔt) are skipped.
const N_RANDOM: usize = 2000;
const KINK_MARGIN: f64 = 1e-4;

/// How to difference along one input.
#[derive(Clone, Copy, PartialEq)]
enum Side {
    Central,
    /// Only `z + t·h`, t ≥ 0 (second-order one-sided formula).
    Forward,
    /// Only `z − t·h`.
    Backward,
}

type Jac = [[f64; 6]; 4];

fn fd_jacobian(r: &Ref, z: [f64; 6], sides: [Side; 6]) -> Jac {
    let mut j = [[0.0; 6]; 4];
    for k in 0..6 {
        let at = |t: f64| {
            let mut w = z;
            w[k] += t * H;
            r.step6(w)
        };
        let col: [f64; 4] = match sides[k] {
            Side::Central => {
                let (p, m) = (at(1.0), at(-1.0));
                core::array::from_fn(|i| (p[i] - m[i]) / (2.0 * H))
            }
            Side::Forward | Side::Backward => {
                let s = if sides[k] == Side::Forward { 1.0 } else { -1.0 };
                let (f0, f1, f2) = (at(0.0), at(s), at(2.0 * s));
                core::array::from_fn(|i| s * (-3.0 * f0[i] + 4.0 * f1[i] - f2[i]) / (2.0 * H))
            }
        };
        for i in 0..4 {
            j[i][k] = col[i];
        }
    }
    j
}

fn analytic_jacobian(b: &Bicycle, x: [f32; 4], u: [f32; 2]) -> Jac {
    let mut j = [[0.0; 6]; 4];
    for i in 0..4 {
        let mut e = [0.0f32; 4];
        e[i] = 1.0;
        let (dx, du) = b.step_vjp(&x, &u, &e);
        for k in 0..4 {
            j[i][k] = dx[k] as f64;
        }
        j[i][4] = du[0] as f64;
        j[i][5] = du[1] as f64;
    }
    j
}

fn widen(x: [f32; 4], u: [f32; 2]) -> [f64; 6] {
    [
        x[0] as f64,
        x[1] as f64,
        x[2] as f64,
        x[3] as f64,
        u[0] as f64,
        u[1] as f64,
    ]
}

/// Checks the full 4×6 Jacobian at `(x, u)` and returns it.
fn check_at(b: &Bicycle, x: [f32; 4], u: [f32; 2], sides: [Side; 6], what: &str) -> Jac {
    let ja = analytic_jacobian(b, x, u);
    let jf = fd_jacobian(&Ref::of(b), widen(x, u), sides);
    for i in 0..4 {
        for k in 0..6 {
            let (a, f) = (ja[i][k], jf[i][k]);
            assert!(
                (a - f).abs() <= ATOL + RTOL * f.abs(),
                "{what}: d out[{i}] / d in[{k}] analytic {a} vs FD {f} at x {x:?} u {u:?}"
            );
        }
    }
    // The VJP is the transpose action: a random cotangent gives the same combination of rows.
    let c = [0.3f32, -1.1, 0.7, 2.0];
    let (dx, du) = b.step_vjp(&x, &u, &c);
    let got = [dx[0], dx[1], dx[2], dx[3], du[0], du[1]];
    for k in 0..6 {
        let want: f64 = (0..4).map(|i| c[i] as f64 * ja[i][k]).sum();
        assert!(
            (got[k] as f64 - want).abs() <= ATOL * 4.0,
            "{what}: cotangent mix, input {k}"
        );
    }
    ja
}

const C: [Side; 6] = [Side::Central; 6];

fn with(mut s: [Side; 6], k: usize, side: Side) -> [Side; 6] {
    s[k] = side;
    s
}

fn max_diff(a: &Jac, b: &Jac) -> f64 {
    let mut m = 0.0f64;
    for i in 0..4 {
        for k in 0..6 {
            m = m.max((a[i][k] - b[i][k]).abs());
        }
    }
    m
}

fn random_points(b: &Bicycle, seed: u64) {
    let r = Ref::of(b);
    let mut p = Points(seed);
    let mut checked = 0;
    while checked < N_RANDOM {
        let x = [
            p.range(-10.0, 10.0) as f32,
            p.range(-10.0, 10.0) as f32,
            p.range(-std::f64::consts::PI, std::f64::consts::PI) as f32,
            p.range(r.lo, r.hi) as f32,
        ];
        let u = [
            p.range(b.u_min[0] as f64, b.u_max[0] as f64) as f32,
            p.range(b.u_min[1] as f64, b.u_max[1] as f64) as f32,
        ];
        let (v, a) = (x[3] as f64, u[0] as f64);
        let v_end = v + a * r.dt;
        let near = |q: f64| (q - r.lo).abs() < KINK_MARGIN || (q - r.hi).abs() < KINK_MARGIN;
        if near(v) || near(v_end) {
            continue;
        }
        check_at(b, x, u, C, "random");
        checked += 1;
    }
}

#[test]
fn random_points_paper() {
    random_points(&Bicycle::PAPER, 1);
}

#[test]
fn random_points_twisty_arcs() {
    random_points(&TWISTY, 2);
}

#[test]
fn random_points_speed_floor() {
    random_points(&FLOOR, 3);
}

/// Steering past a right angle (|δ| > π/2, reachable where noise or a wide box takes it
/// there): β = atan(k tan δ) is π-periodic, and the Jacobian is the one of that.
#[test]
fn steering_beyond_a_right_angle() {
    let b = TWISTY;
    let r = Ref::of(&b);
    let mut p = Points(4);
    let half_pi = std::f64::consts::FRAC_PI_2;
    let mut checked = 0;
    while checked < 400 {
        let d = p.range(half_pi + 0.05, std::f64::consts::PI - 0.05);
        let d = if checked % 2 == 0 { d } else { -d };
        let x = [
            p.range(-10.0, 10.0) as f32,
            p.range(-10.0, 10.0) as f32,
            p.range(-std::f64::consts::PI, std::f64::consts::PI) as f32,
            p.range(r.lo, r.hi) as f32,
        ];
        let u = [p.range(-3.0, 3.0) as f32, d as f32];
        let v_end = x[3] as f64 + u[0] as f64 * r.dt;
        let near = |q: f64| (q - r.lo).abs() < KINK_MARGIN || (q - r.hi).abs() < KINK_MARGIN;
        if near(x[3] as f64) || near(v_end) {
            continue;
        }
        check_at(&b, x, u, C, "|delta| > pi/2");
        checked += 1;
    }
}

#[test]
fn slip_angle_to_zero_is_smooth() {
    let b = Bicycle::PAPER;
    for &(psi, v, a) in &[
        (0.3f32, 2.0f32, 0.5f32),
        (-2.0, 4.0, -1.0),
        (1.2, 0.5, 3.0),
        (0.0, 4.8, 2.0),
    ] {
        let x = [1.0, -2.0, psi, v];
        let j0 = check_at(&b, x, [a, 0.0], C, "delta = 0");
        let f0 = b.step(&x, &[a, 0.0]);
        for &d in &[1e-6f32, 1e-4, 1e-3, -1e-6, -1e-4, -1e-3] {
            let jd = check_at(&b, x, [a, d], C, "tiny delta");
            // Derivative continuity: against δ = 0 and against a slightly larger |δ|.
            let j2 = check_at(&b, x, [a, 2.0 * d + d.signum() * 1e-3], C, "larger delta");
            assert!(
                max_diff(&jd, &j0) <= LIP * d.abs() as f64 + ATOL,
                "J jumps at delta {d}"
            );
            assert!(
                max_diff(&jd, &j2) <= LIP * (d.abs() + 1e-3) as f64 + ATOL,
                "J vs larger delta {d}"
            );
            // Value continuity: f(δ) ≈ f(0) + J(0)·δ to second order.
            let fd = b.step(&x, &[a, d]);
            for i in 0..4 {
                let lin = f0[i] as f64 + j0[i][5] * d as f64;
                let err = (fd[i] as f64 - lin).abs();
                assert!(
                    err <= LIP * (d as f64).powi(2) + 4e-6 * (1.0 + lin.abs()),
                    "value at delta {d}, out {i}: {err}"
                );
            }
        }
    }
}

#[test]
fn sinc_series_switch_is_smooth() {
    // TWISTY, V = 1, a = 0 → S = 1; |Δψ/2| = 1 (the switch) when sin β = 2·l_r·1/S = 0.6.
    let b = TWISTY;
    let k = (b.l_r / (b.l_r + b.l_f)) as f64;
    let delta_star = ((0.6f64.asin()).tan() / k).atan() as f32;
    let x = [0.0, 0.0, 0.0, 1.0];
    let half = |d: f32| b.step(&x, &[0.0, d])[2] as f64 / 2.0;
    let mut below = delta_star;
    while half(below) >= 1.0 {
        below = f32::from_bits(below.to_bits() - 1);
    }
    let mut above = delta_star;
    while half(above) < 1.0 {
        above = f32::from_bits(above.to_bits() + 1);
    }
    assert!(above > below && (above - below) < 1e-5);
    let jb = check_at(&b, x, [0.0, below], C, "below sinc switch");
    let ja = check_at(&b, x, [0.0, above], C, "above sinc switch");
    assert!(
        max_diff(&jb, &ja) <= 1e-5,
        "derivative jumps at the sinc switch: {}",
        max_diff(&jb, &ja)
    );
    let (fb, fa) = (b.step(&x, &[0.0, below]), b.step(&x, &[0.0, above]));
    for i in 0..4 {
        let gap = (fa[i] - fb[i]) as f64 - ja[i][5] * (above - below) as f64;
        assert!(
            gap.abs() <= 1e-6,
            "value jumps at the sinc switch, out {i}: {gap}"
        );
    }
    for d in [delta_star - 1e-3, delta_star + 1e-3, -delta_star] {
        check_at(&b, x, [0.5, d], C, "near sinc switch");
    }
}

#[test]
fn saturation_reached_inside_the_step() {
    let b = Bicycle::PAPER;
    for &(v, a) in &[
        (4.5f32, 2.0f32),
        (4.9, 3.0),
        (4.0, 2.5),
        (0.5, -2.0),
        (0.1, -3.0),
        (1.0, -2.5),
    ] {
        let j = check_at(&b, [0.5, 0.5, 0.7, v], [a, 0.2], C, "saturating");
        assert_eq!(j[3][3], 0.0, "dV'/dV once saturated");
        assert_eq!(j[3][4], 0.0, "dV'/da once saturated");
    }
}

#[test]
fn speed_exactly_at_a_limit() {
    let b = Bicycle::PAPER;
    let (f, bk) = (Side::Forward, Side::Backward);
    let x0 = |v: f32| [2.0, 3.0, -0.4, v];
    // V = 0: differences only towards V > 0 (inside the valid set).
    check_at(&b, x0(0.0), [1.5, 0.1], with(C, 3, f), "V = 0, a > 0");
    check_at(&b, x0(0.0), [-1.5, 0.1], with(C, 3, f), "V = 0, a < 0");
    check_at(
        &b,
        x0(0.0),
        [0.0, 0.1],
        with(with(C, 3, f), 4, f),
        "V = 0, a = 0",
    );
    // V = V_max: only towards V < V_max.
    check_at(&b, x0(5.0), [1.5, -0.2], with(C, 3, bk), "V = Vmax, a > 0");
    check_at(&b, x0(5.0), [-1.5, -0.2], with(C, 3, bk), "V = Vmax, a < 0");
    check_at(
        &b,
        x0(5.0),
        [0.0, -0.2],
        with(with(C, 3, bk), 4, bk),
        "V = Vmax, a = 0",
    );
    // V + aΔt exactly on a limit: the unsaturated side.
    check_at(
        &b,
        x0(3.5),
        [3.0, 0.3],
        with(with(C, 3, bk), 4, bk),
        "V + a dt = Vmax",
    );
    check_at(
        &b,
        x0(1.5),
        [-3.0, 0.3],
        with(with(C, 3, f), 4, f),
        "V + a dt = 0",
    );
    // V outside the valid set is projected: no sensitivity to V.
    for v in [-0.5f32, 5.5] {
        let (dx, _) = b.step_vjp(&x0(v), &[1.0, 0.1], &[1.0, 1.0, 1.0, 1.0]);
        assert_eq!(dx[3], 0.0);
    }
}

#[test]
fn zero_acceleration_inside() {
    let b = Bicycle::PAPER;
    for v in [0.3f32, 2.5, 4.7] {
        let j = check_at(&b, [0.0, 0.0, 2.0, v], [0.0, -0.3], C, "a = 0");
        assert!((j[3][4] - b.dt as f64).abs() < 1e-7);
    }
}

#[test]
fn actuate_vjp_inside_outside_and_on_the_box() {
    let b = Bicycle::PAPER;
    let (lo, hi) = b.control_bounds();
    let g = [0.7f32, -1.3];
    let fd = |u: [f32; 2], w: [f32; 2], k: usize, side: f64| -> f64 {
        let at = |t: f64| {
            let mut uu = [u[0] as f64, u[1] as f64];
            uu[k] += t * H;
            let uu = [uu[0] as f32, uu[1] as f32];
            let y = b.actuate(&uu, &w);
            g[0] as f64 * y[0] as f64 + g[1] as f64 * y[1] as f64
        };
        // Steps of 1e-3 on f32 inputs: the map is piecewise linear, so this is exact enough.
        let s = 1e3;
        if side == 0.0 {
            (at(s) - at(-s)) / (2.0 * s * H)
        } else {
            side * (at(side * s) - at(0.0)) / (s * H)
        }
    };
    let w = [0.25f32, -0.125];
    let on = [hi[0] - w[0], lo[1] - w[1]];
    assert_eq!(
        [on[0] + w[0], on[1] + w[1]],
        [hi[0], lo[1]],
        "test point must sit on the box"
    );
    for (u, sides, want) in [
        ([0.5f32, 0.1], [0.0, 0.0], [g[0], g[1]]), // inside
        ([3.5, 0.1], [0.0, 0.0], [0.0, g[1]]),     // a above
        ([-3.5, -0.5], [0.0, 0.0], [0.0, 0.0]),    // both below
        ([0.0, 0.5], [0.0, 0.0], [g[0], 0.0]),     // δ above
        (on, [-1.0, 1.0], [g[0], g[1]]),           // exactly on the bounds
    ] {
        let got = b.actuate_vjp(&u, &w, &g);
        assert_eq!(got, want, "u {u:?}");
        for k in 0..2 {
            let f = fd(u, w, k, sides[k]);
            assert!(
                (got[k] as f64 - f).abs() <= 1e-2,
                "u {u:?} k {k}: {} vs FD {f}",
                got[k]
            );
        }
    }
    // The clamp itself: disturbance added first, then clipped.
    assert_eq!(b.actuate(&[2.99, 0.0], &[0.05, 0.0]), [3.0, 0.0]);
    assert_eq!(b.actuate(&[3.25, 0.3], &[-0.5, 0.05]), [2.75, 0.344]);
}
