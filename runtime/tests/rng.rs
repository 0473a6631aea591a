//! `tfstl::rng`: the stream against an independent xoshiro128++ / SplitMix64 reference, the
//! float maps against their definitions, and sample statistics.

use tfstl::rng::Rng;

/// Tolerances (absolute) for the statistics of `N` samples; each is > 5 standard errors.
const N: usize = 100_000;
const TOL_MEAN: f64 = 0.02; // se = 1/√N ≈ 0.0032
const TOL_VAR: f64 = 0.03; // se = √(2/N) ≈ 0.0045
const TOL_KURT: f64 = 0.1; // E z⁴ = 3, se = √(96/N) ≈ 0.031
const TOL_UNIFORM_MEAN: f64 = 0.006; // se = √(1/12N) ≈ 0.0009

/// SplitMix64 (Vigna's reference) → two u64 → four little-endian u32 words → xoshiro128++.
struct Reference {
    s: [u32; 4],
}

impl Reference {
    fn new(seed: u64) -> Self {
        let mut x = seed;
        let mut next = || {
            x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = x;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^ (z >> 31)
        };
        let (a, b) = (next(), next());
        Reference {
            s: [a as u32, (a >> 32) as u32, b as u32, (b >> 32) as u32],
        }
    }

    fn next(&mut self) -> u32 {
        let s = &mut self.s;
        let out = s[0].wrapping_add(s[3]).rotate_left(7).wrapping_add(s[0]);
        let t = s[1] << 9;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(11);
        out
    }
}

#[test]
fn stream_matches_reference_xoshiro128plusplus() {
    for seed in [0u64, 1, 42, 0xdead_beef, u64::MAX] {
        let mut r = Rng::new(seed);
        let mut reference = Reference::new(seed);
        for i in 0..1000 {
            assert_eq!(r.next_u32(), reference.next(), "seed {seed} word {i}");
        }
    }
}

#[test]
fn uniform_is_top_24_bits() {
    let mut a = Rng::new(7);
    let mut b = Rng::new(7);
    for _ in 0..10_000 {
        let bits = a.next_u32();
        let u = b.uniform();
        assert_eq!(u as f64, (bits >> 8) as f64 / 16_777_216.0);
        assert!((0.0..1.0).contains(&u));
    }
}

#[test]
fn uniform_in_maps_the_unit_draw() {
    let mut a = Rng::new(9);
    let mut b = Rng::new(9);
    for _ in 0..10_000 {
        let u = a.uniform();
        let w = b.uniform_in(1.0, 10.0);
        assert_eq!(w, 1.0 + 9.0 * u);
        assert!((1.0..10.0).contains(&w));
    }
}

#[test]
fn gaussian_is_box_muller_of_two_uniforms() {
    let mut a = Rng::new(11);
    let mut b = Rng::new(11);
    for _ in 0..1000 {
        let u1 = 1.0 - a.uniform() as f64;
        let u2 = a.uniform() as f64;
        let r = (-2.0 * u1.ln()).sqrt();
        let th = std::f64::consts::TAU * u2;
        let (z0, z1) = (b.gaussian() as f64, b.gaussian() as f64);
        assert!(
            (z0 - r * th.cos()).abs() < 1e-5 * (1.0 + r),
            "{z0} vs {}",
            r * th.cos()
        );
        assert!(
            (z1 - r * th.sin()).abs() < 1e-5 * (1.0 + r),
            "{z1} vs {}",
            r * th.sin()
        );
    }
}

#[test]
fn clone_replays_the_stream_including_the_cached_gaussian() {
    let mut a = Rng::new(3);
    a.gaussian(); // leaves a spare
    let mut b = a.clone();
    for _ in 0..100 {
        assert_eq!(a.gaussian().to_bits(), b.gaussian().to_bits());
    }
}

#[test]
fn different_seeds_differ() {
    let mut a = Rng::new(1);
    let mut b = Rng::new(2);
    let same = (0..64).filter(|_| a.next_u32() == b.next_u32()).count();
    assert!(same < 2);
}

#[test]
fn gaussian_moments() {
    let mut r = Rng::new(2024);
    let (mut s1, mut s2, mut s4) = (0.0f64, 0.0f64, 0.0f64);
    for _ in 0..N {
        let z = r.gaussian() as f64;
        assert!(z.is_finite());
        s1 += z;
        s2 += z * z;
        s4 += z * z * z * z;
    }
    let n = N as f64;
    let mean = s1 / n;
    let var = s2 / n - mean * mean;
    assert!(mean.abs() < TOL_MEAN, "mean {mean}");
    assert!((var - 1.0).abs() < TOL_VAR, "var {var}");
    assert!((s4 / n - 3.0).abs() < TOL_KURT, "E z^4 {}", s4 / n);
}

#[test]
fn fill_gaussian_scales_by_std() {
    let mut a = Rng::new(5);
    let mut b = Rng::new(5);
    let mut buf = vec![0.0f32; N];
    a.fill_gaussian(&mut buf, 0.05);
    for &x in &buf {
        assert_eq!(x, 0.05 * b.gaussian());
    }
    let n = N as f64;
    let mean = buf.iter().map(|&x| x as f64).sum::<f64>() / n;
    let var = buf.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / n;
    assert!((var / 0.0025 - 1.0).abs() < TOL_VAR, "var {var}");
}

#[test]
fn uniform_moments() {
    let mut r = Rng::new(99);
    let mean = (0..N).map(|_| r.uniform() as f64).sum::<f64>() / N as f64;
    assert!((mean - 0.5).abs() < TOL_UNIFORM_MEAN, "mean {mean}");
}

#[test]
fn generator_is_small() {
    // 16 bytes of xoshiro state plus the cached Gaussian.
    assert!(
        std::mem::size_of::<Rng>() <= 24,
        "{}",
        std::mem::size_of::<Rng>()
    );
}
