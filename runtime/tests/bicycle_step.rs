//! `Bicycle::step` is the exact solution of the continuous model over one step: against a fine
//! f64 RK4 integration, against the f64 closed form, on the straight line; finite everywhere;
//! parameter and state checks; serde round trip.

mod bicycle_ref;

use bicycle_ref::{FLOOR, Points, Ref, TWISTY};
use proptest::prelude::*;
use tfstl::dynamics::{Bicycle, Dynamics, ParamError, StateError};

// ---- tolerance table (this file) ----
/// f32 step vs fine RK4 of the ODE (f64), per component: |Δ| ≤ TOL_RK4·(1 + |x|). Measured:
/// RK4 and the f64 closed form agree to ~5e-8; the f32 step is within ~5e-7 relative of both.
const TOL_RK4: f64 = 1e-5;
/// f32 step vs the f64 closed form.
const TOL_CLOSED: f64 = 2e-6;
/// Straight line: displacement vs S.
const TOL_LINE: f64 = 2e-6;
/// RK4 sub-steps per control step.
const RK4_SUBSTEPS: usize = 4000;

fn widen(x: [f32; 4]) -> [f64; 4] {
    x.map(|v| v as f64)
}

fn rel_close(got: [f32; 4], want: [f64; 4], tol: f64) -> bool {
    (0..4).all(|i| (got[i] as f64 - want[i]).abs() <= tol * (1.0 + want[i].abs()))
}

fn random_state(p: &mut Points, b: &Bicycle) -> ([f32; 4], [f32; 2]) {
    let x = [
        p.range(-20.0, 20.0) as f32,
        p.range(-20.0, 20.0) as f32,
        p.range(-3.2, 3.2) as f32,
        p.range(b.v_min as f64, b.v_max as f64) as f32,
    ];
    let u = [
        p.range(b.u_min[0] as f64, b.u_max[0] as f64) as f32,
        p.range(b.u_min[1] as f64, b.u_max[1] as f64) as f32,
    ];
    (x, u)
}

#[test]
fn step_matches_rk4_of_the_ode() {
    for (b, seed) in [(Bicycle::PAPER, 10u64), (TWISTY, 11), (FLOOR, 12)] {
        let r = Ref::of(&b);
        let mut p = Points(seed);
        let mut saturated = 0;
        for _ in 0..200 {
            let (x, u) = random_state(&mut p, &b);
            let want = r.rk4(widen(x), [u[0] as f64, u[1] as f64], RK4_SUBSTEPS);
            let got = b.step(&x, &u);
            assert!(
                rel_close(got, want, TOL_RK4),
                "{b:?}\n x {x:?} u {u:?}\n got {got:?}\n rk4 {want:?}"
            );
            let v_end = x[3] + u[0] * b.dt;
            saturated += usize::from(v_end > b.v_max || v_end < b.v_min);
        }
        assert!(saturated > 20, "too few saturating samples ({saturated})");
    }
}

#[test]
fn step_matches_rk4_on_the_edge_cases() {
    let b = Bicycle::PAPER;
    let r = Ref::of(&b);
    for (v, a, d) in [
        (0.0f32, 0.0f32, 0.2f32),
        (0.0, 2.0, -0.344),
        (0.0, -2.0, 0.1),
        (5.0, 0.0, 0.344),
        (5.0, 3.0, -0.1),
        (5.0, -3.0, 0.0),
        (4.6, 3.0, 0.3),
        (0.4, -3.0, -0.3),
        (3.5, 3.0, 0.0),
        (2.0, 1.0, 1e-6),
        (2.0, 1.0, -1e-4),
    ] {
        let x = [1.0, 2.0, 0.8, v];
        let want = r.rk4(widen(x), [a as f64, d as f64], RK4_SUBSTEPS);
        assert!(
            rel_close(b.step(&x, &[a, d]), want, TOL_RK4),
            "v {v} a {a} d {d}"
        );
    }
}

#[test]
fn step_matches_the_f64_closed_form() {
    for (b, seed) in [(Bicycle::PAPER, 20u64), (TWISTY, 21), (FLOOR, 22)] {
        let r = Ref::of(&b);
        let mut p = Points(seed);
        for _ in 0..5000 {
            let (x, u) = random_state(&mut p, &b);
            let want = r.step(widen(x), [u[0] as f64, u[1] as f64]);
            let got = b.step(&x, &u);
            assert!(
                rel_close(got, want, TOL_CLOSED),
                "x {x:?} u {u:?} got {got:?} want {want:?}"
            );
        }
    }
}

/// Steering past a right angle: the step is that of β = atan(k tan δ), π-periodic in δ.
#[test]
fn step_beyond_a_right_angle_matches_the_closed_form() {
    for (b, seed) in [(Bicycle::PAPER, 23u64), (TWISTY, 24)] {
        let r = Ref::of(&b);
        let mut p = Points(seed);
        let half_pi = std::f64::consts::FRAC_PI_2;
        for i in 0..2000 {
            let (x, u) = random_state(&mut p, &b);
            let d = p.range(half_pi + 1e-3, std::f64::consts::PI);
            let u = [u[0], if i % 2 == 0 { d } else { -d } as f32];
            let want = r.step(widen(x), [u[0] as f64, u[1] as f64]);
            let got = b.step(&x, &u);
            assert!(
                rel_close(got, want, TOL_CLOSED),
                "x {x:?} u {u:?} got {got:?} want {want:?}"
            );
        }
    }
}

/// The speed floor: a braking step reaches `v_min > 0` and then keeps it.
#[test]
fn distance_with_a_speed_floor() {
    let b = FLOOR;
    let r = Ref::of(&b);
    // 2 m/s − 3 m/s² reaches 1 m/s at τ = 1/3 s: (1/3)·1.5 + (1/6)·1 = 2/3 m.
    assert!((b.distance(2.0, -3.0) as f64 - 2.0 / 3.0).abs() < 1e-6);
    assert_eq!(b.step(&[0.0, 0.0, 0.0, 2.0], &[-3.0, 0.0])[3], 1.0);
    let mut p = Points(31);
    let mut floored = 0;
    for _ in 0..2000 {
        let (v, a) = (p.range(0.0, 5.0) as f32, p.range(-4.0, 4.0) as f32);
        let want = r.distance(v as f64, a as f64);
        assert!((b.distance(v, a) as f64 - want).abs() < 1e-6, "v {v} a {a}");
        floored += usize::from(v.clamp(1.0, 4.0) + a * b.dt < 1.0);
    }
    assert!(floored > 100, "{floored}");
}

#[test]
fn distance_is_the_saturated_integral() {
    let b = Bicycle::PAPER;
    let r = Ref::of(&b);
    for (v, a, s) in [
        (2.0f32, 0.0f32, 1.0f64),
        (0.0, 2.0, 0.25),
        (5.0, 1.0, 2.5),
        (0.0, -1.0, 0.0),
    ] {
        assert!((b.distance(v, a) as f64 - s).abs() < 1e-7, "v {v} a {a}");
    }
    // 4.5 m/s + 2 m/s² reaches 5 m/s at τ = 0.25 s: 0.25·4.75 + 0.25·5 = 2.4375 m.
    assert!((b.distance(4.5, 2.0) as f64 - 2.4375).abs() < 1e-6);
    // 1 m/s − 3 m/s² stops at τ = 1/3 s: 1/6 m.
    assert!((b.distance(1.0, -3.0) as f64 - 1.0 / 6.0).abs() < 1e-6);
    let mut p = Points(30);
    for _ in 0..2000 {
        let (v, a) = (p.range(-1.0, 6.0) as f32, p.range(-4.0, 4.0) as f32);
        let want = r.distance(v as f64, a as f64);
        assert!((b.distance(v, a) as f64 - want).abs() < 1e-6, "v {v} a {a}");
    }
}

#[test]
fn straight_line_moves_exactly_s() {
    let b = Bicycle::PAPER;
    let mut p = Points(40);
    for _ in 0..500 {
        let (x, u) = random_state(&mut p, &b);
        let u = [u[0], 0.0];
        let y = b.step(&x, &u);
        let s = b.distance(x[3], u[0]) as f64;
        let (dx, dy) = (y[0] as f64 - x[0] as f64, y[1] as f64 - x[1] as f64);
        let psi = x[2] as f64;
        assert_eq!(y[2], x[2], "heading must not change");
        assert!((dx - s * psi.cos()).abs() <= TOL_LINE * (1.0 + x[0].abs() as f64));
        assert!((dy - s * psi.sin()).abs() <= TOL_LINE * (1.0 + x[1].abs() as f64));
    }
    // The reference code's small-β branch left the car standing; here it drives.
    for d in [0.0f32, 1e-6, -1e-5, 1e-3] {
        let y = b.step(&[0.0, 0.0, 0.0, 2.0], &[0.0, d]);
        assert!(
            (y[0] as f64 - 1.0).abs() < 1e-6,
            "delta {d}: moved {}",
            y[0]
        );
    }
}

#[test]
fn check_state_accepts_the_valid_set_and_names_the_bad_component() {
    let b = Bicycle::PAPER;
    assert_eq!(b.check_state(&[1.0, -3.0, 10.0, 0.0]), Ok(()));
    assert_eq!(b.check_state(&[1.0, -3.0, -10.0, 5.0]), Ok(()));
    assert_eq!(
        b.check_state(&[0.0, 0.0, 0.0, 5.0 + 0.5 * Bicycle::V_TOL]),
        Ok(())
    );
    assert_eq!(
        b.check_state(&[0.0, 0.0, 0.0, -0.5 * Bicycle::V_TOL]),
        Ok(())
    );
    assert_eq!(
        b.check_state(&[0.0, f32::NAN, 0.0, 1.0]),
        Err(StateError::NotFinite { index: 1 })
    );
    assert_eq!(
        b.check_state(&[0.0, 0.0, f32::INFINITY, 1.0]),
        Err(StateError::NotFinite { index: 2 })
    );
    assert_eq!(
        b.check_state(&[0.0, 0.0, 0.0, f32::NAN]),
        Err(StateError::NotFinite { index: 3 })
    );
    assert!(matches!(
        b.check_state(&[0.0, 0.0, 0.0, 5.01]),
        Err(StateError::AboveMax { index: 3, .. })
    ));
    assert!(matches!(
        b.check_state(&[0.0, 0.0, 0.0, -0.01]),
        Err(StateError::BelowMin { index: 3, .. })
    ));
    let msg = format!("{}", b.check_state(&[0.0, 0.0, 0.0, 6.0]).unwrap_err());
    assert!(msg.contains("state[3]") && msg.contains('6'), "{msg}");
}

/// Every component is bounded: `x`, `y` and `ψ` by [`Bicycle::LIMIT`], limits included.
#[test]
fn check_state_bounds_position_and_heading() {
    let b = Bicycle::PAPER;
    let lim = Bicycle::LIMIT;
    let past = f32::from_bits(lim.to_bits() + 1);
    for index in 0..3 {
        let mut x = [1.0, -3.0, 0.5, 2.0];
        for v in [lim, -lim] {
            x[index] = v;
            assert_eq!(b.check_state(&x), Ok(()), "{x:?}");
        }
        for value in [past, 3e38] {
            x[index] = value;
            assert_eq!(
                b.check_state(&x),
                Err(StateError::AboveMax {
                    index,
                    value,
                    max: lim
                })
            );
            x[index] = -value;
            assert_eq!(
                b.check_state(&x),
                Err(StateError::BelowMin {
                    index,
                    value: -value,
                    min: -lim
                })
            );
        }
    }
}

#[test]
fn check_validates_parameters() {
    assert_eq!(Bicycle::PAPER.check(), Ok(()));
    assert_eq!(TWISTY.check(), Ok(()));
    let p = Bicycle::PAPER;
    let cases = [
        (
            Bicycle { l_r: f32::NAN, ..p },
            ParamError::NotFinite { field: "l_r" },
        ),
        (
            Bicycle {
                disturbance_std: [0.05, f32::INFINITY],
                ..p
            },
            ParamError::NotFinite { field: "delta_std" },
        ),
        (
            Bicycle { l_f: 0.0, ..p },
            ParamError::NotPositive { field: "l_f" },
        ),
        (
            Bicycle { dt: -0.5, ..p },
            ParamError::NotPositive { field: "dt" },
        ),
        (
            Bicycle { v_min: 6.0, ..p },
            ParamError::EmptyRange { field: "v" },
        ),
        (
            Bicycle {
                u_min: [4.0, -0.3],
                ..p
            },
            ParamError::EmptyRange { field: "a" },
        ),
        (
            Bicycle {
                u_max: [3.0, 1.6],
                ..p
            },
            ParamError::OutOfDomain { field: "delta" },
        ),
        (
            Bicycle {
                disturbance_std: [-0.1, 0.02],
                ..p
            },
            ParamError::NegativeStd { field: "a_std" },
        ),
        // Beyond the supported magnitudes: a control box of ±3e38 has an infinite width.
        (
            Bicycle {
                u_min: [-3e38, -0.3],
                u_max: [3e38, 0.3],
                ..p
            },
            ParamError::OutOfDomain { field: "a_min" },
        ),
        (
            Bicycle {
                u_max: [2e6, 0.3],
                ..p
            },
            ParamError::OutOfDomain { field: "a_max" },
        ),
        (
            Bicycle { v_max: 1.5e6, ..p },
            ParamError::OutOfDomain { field: "v_max" },
        ),
        (
            Bicycle {
                disturbance_std: [0.05, 1e7],
                ..p
            },
            ParamError::OutOfDomain { field: "delta_std" },
        ),
        (
            Bicycle { l_r: 1e7, ..p },
            ParamError::OutOfDomain { field: "l_r" },
        ),
        (
            Bicycle { l_f: 1e-7, ..p },
            ParamError::OutOfDomain { field: "l_f" },
        ),
        (
            Bicycle { dt: 1e-38, ..p },
            ParamError::OutOfDomain { field: "dt" },
        ),
    ];
    for (b, e) in cases {
        assert_eq!(b.check(), Err(e), "{b:?}");
    }
    // The limits themselves are inside.
    let edge = Bicycle {
        l_r: Bicycle::MIN_LENGTH,
        l_f: Bicycle::LIMIT,
        dt: Bicycle::MIN_LENGTH,
        v_min: -Bicycle::LIMIT,
        v_max: Bicycle::LIMIT,
        u_min: [-Bicycle::LIMIT, -0.3],
        u_max: [Bicycle::LIMIT, 0.3],
        disturbance_std: [Bicycle::LIMIT, 0.0],
    };
    assert_eq!(edge.check(), Ok(()));
}

#[test]
fn paper_parameters_and_trait_accessors() {
    let b = Bicycle::PAPER;
    assert_eq!(
        (b.l_r, b.l_f, b.dt, b.v_min, b.v_max),
        (0.7, 0.5, 0.5, 0.0, 5.0)
    );
    assert_eq!(Dynamics::dt(&b), 0.5);
    assert_eq!(b.control_bounds(), ([-3.0, -0.344], [3.0, 0.344]));
    assert_eq!(b.disturbance_std(), [0.05, 0.02]);
}

#[test]
fn serde_round_trip() {
    let mut buf = [0u8; 64];
    let bytes = postcard::to_slice(&TWISTY, &mut buf).unwrap();
    let back: Bicycle = postcard::from_bytes(bytes).unwrap();
    assert_eq!(back, TWISTY);
}

fn finite_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        proptest::num::f32::NORMAL | proptest::num::f32::SUBNORMAL | proptest::num::f32::ZERO,
        -10.0f32..10.0,
        Just(0.0f32),
        Just(5.0f32),
        Just(f32::MAX),
        Just(f32::MIN),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(4000))]

    #[test]
    fn finite_in_finite_out(
        x in proptest::array::uniform4(finite_f32()),
        u in proptest::array::uniform2(finite_f32()),
        w in proptest::array::uniform2(finite_f32()),
        g in proptest::array::uniform4(-1e3f32..1e3),
        twisty in any::<bool>(),
    ) {
        let b = if twisty { TWISTY } else { Bicycle::PAPER };
        let y = b.step(&x, &u);
        prop_assert!(y.iter().all(|v| v.is_finite()), "step {x:?} {u:?} -> {y:?}");
        let (dx, du) = b.step_vjp(&x, &u, &g);
        prop_assert!(dx.iter().chain(&du).all(|v| v.is_finite()), "vjp {x:?} {u:?} -> {dx:?} {du:?}");
        prop_assert!(y[3] >= b.v_min && y[3] <= b.v_max);
        // Disturbance well inside f32 range so u + w itself stays finite.
        let w = w.map(|v| if v.abs() > 1e30 { 0.0 } else { v });
        let u = u.map(|v| if v.abs() > 1e30 { 0.0 } else { v });
        let a = b.actuate(&u, &w);
        prop_assert!(a[0] >= b.u_min[0] && a[0] <= b.u_max[0] && a[1] >= b.u_min[1] && a[1] <= b.u_max[1]);
        let da = b.actuate_vjp(&u, &w, &[1.0, 1.0]);
        prop_assert!(da.iter().all(|v| *v == 0.0 || *v == 1.0));
    }
}

/// A value in `[lo, hi]`: either end, or uniform in log scale or linearly in between.
fn within(lo: f32, hi: f32) -> impl Strategy<Value = f32> {
    prop_oneof![
        Just(lo),
        Just(hi),
        lo..=hi,
        (0.0f32..1.0).prop_map(move |t| {
            if lo > 0.0 {
                lo * (hi / lo).powf(t)
            } else {
                lo + (hi - lo) * t
            }
        })
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(4000))]

    /// The limits of `Bicycle::check` and `check_state` are where a step and its VJP stay
    /// finite: any accepted parameters, any accepted state, any control in the box.
    #[test]
    fn accepted_parameters_and_states_step_finitely(
        l_r in within(Bicycle::MIN_LENGTH, Bicycle::LIMIT),
        l_f in within(Bicycle::MIN_LENGTH, Bicycle::LIMIT),
        dt in within(Bicycle::MIN_LENGTH, Bicycle::LIMIT),
        v in proptest::array::uniform2(within(-Bicycle::LIMIT, Bicycle::LIMIT)),
        a in proptest::array::uniform2(within(-Bicycle::LIMIT, Bicycle::LIMIT)),
        d in proptest::array::uniform2(-1.57f32..1.57),
        pos in proptest::array::uniform3(within(-Bicycle::LIMIT, Bicycle::LIMIT)),
        tv in 0.0f32..=1.0,
        tu in proptest::array::uniform2(0.0f32..=1.0),
        g in proptest::array::uniform4(-1e3f32..1e3),
    ) {
        let order = |p: [f32; 2]| if p[0] <= p[1] { p } else { [p[1], p[0]] };
        let (v, a, d) = (order(v), order(a), order(d));
        let b = Bicycle {
            l_r,
            l_f,
            dt,
            v_min: v[0],
            v_max: v[1],
            u_min: [a[0], d[0]],
            u_max: [a[1], d[1]],
            disturbance_std: [0.05, 0.02],
        };
        prop_assert_eq!(b.check(), Ok(()));
        let x = [pos[0], pos[1], pos[2], v[0] + tv * (v[1] - v[0])];
        prop_assume!(b.check_state(&x).is_ok());
        let u = [a[0] + tu[0] * (a[1] - a[0]), d[0] + tu[1] * (d[1] - d[0])];
        let y = b.step(&x, &u);
        prop_assert!(y.iter().all(|v| v.is_finite()), "step {b:?} {x:?} {u:?} -> {y:?}");
        let (dx, du) = b.step_vjp(&x, &u, &g);
        prop_assert!(dx.iter().chain(&du).all(|v| v.is_finite()), "vjp {x:?} {u:?} -> {dx:?} {du:?}");
    }
}
