//! Seeded pseudo-random numbers with the same stream on every target.
//!
//! xoshiro128++ (32-bit words, fast on a Cortex-M4F) seeded from a `u64` through SplitMix64
//! (`rand_xoshiro`'s `seed_from_u64`), uniform floats from the top 24 bits and Box–Muller
//! Gaussians through `libm`, so a seed gives bit-identical samples on x86-64 and thumbv7em.

use libm::{logf, sincosf, sqrtf};
use rand_core::{Rng as _, SeedableRng as _};
use rand_xoshiro::Xoshiro128PlusPlus;

/// 2⁻²⁴: one step of the 24-bit uniform grid.
const INV_2_24: f32 = 1.0 / 16_777_216.0;

/// A seeded PRNG and Gaussian sampler (24 bytes, `Clone`: a clone replays the same stream).
#[derive(Clone, Debug, PartialEq)]
pub struct Rng {
    inner: Xoshiro128PlusPlus,
    /// Second Box–Muller value, returned by the next [`Rng::gaussian`].
    spare: Option<f32>,
}

impl Rng {
    /// A generator seeded from `seed` (every seed, 0 included, gives a good stream).
    pub fn new(seed: u64) -> Self {
        Rng {
            inner: Xoshiro128PlusPlus::seed_from_u64(seed),
            spare: None,
        }
    }

    /// The next 32 random bits.
    #[inline]
    pub fn next_u32(&mut self) -> u32 {
        self.inner.next_u32()
    }

    /// Uniform on `[0, 1)`: the top 24 bits of [`Rng::next_u32`] times 2⁻²⁴ (exact in f32).
    #[inline]
    pub fn uniform(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * INV_2_24
    }

    /// Uniform on `[lo, hi)`, as `lo + (hi − lo)·uniform()`; rounding can give `hi` itself
    /// when `hi − lo` spans many binades.
    #[inline]
    pub fn uniform_in(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.uniform()
    }

    /// A standard normal sample, N(0, 1), by Box–Muller. Each pair of uniforms gives two
    /// samples; the second is cached and returned by the next call. The radius uses
    /// `1 − uniform() ∈ (0, 1]`, so the logarithm never sees 0.
    pub fn gaussian(&mut self) -> f32 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        let r = sqrtf(-2.0 * logf(u1));
        let (s, c) = sincosf(core::f32::consts::TAU * u2);
        self.spare = Some(r * s);
        r * c
    }

    /// Fills `out` with independent N(0, std²) samples, in index order.
    pub fn fill_gaussian(&mut self, out: &mut [f32], std: f32) {
        for o in out.iter_mut() {
            *o = std * self.gaussian();
        }
    }
}

#[cfg(test)]
mod tests {
    //! Golden values: the first outputs for seed 42. They use nothing but `core`, so the same
    //! test can run on the Cortex-M4F target.
    use super::Rng;

    const SEED: u64 = 42;

    #[test]
    fn golden_next_u32() {
        let mut r = Rng::new(SEED);
        let got: [u32; 6] = core::array::from_fn(|_| r.next_u32());
        assert_eq!(got, GOLDEN_U32);
    }

    #[test]
    fn golden_uniform() {
        let mut r = Rng::new(SEED);
        let got: [u32; 6] = core::array::from_fn(|_| r.uniform().to_bits());
        assert_eq!(got, GOLDEN_UNIFORM);
    }

    #[test]
    fn golden_uniform_in() {
        let mut r = Rng::new(SEED);
        let got: [u32; 6] = core::array::from_fn(|_| r.uniform_in(-2.0, 3.0).to_bits());
        assert_eq!(got, GOLDEN_UNIFORM_IN);
    }

    #[test]
    fn golden_gaussian() {
        let mut r = Rng::new(SEED);
        let got: [u32; 6] = core::array::from_fn(|_| r.gaussian().to_bits());
        assert_eq!(got, GOLDEN_GAUSSIAN);
    }

    #[test]
    fn golden_fill_gaussian() {
        let mut r = Rng::new(SEED);
        let mut buf = [0.0f32; 6];
        r.fill_gaussian(&mut buf, 0.5);
        let got: [u32; 6] = core::array::from_fn(|i| buf[i].to_bits());
        assert_eq!(got, GOLDEN_FILL_HALF);
    }

    const GOLDEN_U32: [u32; 6] = [
        0x9d9452c1, 0x6909d440, 0x6148a68f, 0x54829a5b, 0xc648de34, 0xedc89aa6,
    ];
    // 0.61554444, 0.41030622, 0.38001478, 0.33011782, 0.77454937, 0.9288422
    const GOLDEN_UNIFORM: [u32; 6] = [
        0x3f1d9452, 0x3ed213a8, 0x3ec2914c, 0x3ea90534, 0x3f4648de, 0x3f6dc89a,
    ];
    // 1.0777221, 0.051531076, -0.099926114, -0.3494109, 1.872747, 2.6442108
    const GOLDEN_UNIFORM_IN: [u32; 6] = [
        0x3f89f2cc, 0x3d531240, 0xbdcca610, 0xbeb2e5fc, 0x3fefb62c, 0x40293ac0,
    ];
    // -1.168874, 0.73863906, -0.4716996, 0.8565155, 1.5564047, -0.7462656
    const GOLDEN_GAUSSIAN: [u32; 6] = [
        0xbf959daa, 0x3f3d1773, 0xbef1829c, 0x3f5b449a, 0x3fc73845, 0xbf3f0b43,
    ];
    // -0.584437, 0.36931953, -0.2358498, 0.42825776, 0.77820235, -0.3731328
    const GOLDEN_FILL_HALF: [u32; 6] = [
        0xbf159daa, 0x3ebd1773, 0xbe71829c, 0x3edb449a, 0x3f473845, 0xbebf0b43,
    ];
}
