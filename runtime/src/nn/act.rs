//! Activations (through `libm`) and their VJPs expressed with the activation's output.

/// `tanh(x)`.
#[inline]
pub fn tanh(x: f32) -> f32 {
    libm::tanhf(x)
}

/// The logistic sigmoid `1 / (1 + e^{−x})`, evaluated so that `exp` never overflows:
/// for `x < 0` it is computed as `e^x / (1 + e^x)`. NaN in, NaN out.
#[inline]
pub fn sigmoid(x: f32) -> f32 {
    if x >= 0.0 {
        1.0 / (1.0 + libm::expf(-x))
    } else {
        let e = libm::expf(x);
        e / (1.0 + e)
    }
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
