//! The kinematic bicycle of the paper's case study, integrated exactly over one
//! step with the controls held constant.

use super::{Dynamics, ParamError, StateError, clamp};
use libm::{atan2f, sincosf, sqrtf};
use serde::{Deserialize, Serialize};

/// Kinematic bicycle, state `[x, y, ψ, V]` (m, m, rad, m/s), control `[a, δ]` (m/s², rad).
///
/// One step holds `a` and `δ` constant over Δt and integrates the continuous model
/// `ẋ = V cos(ψ+β)`, `ẏ = V sin(ψ+β)`, `ψ̇ = V sin β / l_r`, `V̇ = a` (saturated to
/// `[v_min, v_max]`) **exactly**:
///
/// * `β = atan(l_r/(l_r+l_f) · tan δ)` (slip angle, constant over the step);
/// * `S = ∫₀^Δt clip(V + aτ, v_min, v_max) dτ` (distance; piecewise when the speed saturates);
/// * `Δψ = S sin β / l_r`; the car moves along a circular arc of length `S`, written as
///   `Δx = S·sinc(Δψ/2)·cos(ψ + β + Δψ/2)`, `Δy = S·sinc(Δψ/2)·sin(ψ + β + Δψ/2)` — smooth in
///   β and exactly the straight line at β = 0;
/// * `V' = clip(V + aΔt, v_min, v_max)`.
///
/// A state whose `V` lies outside `[v_min, v_max]` is first projected onto it (derivative 0
/// with respect to `V` there); [`Dynamics::check_state`] rejects such states beyond
/// [`Bicycle::V_TOL`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bicycle {
    /// Distance from the rear axle to the centre of mass (m).
    pub l_r: f32,
    /// Distance from the front axle to the centre of mass (m).
    pub l_f: f32,
    /// Sampling period Δt (s).
    pub dt: f32,
    /// Lowest speed (m/s).
    pub v_min: f32,
    /// Highest speed (m/s).
    pub v_max: f32,
    /// Lower control bounds `[a_min, δ_min]`.
    pub u_min: [f32; 2],
    /// Upper control bounds `[a_max, δ_max]`.
    pub u_max: [f32; 2],
    /// Standard deviation of the disturbance added to `[a, δ]` before clamping.
    pub disturbance_std: [f32; 2],
}

/// Below this |z| sinc and its derivative use their Taylor series (the closed form of sinc′
/// cancels near 0: ~1e-6 relative error at |z| = 0.5, ~2e-7 at 1). Both forms agree to a few
/// ulp at the switch.
const SINC_SERIES_BELOW: f32 = 1.0;

/// sinc z = Σ (−1)ⁿ z²ⁿ/(2n+1)!, n ≤ 5 (next term < 2e-10 at |z| = 1): ratios of successive
/// coefficients, 1/((2n)(2n+1)).
const SINC_SERIES: [f32; 5] = [1.0 / 6.0, 1.0 / 20.0, 1.0 / 42.0, 1.0 / 72.0, 1.0 / 110.0];

/// sinc′ z = −z/3 · Σ ratios 1/(2(n−1)(2n+1)), n = 2..=6 (next term < 2e-11 at |z| = 1).
const DSINC_SERIES: [f32; 5] = [1.0 / 10.0, 1.0 / 28.0, 1.0 / 54.0, 1.0 / 88.0, 1.0 / 130.0];

/// `1 − z²c₀(1 − z²c₁(1 − …))`, innermost first (a fixed order).
#[inline]
fn alternating(z2: f32, c: &[f32; 5]) -> f32 {
    let mut acc = 1.0;
    for &ci in c.iter().rev() {
        acc = 1.0 - z2 * ci * acc;
    }
    acc
}

/// `(sinc z, sinc′ z)` with `sinc z = sin z / z`, stable near 0.
#[inline]
fn sinc_d(z: f32) -> (f32, f32) {
    if z.abs() < SINC_SERIES_BELOW {
        let z2 = z * z;
        (
            alternating(z2, &SINC_SERIES),
            -z * (1.0 / 3.0) * alternating(z2, &DSINC_SERIES),
        )
    } else {
        let (sn, cs) = sincosf(z);
        let s = sn / z;
        (s, (cs - s) / z)
    }
}

/// Everything the step and its VJP need.
struct Fwd {
    /// `V` was inside `[v_min, v_max]` (bounds included): ∂V₀/∂V = 1.
    v0_pass: bool,
    /// `V + aΔt` was inside `[v_min, v_max]` (bounds included): ∂V'/∂(V₀, a) = (1, Δt).
    vn_pass: bool,
    /// Distance travelled and its partials with respect to V₀ and a.
    s: f32,
    ds_dv0: f32,
    ds_da: f32,
    v_next: f32,
    /// Slip angle, its sine and cosine, and dβ/dδ.
    beta_s: f32,
    beta_c: f32,
    dbeta: f32,
    dpsi: f32,
    /// sinc(Δψ/2) and its derivative.
    sc: f32,
    dsc: f32,
    /// `S·sinc(Δψ/2)` (chord length) and cos/sin of the chord direction θ = ψ + β + Δψ/2.
    chord: f32,
    th_c: f32,
    th_s: f32,
}

impl Bicycle {
    /// The paper's parameters: l_r 0.7 m, l_f 0.5 m, Δt 0.5 s, V ∈ [0, 5], a ∈ [−3, 3],
    /// δ ∈ [−0.344, 0.344], disturbance std `[0.05, 0.02]`.
    pub const PAPER: Bicycle = Bicycle {
        l_r: 0.7,
        l_f: 0.5,
        dt: 0.5,
        v_min: 0.0,
        v_max: 5.0,
        u_min: [-3.0, -0.344],
        u_max: [3.0, 0.344],
        disturbance_std: [0.05, 0.02],
    };

    /// Tolerance (m/s, absolute) of [`Dynamics::check_state`] on `V ∈ [v_min, v_max]`: about
    /// 20 ulp at 5 m/s, so measured or converted states that round just past a limit pass.
    pub const V_TOL: f32 = 1e-5;

    /// Largest magnitude of every parameter, and of a state's `x`, `y` and `ψ`
    /// ([`Dynamics::check_state`]): far beyond any vehicle, and small enough that every
    /// intermediate of a step, its VJP and the signals and standardisation downstream stay
    /// finite (a control box of ±3e38 would have an infinite width).
    pub const LIMIT: f32 = 1e6;

    /// Smallest `l_r`, `l_f` and `dt`: the heading change `S sin β / l_r` stays finite.
    pub const MIN_LENGTH: f32 = 1e-6;

    /// Checks the parameters: all finite, of magnitude at most [`Bicycle::LIMIT`]; `l_r`, `l_f`,
    /// `dt` > 0 and at least [`Bicycle::MIN_LENGTH`]; `v_min ≤ v_max`; `u_min ≤ u_max`; steering
    /// bounds inside (−π/2, π/2); standard deviations ≥ 0.
    pub fn check(&self) -> Result<(), ParamError> {
        let named = [
            ("l_r", self.l_r),
            ("l_f", self.l_f),
            ("dt", self.dt),
            ("v_min", self.v_min),
            ("v_max", self.v_max),
            ("a_min", self.u_min[0]),
            ("delta_min", self.u_min[1]),
            ("a_max", self.u_max[0]),
            ("delta_max", self.u_max[1]),
            ("a_std", self.disturbance_std[0]),
            ("delta_std", self.disturbance_std[1]),
        ];
        for (field, v) in named {
            if !v.is_finite() {
                return Err(ParamError::NotFinite { field });
            }
        }
        for (field, v) in named {
            if v.abs() > Self::LIMIT {
                return Err(ParamError::OutOfDomain { field });
            }
        }
        for (field, v) in [("l_r", self.l_r), ("l_f", self.l_f), ("dt", self.dt)] {
            if v <= 0.0 {
                return Err(ParamError::NotPositive { field });
            }
            if v < Self::MIN_LENGTH {
                return Err(ParamError::OutOfDomain { field });
            }
        }
        for (field, lo, hi) in [
            ("v", self.v_min, self.v_max),
            ("a", self.u_min[0], self.u_max[0]),
            ("delta", self.u_min[1], self.u_max[1]),
        ] {
            if lo > hi {
                return Err(ParamError::EmptyRange { field });
            }
        }
        let half_pi = core::f32::consts::FRAC_PI_2;
        if self.u_min[1] <= -half_pi || self.u_max[1] >= half_pi {
            return Err(ParamError::OutOfDomain { field: "delta" });
        }
        for (field, v) in [
            ("a_std", self.disturbance_std[0]),
            ("delta_std", self.disturbance_std[1]),
        ] {
            if v < 0.0 {
                return Err(ParamError::NegativeStd { field });
            }
        }
        Ok(())
    }

    /// Distance `S` travelled in one step from speed `v` under constant acceleration `a`, with
    /// the speed saturating in `[v_min, v_max]` (after projecting `v` onto that range).
    pub fn distance(&self, v: f32, a: f32) -> f32 {
        self.speed(v, a).0
    }

    /// `(S, ∂S/∂V₀, ∂S/∂a, V', v0_pass, vn_pass)`.
    #[inline]
    fn speed(&self, v: f32, a: f32) -> (f32, f32, f32, f32, bool, bool) {
        let (lo, hi, dt) = (self.v_min, self.v_max, self.dt);
        let v0_pass = !(v < lo || v > hi);
        let v0 = clamp(v, lo, hi);
        let v_end = v0 + a * dt;
        if v_end > hi {
            // Reaches v_max at τ = (v_max − V₀)/a ∈ [0, Δt) (so a > 0); then cruises.
            let tau = (hi - v0) / a;
            let s = hi * dt - 0.5 * (hi - v0) * tau;
            (s, tau, 0.5 * tau * tau, hi, v0_pass, false)
        } else if v_end < lo {
            // Reaches v_min at τ = (v_min − V₀)/a ∈ [0, Δt) (so a < 0); then stands.
            let tau = (lo - v0) / a;
            let s = lo * dt - 0.5 * (lo - v0) * tau;
            (s, tau, 0.5 * tau * tau, lo, v0_pass, false)
        } else {
            let s = v0 * dt + 0.5 * a * dt * dt;
            (s, dt, 0.5 * dt * dt, v_end, v0_pass, true)
        }
    }

    #[inline]
    fn forward(&self, x: &[f32; 4], u: &[f32; 2]) -> Fwd {
        let (s, ds_dv0, ds_da, v_next, v0_pass, vn_pass) = self.speed(x[3], u[0]);
        // β = atan(k tan δ) = atan2(k sin δ, cos δ) on |δ| < π/2; the sign flip keeps the
        // π-periodicity of tan outside it. dβ/dδ = k / (cos²δ + k² sin²δ), never singular.
        let k = self.l_r / (self.l_r + self.l_f);
        let (sd, cd) = sincosf(u[1]);
        let (num, den) = if cd < 0.0 {
            (-k * sd, -cd)
        } else {
            (k * sd, cd)
        };
        let r2 = den * den + num * num;
        let r = sqrtf(r2);
        let beta = atan2f(num, den);
        let (beta_s, beta_c) = (num / r, den / r);
        let dbeta = k / r2;
        let dpsi = s * beta_s / self.l_r;
        let half = 0.5 * dpsi;
        let (sc, dsc) = sinc_d(half);
        let (th_s, th_c) = sincosf(x[2] + beta + half);
        Fwd {
            v0_pass,
            vn_pass,
            s,
            ds_dv0,
            ds_da,
            v_next,
            beta_s,
            beta_c,
            dbeta,
            dpsi,
            sc,
            dsc,
            chord: s * sc,
            th_c,
            th_s,
        }
    }
}

impl Dynamics<4, 2> for Bicycle {
    fn dt(&self) -> f32 {
        self.dt
    }

    fn control_bounds(&self) -> ([f32; 2], [f32; 2]) {
        (self.u_min, self.u_max)
    }

    fn disturbance_std(&self) -> [f32; 2] {
        self.disturbance_std
    }

    fn step(&self, x: &[f32; 4], u: &[f32; 2]) -> [f32; 4] {
        let f = self.forward(x, u);
        [
            x[0] + f.chord * f.th_c,
            x[1] + f.chord * f.th_s,
            x[2] + f.dpsi,
            f.v_next,
        ]
    }

    /// Exact derivatives. At a saturation switch (`V + aΔt` exactly at a limit) and for `V`
    /// exactly at a limit, the derivative is the one-sided one from inside `[v_min, v_max]`.
    fn step_vjp(&self, x: &[f32; 4], u: &[f32; 2], dx_next: &[f32; 4]) -> ([f32; 4], [f32; 2]) {
        let f = self.forward(x, u);
        let [gx, gy, gpsi, gv] = *dx_next;
        // Chord length P and direction θ.
        let g_chord = gx * f.th_c + gy * f.th_s;
        let g_th = f.chord * (gy * f.th_c - gx * f.th_s);
        // θ and P both depend on h = Δψ/2.
        let g_half = g_chord * f.s * f.dsc + g_th;
        let g_dpsi = gpsi + 0.5 * g_half;
        let g_s = g_chord * f.sc + g_dpsi * f.beta_s / self.l_r;
        let g_beta = g_th + g_dpsi * f.s * f.beta_c / self.l_r;
        let g_delta = g_beta * f.dbeta;
        let (gv_v0, gv_a) = if f.vn_pass {
            (gv, gv * self.dt)
        } else {
            (0.0, 0.0)
        };
        let g_v0 = g_s * f.ds_dv0 + gv_v0;
        let g_a = g_s * f.ds_da + gv_a;
        let g_v = if f.v0_pass { g_v0 } else { 0.0 };
        ([gx, gy, gpsi + g_th, g_v], [g_a, g_delta])
    }

    /// Every component finite; `x, y, ψ` of magnitude at most [`Bicycle::LIMIT`]; `V` in
    /// `[v_min − V_TOL, v_max + V_TOL]`.
    fn check_state(&self, x: &[f32; 4]) -> Result<(), StateError> {
        for (index, &value) in x.iter().enumerate() {
            if !value.is_finite() {
                return Err(StateError::NotFinite { index });
            }
            if index < 3 && value < -Self::LIMIT {
                return Err(StateError::BelowMin {
                    index,
                    value,
                    min: -Self::LIMIT,
                });
            }
            if index < 3 && value > Self::LIMIT {
                return Err(StateError::AboveMax {
                    index,
                    value,
                    max: Self::LIMIT,
                });
            }
        }
        let value = x[3];
        let min = self.v_min - Self::V_TOL;
        let max = self.v_max + Self::V_TOL;
        if value < min {
            return Err(StateError::BelowMin {
                index: 3,
                value,
                min,
            });
        }
        if value > max {
            return Err(StateError::AboveMax {
                index: 3,
                value,
                max,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::{SINC_SERIES_BELOW, sinc_d};

    /// sinc and sinc′ against f64 closed forms, on both sides of the series switch.
    #[test]
    fn sinc_matches_f64() {
        for i in -4000i32..=4000 {
            let z = i as f32 * 5e-4; // |z| ≤ 2, steps cross ±1
            let (s, d) = sinc_d(z);
            let zz = z as f64;
            let (ws, wd) = if zz == 0.0 {
                (1.0, 0.0)
            } else {
                let s = libm::sin(zz) / zz;
                (s, (libm::cos(zz) - s) / zz)
            };
            assert!((s as f64 - ws).abs() <= 1.2e-7, "sinc({z}) {s} vs {ws}");
            assert!((d as f64 - wd).abs() <= 1.5e-7, "sinc'({z}) {d} vs {wd}");
        }
        let below = f32::from_bits(SINC_SERIES_BELOW.to_bits() - 1);
        let (sb, db) = sinc_d(below);
        let (sa, da) = sinc_d(SINC_SERIES_BELOW);
        assert!(
            (sa - sb).abs() <= 2e-7 && (da - db).abs() <= 3e-7,
            "{sb} {sa} {db} {da}"
        );
    }
}
