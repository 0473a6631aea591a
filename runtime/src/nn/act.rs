//! Activations (`tanh`, the sigmoid, ReLU) and their VJPs expressed with the activation's
//! output.
//!
//! `tanh` and the sigmoid are evaluated here rather than through `libm`: with only IEEE
//! `+ − × ÷` and integer bit operations (no fused multiply-add, no table, no call), the same
//! bits come out on every target, the host vectorises the loops over a gate vector, and an M4F
//! spends a fraction of `libm`'s instructions per call (`cargo run --release --bin kernels` in
//! `firmware/`). They are the one place the runtime's math does not go through `libm`: what
//! that rule protects — no float method, no platform library, identical bits on x86-64 and
//! thumbv7em — holds for plain arithmetic too. Accuracy (checked in the tests against `f64`
//! over the whole `f32` range): the sigmoid within 2.5 units in the last place, `tanh` within
//! 1.5 units in the last place and 1e-7 absolute (measured: 2.09 ulp; 1.32 ulp, 7.8e-8).

/// `log₂ e`.
const LOG2E: f32 = core::f32::consts::LOG2_E;
/// `1.5 · 2²³`: adding it rounds a float of magnitude below 2²² to an integer (nearest, ties to
/// even) held in the low mantissa bits.
const ROUND: f32 = 12_582_912.0;
/// The bits of [`ROUND`].
const ROUND_BITS: i32 = 0x4B40_0000;
/// `ln 2` split for an exact reduction: the high part has 9 significant bits, so `n · LN2_HI`
/// is exact for `|n| ≤ 128`.
const LN2_HI: f32 = 0.693_359_4;
/// `ln 2 − LN2_HI`.
const LN2_LO: f32 = -2.121_944_4e-4;
/// `(eʳ − 1 − r) / r² ≈ Σ E[k] rᵏ` on `|r| ≤ ln 2 / 2` (weighted least squares on Chebyshev
/// nodes; `eʳ` relative error 3.6e-9 before rounding).
const E: [f32; 5] = [
    0.499_999_88,
    0.166_665_18,
    0.041_669_533,
    0.008_368_919,
    0.001_375_140_9,
];
/// Below this magnitude `tanh` is its odd polynomial [`T`].
const TANH_POLY: f32 = 0.55;
/// `(tanh x − x) / x³ ≈ Σ T[k] x²ᵏ` on `|x| ≤ 0.55` (relative error 1.1e-9 before rounding).
const T: [f32; 5] = [
    -0.333_333_16,
    0.133_325_65,
    -0.053_850_29,
    0.021_064_108,
    -0.006_264_324,
];

/// `eˣ` for `x` clamped to `[−87, 88]` (so the result is a normal float, below 1.7e38): range
/// reduction `x = n ln 2 + r`, a degree-6 polynomial in `r`, and `2ⁿ` built in the exponent
/// bits. NaN in, NaN out.
#[inline]
fn exp_clamped(x: f32) -> f32 {
    // NaN passes through `clamp`.
    let x = x.clamp(-87.0, 88.0);
    let t = x * LOG2E + ROUND;
    let n = t - ROUND;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    let p = E[0] + r * (E[1] + r * (E[2] + r * (E[3] + r * E[4])));
    let er = 1.0 + (r + (r * r) * p);
    // n ∈ [−126, 127]: 2ⁿ is a normal float.
    let n_int = (t.to_bits() as i32).wrapping_sub(ROUND_BITS);
    let scale = f32::from_bits((n_int.wrapping_add(127) << 23) as u32);
    er * scale
}

/// `tanh(x)`: an odd polynomial for `|x| < 0.55`, else `1 − 2 / (e^{2|x|} + 1)` with the
/// sign of `x`; exactly ±1 beyond `|x| ≈ 9`. NaN in, NaN out.
#[inline]
pub fn tanh(x: f32) -> f32 {
    let a = f32::from_bits(x.to_bits() & 0x7FFF_FFFF);
    let t = if a < TANH_POLY {
        let s = a * a;
        let q = T[0] + s * (T[1] + s * (T[2] + s * (T[3] + s * T[4])));
        a + a * (s * q)
    } else {
        1.0 - 2.0 / (exp_clamped(a + a) + 1.0)
    };
    // `t ≥ 0` (or NaN): give it the sign of `x`.
    f32::from_bits(t.to_bits() | (x.to_bits() & 0x8000_0000))
}

/// The logistic sigmoid `1 / (1 + e^{−x})`. The exponential is clamped, so nothing overflows:
/// exactly 1 for large `x`, exactly 0 for `x < −88` (where the true value is below 6.1e-39).
/// NaN in, NaN out.
#[inline]
pub fn sigmoid(x: f32) -> f32 {
    let s = 1.0 / (1.0 + exp_clamped(-x));
    if x < -88.0 { 0.0 } else { s }
}

/// `ReLU(x) = max(x, 0)`, with `+0.0` for `x ≤ 0` and for NaN (the CNN encoder's, after its
/// max-pool).
#[inline]
pub fn relu(x: f32) -> f32 {
    if x > 0.0 { x } else { 0.0 }
}

/// Applies [`relu`] to every element.
#[inline]
pub fn relu_in_place(y: &mut [f32]) {
    for v in y {
        *v = relu(*v);
    }
}

/// Given `y = relu(z)` and the adjoint `dy`, overwrites `dy` with `dz`: `dy` where `y > 0`,
/// else 0, even where `dy` is not finite (`ReLU′(0) = 0`, as in PyTorch).
#[inline]
pub fn relu_vjp_in_place(y: &[f32], dy: &mut [f32]) {
    debug_assert_eq!(y.len(), dy.len());
    for (d, &v) in dy.iter_mut().zip(y) {
        if v <= 0.0 {
            *d = 0.0;
        }
    }
}

/// Derivative of [`relu`] from its output `y`: 1 where `y > 0`, else 0.
#[inline]
pub fn relu_grad_from_output(y: f32) -> f32 {
    if y > 0.0 { 1.0 } else { 0.0 }
}

/// Applies `tanh` to every element.
#[inline]
pub fn tanh_in_place(y: &mut [f32]) {
    for v in y {
        *v = tanh(*v);
    }
}

/// Given `y = tanh(z)` and the adjoint `dy`, overwrites `dy` with `dz = dy · (1 − y²)`.
#[inline]
pub fn tanh_vjp_in_place(y: &[f32], dy: &mut [f32]) {
    debug_assert_eq!(y.len(), dy.len());
    for (d, &v) in dy.iter_mut().zip(y) {
        *d *= 1.0 - v * v;
    }
}

/// Derivative of the sigmoid from its output `s`: `s · (1 − s)`.
#[inline]
pub fn sigmoid_grad_from_output(s: f32) -> f32 {
    s * (1.0 - s)
}

/// Derivative of `tanh` from its output `t`: `1 − t²`.
#[inline]
pub fn tanh_grad_from_output(t: f32) -> f32 {
    1.0 - t * t
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every `step`-th `f32` bit pattern of one sign, plus the neighbourhoods of the branch
    /// points.
    fn sweep(mut f: impl FnMut(f32)) {
        for sign in [0u32, 0x8000_0000] {
            let mut b = 0u32;
            while b < 0x7F80_0000 {
                f(f32::from_bits(b | sign));
                b += 997;
            }
        }
        for c in [0.55f32, 9.0, 44.0, 88.0 / 2.0, 87.0, 88.0] {
            let mut v = c;
            for _ in 0..64 {
                for s in [v, -v] {
                    f(s);
                }
                v = v.next_up();
            }
        }
    }

    fn ulp_err(got: f32, want: f64) -> f64 {
        let w = want as f32;
        let ulp = (w.next_up() - w) as f64;
        (got as f64 - want).abs() / ulp
    }

    #[test]
    fn sigmoid_is_within_2_5_ulp_of_f64() {
        let mut worst = 0.0f64;
        sweep(|x| {
            let want = 1.0 / (1.0 + (-(x as f64)).exp());
            let got = sigmoid(x);
            assert!((0.0..=1.0).contains(&got), "sigmoid({x}) = {got}");
            if want > 1e-37 {
                worst = worst.max(ulp_err(got, want));
            } else {
                assert!(got < 1e-37, "sigmoid({x}) = {got}");
            }
        });
        assert!(worst <= 2.5, "worst {worst} ulp");
    }

    #[test]
    fn tanh_is_close_to_f64() {
        let (mut worst_abs, mut worst_ulp) = (0.0f64, 0.0f64);
        sweep(|x| {
            let want = (x as f64).tanh();
            let got = tanh(x);
            assert!((-1.0..=1.0).contains(&got), "tanh({x}) = {got}");
            assert_eq!(got.is_sign_negative(), x.is_sign_negative(), "tanh({x})");
            worst_abs = worst_abs.max((got as f64 - want).abs());
            worst_ulp = worst_ulp.max(ulp_err(got, want));
        });
        assert!(worst_abs <= 1e-7, "worst {worst_abs} absolute");
        assert!(worst_ulp <= 1.5, "worst {worst_ulp} ulp");
    }

    #[test]
    fn limits_and_non_finite_inputs() {
        assert_eq!(tanh(f32::INFINITY), 1.0);
        assert_eq!(tanh(f32::NEG_INFINITY), -1.0);
        assert_eq!(tanh(20.0), 1.0);
        assert_eq!(tanh(0.0).to_bits(), 0.0f32.to_bits());
        assert_eq!(tanh(-0.0).to_bits(), (-0.0f32).to_bits());
        assert_eq!(tanh(1e-30), 1e-30);
        assert_eq!(sigmoid(f32::INFINITY), 1.0);
        assert_eq!(sigmoid(30.0), 1.0);
        assert_eq!(sigmoid(f32::NEG_INFINITY), 0.0);
        assert_eq!(sigmoid(0.0), 0.5);
        assert!(tanh(f32::NAN).is_nan());
        assert!(sigmoid(f32::NAN).is_nan());
    }

    #[test]
    fn relu_and_its_vjp() {
        let mut y = [-2.0f32, -0.0, 0.0, 1e-30, 3.5, f32::NAN, f32::INFINITY];
        relu_in_place(&mut y);
        assert_eq!(
            y.map(f32::to_bits),
            [0.0f32, 0.0, 0.0, 1e-30, 3.5, 0.0, f32::INFINITY].map(f32::to_bits)
        );
        let mut d = [1.5f32; 7];
        relu_vjp_in_place(&y, &mut d);
        assert_eq!(d, [0.0, 0.0, 0.0, 1.5, 1.5, 0.0, 1.5]);
        let mut d = [f32::NAN; 7];
        relu_vjp_in_place(&y, &mut d);
        assert_eq!(
            d.map(|v| v.is_nan()),
            [false, false, false, true, true, false, true]
        );
        // Central differences away from the kink.
        for x in [-3.0f32, -0.25, 0.25, 2.0] {
            let h = 1e-3;
            let fd = (relu(x + h) - relu(x - h)) / (2.0 * h);
            assert!((fd - relu_grad_from_output(relu(x))).abs() < 1e-3, "at {x}");
        }
    }

    #[test]
    fn monotone_on_a_fine_grid() {
        let (mut s0, mut t0) = (sigmoid(-20.0), tanh(-20.0));
        let mut x = -20.0f32;
        while x < 20.0 {
            x += 1.0 / 1024.0;
            let (s, t) = (sigmoid(x), tanh(x));
            assert!(s >= s0 && t >= t0, "not monotone at {x}");
            (s0, t0) = (s, t);
        }
    }
}
