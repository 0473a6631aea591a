//! On-target: the PRNG's golden values (seed 42) — the same numbers the host test pins, so
//! the Gaussian sampler (libm's `logf`, `sincosf`, `sqrtf`) gives the same bits on the M4F.
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use tfstl::rng::Rng;
use tfstl_firmware::check::Suite;

const GOLDEN_U32: [u32; 6] = [
    0x9d9452c1, 0x6909d440, 0x6148a68f, 0x54829a5b, 0xc648de34, 0xedc89aa6,
];
const GOLDEN_UNIFORM: [u32; 6] = [
    0x3f1d9452, 0x3ed213a8, 0x3ec2914c, 0x3ea90534, 0x3f4648de, 0x3f6dc89a,
];
const GOLDEN_UNIFORM_IN: [u32; 6] = [
    0x3f89f2cc, 0x3d531240, 0xbdcca610, 0xbeb2e5fc, 0x3fefb62c, 0x40293ac0,
];
const GOLDEN_GAUSSIAN: [u32; 6] = [
    0xbf959daa, 0x3f3d1773, 0xbef1829c, 0x3f5b449a, 0x3fc73845, 0xbf3f0b43,
];
const GOLDEN_FILL_HALF: [u32; 6] = [
    0xbf159daa, 0x3ebd1773, 0xbe71829c, 0x3edb449a, 0x3f473845, 0xbebf0b43,
];

#[entry]
fn main() -> ! {
    let mut s = Suite::new("rng");
    let mut r = Rng::new(42);
    let got: [u32; 6] = core::array::from_fn(|_| r.next_u32());
    s.check("golden_next_u32", got == GOLDEN_U32);
    let mut r = Rng::new(42);
    let got: [u32; 6] = core::array::from_fn(|_| r.uniform().to_bits());
    s.check("golden_uniform", got == GOLDEN_UNIFORM);
    let mut r = Rng::new(42);
    let got: [u32; 6] = core::array::from_fn(|_| r.uniform_in(-2.0, 3.0).to_bits());
    s.check("golden_uniform_in", got == GOLDEN_UNIFORM_IN);
    let mut r = Rng::new(42);
    let got: [u32; 6] = core::array::from_fn(|_| r.gaussian().to_bits());
    s.check("golden_gaussian", got == GOLDEN_GAUSSIAN);
    let mut r = Rng::new(42);
    let mut buf = [0.0f32; 6];
    r.fill_gaussian(&mut buf, 0.5);
    let got: [u32; 6] = core::array::from_fn(|i| buf[i].to_bits());
    s.check("golden_fill_gaussian", got == GOLDEN_FILL_HALF);
    let mut a = Rng::new(7);
    let mut b = a.clone();
    s.check(
        "clone_replays",
        (0..100).all(|_| a.gaussian().to_bits() == b.gaussian().to_bits()),
    );
    s.finish()
}
