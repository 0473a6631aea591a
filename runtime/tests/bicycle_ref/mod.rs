//! An f64 reference of the kinematic bicycle step, written independently of the runtime:
//! the distance by exact trapezoids between the saturation breakpoints, the slip angle by
//! `atan(k tan δ)`, the arc by the chord formula with a plain `sin h / h`.
#![allow(dead_code)]

use tfstl::dynamics::Bicycle;

/// Bicycle parameters in f64.
#[derive(Clone, Copy, Debug)]
pub struct Ref {
    pub l_r: f64,
    pub l_f: f64,
    pub dt: f64,
    pub lo: f64,
    pub hi: f64,
}

impl Ref {
    pub fn of(b: &Bicycle) -> Self {
        Ref {
            l_r: b.l_r as f64,
            l_f: b.l_f as f64,
            dt: b.dt as f64,
            lo: b.v_min as f64,
            hi: b.v_max as f64,
        }
    }

    fn clip(&self, v: f64) -> f64 {
        v.clamp(self.lo, self.hi)
    }

    /// `∫₀^Δt clip(v₀ + aτ) dτ` with `v₀ = clip(v)`: the integrand is linear between the
    /// times it crosses a limit, so trapezoids over those pieces are exact.
    pub fn distance(&self, v: f64, a: f64) -> f64 {
        let v0 = self.clip(v);
        let mut knots = vec![0.0, self.dt];
        if a != 0.0 {
            for lim in [self.lo, self.hi] {
                let t = (lim - v0) / a;
                if t > 0.0 && t < self.dt {
                    knots.push(t);
                }
            }
        }
        knots.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let speed = |t: f64| self.clip(v0 + a * t);
        knots
            .windows(2)
            .map(|w| 0.5 * (speed(w[0]) + speed(w[1])) * (w[1] - w[0]))
            .sum()
    }

    pub fn beta(&self, delta: f64) -> f64 {
        (self.l_r / (self.l_r + self.l_f) * delta.tan()).atan()
    }

    pub fn step(&self, x: [f64; 4], u: [f64; 2]) -> [f64; 4] {
        let s = self.distance(x[3], u[0]);
        let beta = self.beta(u[1]);
        let dpsi = s * beta.sin() / self.l_r;
        let h = 0.5 * dpsi;
        let sinc = if h == 0.0 { 1.0 } else { h.sin() / h };
        let th = x[2] + beta + h;
        [
            x[0] + s * sinc * th.cos(),
            x[1] + s * sinc * th.sin(),
            x[2] + dpsi,
            self.clip(self.clip(x[3]) + u[0] * self.dt),
        ]
    }

    /// The six inputs `[x, y, ψ, V, a, δ]` as one vector.
    pub fn step6(&self, z: [f64; 6]) -> [f64; 4] {
        self.step([z[0], z[1], z[2], z[3]], [z[4], z[5]])
    }

    /// Continuous model `ẋ = V cos(ψ+β)`, `ẏ = V sin(ψ+β)`, `ψ̇ = V sin β / l_r`, `V̇ = a`
    /// saturated to `[lo, hi]`, integrated by classical RK4 with `n` sub-steps. Under constant
    /// `a` the saturated speed is `clip(W)` of the unsaturated ramp `Ẇ = a` (monotone from a
    /// valid start), so the integrator carries `W` and the position rates read `clip(W)` —
    /// this keeps the RK4 stages consistent at the moment the limit is hit.
    pub fn rk4(&self, x: [f64; 4], u: [f64; 2], n: usize) -> [f64; 4] {
        let beta = self.beta(u[1]);
        let a = u[0];
        let f = |s: [f64; 4]| -> [f64; 4] {
            let v = self.clip(s[3]);
            [
                v * (s[2] + beta).cos(),
                v * (s[2] + beta).sin(),
                v * beta.sin() / self.l_r,
                a,
            ]
        };
        let h = self.dt / n as f64;
        let mut s = x;
        s[3] = self.clip(s[3]);
        let add = |s: [f64; 4], k: [f64; 4], c: f64| -> [f64; 4] {
            core::array::from_fn(|i| s[i] + c * k[i])
        };
        for _ in 0..n {
            let k1 = f(s);
            let k2 = f(add(s, k1, 0.5 * h));
            let k3 = f(add(s, k2, 0.5 * h));
            let k4 = f(add(s, k3, h));
            s = core::array::from_fn(|i| {
                s[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            });
        }
        s[3] = self.clip(s[3]);
        s
    }
}

/// A bicycle with short wheelbase, long step and wide steering, so arcs reach |Δψ/2| > 1
/// (the sinc series/closed-form switch) — the paper's parameters never get there.
pub const TWISTY: Bicycle = Bicycle {
    l_r: 0.3,
    l_f: 0.3,
    dt: 1.0,
    v_min: 0.0,
    v_max: 5.0,
    u_min: [-3.0, -1.2],
    u_max: [3.0, 1.2],
    disturbance_std: [0.05, 0.02],
};

/// A bicycle with a speed floor above zero (`v_min = 1`), so the lower saturation's
/// distance `v_min·τ'` (the time after reaching the floor) is not zero; both other plants have
/// `v_min = 0`.
pub const FLOOR: Bicycle = Bicycle {
    v_min: 1.0,
    v_max: 4.0,
    ..Bicycle::PAPER
};

/// Tiny deterministic generator for test points (SplitMix64 → f64 in [0, 1)).
pub struct Points(pub u64);

impl Points {
    pub fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
}
