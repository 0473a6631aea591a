//! Shared helpers for the gradient tests: a seeded generator, f64 views of parameter sets and a
//! central-difference checker.
#![allow(dead_code)]

use tfstl::nn::ParamSet;

/// SplitMix64: small, seeded, identical everywhere.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        let u = (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32;
        lo + (hi - lo) * u
    }

    pub fn fill(&mut self, v: &mut [f32], scale: f32) {
        for x in v {
            *x = self.uniform(-scale, scale);
        }
    }

    pub fn array<const N: usize>(&mut self, scale: f32) -> [f32; N] {
        let mut a = [0.0; N];
        self.fill(&mut a, scale);
        a
    }

    /// Fills every trainable tensor of `p` uniformly in ±scale.
    pub fn params<P: ParamSet>(&mut self, p: &mut P, scale: f32) {
        for i in 0..P::TENSORS {
            self.fill(p.tensor_mut(i), scale);
        }
    }
}

/// The tensors of `p` widened to f64, in [`ParamSet`] order.
pub fn tensors64<P: ParamSet>(p: &P) -> Vec<Vec<f64>> {
    (0..P::TENSORS)
        .map(|i| p.tensor(i).iter().map(|&v| v as f64).collect())
        .collect()
}

pub fn widen(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| x as f64).collect()
}

/// Central difference of `f` with respect to every element of `x` (step `h`).
pub fn fd(x: &[f64], h: f64, mut f: impl FnMut(&[f64]) -> f64) -> Vec<f64> {
    let mut x = x.to_vec();
    (0..x.len())
        .map(|k| {
            let x0 = x[k];
            x[k] = x0 + h;
            let fp = f(&x);
            x[k] = x0 - h;
            let fm = f(&x);
            x[k] = x0;
            (fp - fm) / (2.0 * h)
        })
        .collect()
}

/// Central differences of `f` with respect to every element of every tensor.
pub fn fd_tensors(t: &[Vec<f64>], h: f64, mut f: impl FnMut(&[Vec<f64>]) -> f64) -> Vec<Vec<f64>> {
    let mut t = t.to_vec();
    (0..t.len())
        .map(|i| {
            (0..t[i].len())
                .map(|k| {
                    let v0 = t[i][k];
                    t[i][k] = v0 + h;
                    let fp = f(&t);
                    t[i][k] = v0 - h;
                    let fm = f(&t);
                    t[i][k] = v0;
                    (fp - fm) / (2.0 * h)
                })
                .collect()
        })
        .collect()
}

/// Asserts `|got − want| ≤ atol + rtol · |want|` element-wise.
#[track_caller]
pub fn assert_close(what: &str, got: &[f32], want: &[f64], atol: f64, rtol: f64) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (k, (&g, &w)) in got.iter().zip(want).enumerate() {
        let err = (g as f64 - w).abs();
        assert!(
            err <= atol + rtol * w.abs(),
            "{what}[{k}]: got {g}, want {w} (err {err:.3e})"
        );
    }
}

/// `Σ r[k] · y[k]` in f64: the scalar loss whose gradient is the adjoint `r`.
pub fn proj(r: &[f32], y: &[f64]) -> f64 {
    r.iter().zip(y).map(|(&a, &b)| a as f64 * b).sum()
}

pub fn tanh_vec(v: &mut [f64]) {
    for x in v {
        *x = x.tanh();
    }
}

/// f64 dense layer with input-major weights `w[i·no + o]`.
pub fn dense64(w: &[f64], b: &[f64], x: &[f64]) -> Vec<f64> {
    let no = b.len();
    let mut y = b.to_vec();
    for (i, &xi) in x.iter().enumerate() {
        for o in 0..no {
            y[o] += w[i * no + o] * xi;
        }
    }
    y
}
