//! On-target: the kinematic bicycle — straight line at zero steering, speed clipping, and its
//! VJP against central differences, computed on the M4F.
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use tfstl::dynamics::{Bicycle, Dynamics};
use tfstl::rng::Rng;
use tfstl_firmware::check::Suite;

// Tolerance table: f32 central differences (step H) of the f32 step.
const H: f32 = 1e-3;
const TOL: (f32, f32) = (2e-3, 1e-2);

#[entry]
fn main() -> ! {
    let mut s = Suite::new("dynamics");
    let b = Bicycle::PAPER;
    // Straight line: ψ = π/2, V = 2, a = 0, δ = 0 → y grows by V·Δt = 1, x unchanged.
    let x = [1.0, 2.0, core::f32::consts::FRAC_PI_2, 2.0];
    let n = b.step(&x, &[0.0, 0.0]);
    s.close("straight_y", n[1], 3.0, 1e-6);
    s.close("straight_x", n[0], 1.0, 1e-6);
    s.close("straight_psi", n[2], x[2], 0.0);
    s.close("straight_v", n[3], 2.0, 0.0);
    // Braking from 0.5 m/s at −3 m/s²: stops after 1/6 s, travelling 0.5²/(2·3) = 1/24 m.
    let n = b.step(&[0.0, 0.0, 0.0, 0.5], &[-3.0, 0.0]);
    s.close("brake_stops", n[3], 0.0, 0.0);
    s.close("brake_distance", n[0], 1.0 / 24.0, 1e-6);
    // Speed clipped at V_max = 5.
    let n = b.step(&[0.0, 0.0, 0.0, 4.5], &[3.0, 0.0]);
    s.close("speed_clipped", n[3], 5.0, 0.0);
    s.check(
        "state_check_rejects_nan",
        b.check_state(&[f32::NAN, 0.0, 0.0, 1.0]).is_err(),
    );
    // VJP at random interior points (speed away from the clip kinks).
    let mut rng = Rng::new(99);
    for case in 0..4 {
        let x = [
            rng.uniform_in(-5.0, 5.0),
            rng.uniform_in(-5.0, 5.0),
            rng.uniform_in(-3.0, 3.0),
            rng.uniform_in(1.5, 3.5),
        ];
        let u = [rng.uniform_in(-1.0, 1.0), rng.uniform_in(-0.3, 0.3)];
        let r: [f32; 4] = core::array::from_fn(|_| rng.uniform_in(-1.0, 1.0));
        let loss = |x: &[f32; 4], u: &[f32; 2]| {
            let n = b.step(x, u);
            (0..4).map(|i| r[i] * n[i]).sum::<f32>()
        };
        let (dx, du) = b.step_vjp(&x, &u, &r);
        let names = [
            ["dx_0", "du_0"],
            ["dx_1", "du_1"],
            ["dx_2", "du_2"],
            ["dx_3", "du_3"],
        ];
        s.grad(names[case][0], &dx, H, TOL, |i, d| {
            let mut xx = x;
            xx[i] += d;
            loss(&xx, &u)
        });
        s.grad(names[case][1], &du, H, TOL, |i, d| {
            let mut uu = u;
            uu[i] += d;
            loss(&x, &uu)
        });
    }
    s.finish()
}
