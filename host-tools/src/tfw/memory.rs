//! RAM a firmware needs for a blob: `core::mem::size_of` of the runtime's state types at the
//! blob's shapes (NH, horizon T, samples M, formula nodes, signals).
//!
//! Const generics cannot be chosen at run time, so the sizes are measured on a grid of small
//! shapes and extended exactly: every field of these types is an array whose length is a
//! product of distinct shape parameters (or a constant), so `size_of` is a multilinear
//! function of the parameters up to padding, and the padding depends only on their parities.
//! Within one parity class two grid points per parameter therefore determine the size exactly
//! everywhere (checked against direct instantiations in the tests).

use core::mem::size_of;
use tfstl::controller::ControllerState;
use tfstl::encoder::InitStateTape;
use tfstl::model::{ModelConfig, NU, NX};
use tfstl::robustness::TrajectoryBuffers;
use tfstl::rollout::Tape;

/// Sizes of the per-episode state types at one shape.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StateSizes {
    /// `ControllerState<NX, NU, NH, T, T+1, M, NS, CAP>` (everything `step` mutates).
    pub controller: usize,
    /// Of which: the rollout tape `Tape<NX, NU, NH, T, T+1>`.
    pub tape: usize,
    /// Of which: the trajectory → robustness buffers `TrajectoryBuffers<NX, T+1, NS, CAP>`.
    pub robustness: usize,
    /// `InitStateTape<NH>` (used by `reset`).
    pub init_tape: usize,
}

type Grid<X> = [[[[[X; 4]; 4]; 4]; 4]; 4];

fn at<
    const NH: usize,
    const T: usize,
    const N: usize,
    const M: usize,
    const CAP: usize,
    const NS: usize,
>() -> StateSizes {
    StateSizes {
        controller: size_of::<ControllerState<NX, NU, NH, T, N, M, NS, CAP>>(),
        tape: size_of::<Tape<NX, NU, NH, T, N>>(),
        robustness: size_of::<TrajectoryBuffers<NX, N, NS, CAP>>(),
        init_tape: size_of::<InitStateTape<NH>>(),
    }
}

fn g_ns<const NH: usize, const T: usize, const N: usize, const M: usize, const CAP: usize>()
-> [StateSizes; 4] {
    [
        at::<NH, T, N, M, CAP, 1>(),
        at::<NH, T, N, M, CAP, 2>(),
        at::<NH, T, N, M, CAP, 3>(),
        at::<NH, T, N, M, CAP, 4>(),
    ]
}

fn g_cap<const NH: usize, const T: usize, const N: usize, const M: usize>() -> [[StateSizes; 4]; 4]
{
    [
        g_ns::<NH, T, N, M, 1>(),
        g_ns::<NH, T, N, M, 2>(),
        g_ns::<NH, T, N, M, 3>(),
        g_ns::<NH, T, N, M, 4>(),
    ]
}

fn g_m<const NH: usize, const T: usize, const N: usize>() -> [[[StateSizes; 4]; 4]; 4] {
    [
        g_cap::<NH, T, N, 1>(),
        g_cap::<NH, T, N, 2>(),
        g_cap::<NH, T, N, 3>(),
        g_cap::<NH, T, N, 4>(),
    ]
}

fn g_t<const NH: usize>() -> [[[[StateSizes; 4]; 4]; 4]; 4] {
    [
        g_m::<NH, 2, 3>(),
        g_m::<NH, 3, 4>(),
        g_m::<NH, 4, 5>(),
        g_m::<NH, 5, 6>(),
    ]
}

/// Grid values: parameter `d` takes `BASE[d] + i`, `i ∈ 0..4` (NH, T, M, CAP, NS).
const BASE: [usize; 5] = [4, 2, 1, 1, 1];

fn grid() -> Box<Grid<StateSizes>> {
    Box::new([g_t::<4>(), g_t::<5>(), g_t::<6>(), g_t::<7>()])
}

/// Multilinear extension from the two grid points of `v`'s parity class in each dimension.
fn extend(grid: &Grid<StateSizes>, v: [usize; 5], field: fn(&StateSizes) -> usize) -> usize {
    let mut lo = [0usize; 5];
    let mut t = [0i128; 5];
    for d in 0..5 {
        let p = (v[d] + 2 - BASE[d] % 2) % 2; // (v - base) mod 2, without underflow
        lo[d] = p;
        t[d] = (v[d] as i128 - (BASE[d] + p) as i128) / 2;
    }
    let mut total: i128 = 0;
    for corner in 0..32u32 {
        let mut w: i128 = 1;
        let mut idx = [0usize; 5];
        for d in 0..5 {
            let hi = corner >> d & 1 == 1;
            idx[d] = lo[d] + if hi { 2 } else { 0 };
            w *= if hi { t[d] } else { 1 - t[d] };
        }
        total += w * field(&grid[idx[0]][idx[1]][idx[2]][idx[3]][idx[4]]) as i128;
    }
    total.max(0) as usize
}

/// The state sizes for hidden size `nh`, horizon `t`, `m` disturbance samples, a formula of
/// `cap` nodes and `ns` signals (each ≥ 1).
pub fn state_sizes(nh: usize, t: usize, m: usize, cap: usize, ns: usize) -> StateSizes {
    let g = grid();
    let v = [nh, t, m, cap.max(1), ns.max(1)];
    StateSizes {
        controller: extend(&g, v, |s| s.controller),
        tape: extend(&g, v, |s| s.tape),
        robustness: extend(&g, v, |s| s.robustness),
        init_tape: extend(&g, v, |s| s.init_tape),
    }
}

fn cfg_row<const CAP: usize, const NS: usize>() -> [usize; 4] {
    [
        size_of::<ModelConfig<CAP, NS, 1>>(),
        size_of::<ModelConfig<CAP, NS, 2>>(),
        size_of::<ModelConfig<CAP, NS, 3>>(),
        size_of::<ModelConfig<CAP, NS, 4>>(),
    ]
}

fn cfg_plane<const CAP: usize>() -> [[usize; 4]; 4] {
    [
        cfg_row::<CAP, 1>(),
        cfg_row::<CAP, 2>(),
        cfg_row::<CAP, 3>(),
        cfg_row::<CAP, 4>(),
    ]
}

/// `size_of::<ModelConfig<CAP, NS, NT>>()` (the decoded configuration a `Model` holds).
pub fn config_size(cap: usize, ns: usize, nt: usize) -> usize {
    // The formula keeps one `bool` per node, so the padding has period 8 in CAP: two points
    // of CAP's class mod 8 (CAP ∈ 8..24), and of NS's and NT's parity classes (1..=4).
    let g: [[[usize; 4]; 4]; 16] = [
        cfg_plane::<8>(),
        cfg_plane::<9>(),
        cfg_plane::<10>(),
        cfg_plane::<11>(),
        cfg_plane::<12>(),
        cfg_plane::<13>(),
        cfg_plane::<14>(),
        cfg_plane::<15>(),
        cfg_plane::<16>(),
        cfg_plane::<17>(),
        cfg_plane::<18>(),
        cfg_plane::<19>(),
        cfg_plane::<20>(),
        cfg_plane::<21>(),
        cfg_plane::<22>(),
        cfg_plane::<23>(),
    ];
    let (ns, nt) = (ns.max(1), nt.max(1));
    let rc = cap % 8;
    let tc = (cap as i128 - (8 + rc) as i128) / 8;
    let (ps, pt) = ((ns + 1) % 2, (nt + 1) % 2);
    let ts = (ns as i128 - (1 + ps) as i128) / 2;
    let tt = (nt as i128 - (1 + pt) as i128) / 2;
    let mut total = 0i128;
    for (wc, ic) in [(1 - tc, rc), (tc, rc + 8)] {
        for (ws, is) in [(1 - ts, ps), (ts, ps + 2)] {
            for (wt, it) in [(1 - tt, pt), (tt, pt + 2)] {
                total += wc * ws * wt * g[ic][is][it] as i128;
            }
        }
    }
    total.max(0) as usize
}

#[cfg(test)]
mod tests {
    use super::*;

    fn direct<
        const NH: usize,
        const T: usize,
        const N: usize,
        const M: usize,
        const CAP: usize,
        const NS: usize,
    >() -> StateSizes {
        at::<NH, T, N, M, CAP, NS>()
    }

    #[test]
    fn extension_matches_direct_instantiation() {
        let cases = [
            (direct::<128, 55, 56, 4, 15, 4>(), [128, 55, 4, 15, 4]),
            (direct::<32, 20, 21, 64, 256, 16>(), [32, 20, 64, 256, 16]),
            (direct::<64, 1, 2, 1, 1, 1>(), [64, 1, 1, 1, 1]),
            (direct::<33, 100, 101, 7, 32, 5>(), [33, 100, 7, 32, 5]),
            (direct::<4, 9, 10, 3, 2, 8>(), [4, 9, 3, 2, 8]),
        ];
        for (want, v) in cases {
            assert_eq!(state_sizes(v[0], v[1], v[2], v[3], v[4]), want, "{v:?}");
        }
    }

    #[test]
    fn config_size_matches_direct_instantiation() {
        assert_eq!(config_size(15, 4, 2), size_of::<ModelConfig<15, 4, 2>>());
        assert_eq!(config_size(32, 8, 8), size_of::<ModelConfig<32, 8, 8>>());
        assert_eq!(
            config_size(256, 16, 16),
            size_of::<ModelConfig<256, 16, 16>>()
        );
        assert_eq!(config_size(5, 3, 1), size_of::<ModelConfig<5, 3, 1>>());
        assert_eq!(config_size(1, 1, 0), size_of::<ModelConfig<1, 1, 1>>());
    }
}
