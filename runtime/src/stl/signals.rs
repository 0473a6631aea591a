//! Signal maps: from a state vector to the named signals that predicates read.

use crate::footprint::{Abi, heapless_vec, record};
use core::fmt;
use serde::{Deserialize, Serialize};

/// Largest state dimension an affine signal map can weight.
pub const MAX_STATE: usize = 8;

/// Longest signal name, in bytes.
pub const NAME_LEN: usize = 16;

/// One signal computed from the state `x`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum SignalMap {
    /// `x[index]`.
    Component {
        /// State component.
        index: u8,
    },
    /// Signed distance from `(x[x], x[y])` to a disc: `|p − centre| − radius` (negative inside).
    Circle {
        /// State component holding the first coordinate.
        x: u8,
        /// State component holding the second coordinate.
        y: u8,
        /// Centre of the disc.
        centre: [f32; 2],
        /// Radius of the disc.
        radius: f32,
    },
    /// Signed distance from `(x[x], x[y])` to the axis-aligned box `[lo, hi]` (negative inside).
    Box {
        /// State component holding the first coordinate.
        x: u8,
        /// State component holding the second coordinate.
        y: u8,
        /// Lower corner.
        lo: [f32; 2],
        /// Upper corner.
        hi: [f32; 2],
    },
    /// `weights · x + bias` over the first `MAX_STATE` components (missing ones read as 0).
    Affine {
        /// Weight of each state component.
        weights: [f32; MAX_STATE],
        /// Offset.
        bias: f32,
    },
}

/// Why a signal map or signal set was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum SignalError {
    /// A map reads a state component at or past the state dimension.
    ComponentOutOfRange,
    /// A parameter (centre, radius, corner, weight) is not finite or beyond
    /// [`SignalMap::LIMIT`], a radius is negative or a box has `hi < lo`.
    BadParameter,
    /// More signals than the set's capacity.
    CapacityExceeded,
    /// A name that is empty, longer than [`NAME_LEN`] bytes or already taken.
    BadName,
    /// Buffer lengths that do not match the number of signals and samples.
    LengthMismatch,
}

impl fmt::Display for SignalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            SignalError::ComponentOutOfRange => "a signal map reads past the state dimension",
            SignalError::BadParameter => "a signal map parameter is not finite or not valid",
            SignalError::CapacityExceeded => "too many signals for the signal set's capacity",
            SignalError::BadName => "a signal name is empty, too long or duplicated",
            SignalError::LengthMismatch => "buffer lengths do not match signals × samples",
        })
    }
}

impl core::error::Error for SignalError {}

impl SignalMap {
    /// Largest magnitude of a map's parameters (centre, radius, corners, weights, bias): with
    /// states within [`crate::dynamics::Bicycle::LIMIT`] every signal stays finite (an affine
    /// map of weights ±3e38 would sum infinities of both signs to NaN).
    pub const LIMIT: f32 = 1e6;

    /// Checks the map against a state dimension `nx`: components it reads exist, parameters
    /// are of magnitude at most [`SignalMap::LIMIT`], radii are ≥ 0 and boxes have `lo ≤ hi`.
    pub fn check(&self, nx: usize) -> Result<(), SignalError> {
        let bounded = |v: &[f32]| v.iter().all(|x| x.abs() <= Self::LIMIT);
        let (ok_idx, ok_par) = match *self {
            SignalMap::Component { index } => ((index as usize) < nx, true),
            SignalMap::Circle {
                x,
                y,
                centre,
                radius,
            } => (
                (x as usize) < nx && (y as usize) < nx,
                bounded(&centre) && bounded(&[radius]) && radius >= 0.0,
            ),
            SignalMap::Box { x, y, lo, hi } => (
                (x as usize) < nx && (y as usize) < nx,
                bounded(&lo) && bounded(&hi) && lo[0] <= hi[0] && lo[1] <= hi[1],
            ),
            SignalMap::Affine { weights, bias } => (
                weights[nx.min(MAX_STATE)..].iter().all(|w| *w == 0.0),
                bounded(&weights) && bounded(&[bias]),
            ),
        };
        if !ok_idx {
            Err(SignalError::ComponentOutOfRange)
        } else if !ok_par {
            Err(SignalError::BadParameter)
        } else {
            Ok(())
        }
    }

    /// The signal at state `x`. Components a map reads must exist (see [`SignalMap::check`]).
    pub fn eval(&self, x: &[f32]) -> f32 {
        match *self {
            SignalMap::Component { index } => x[index as usize],
            SignalMap::Circle {
                x: ix,
                y: iy,
                centre,
                radius,
            } => {
                let dx = x[ix as usize] - centre[0];
                let dy = x[iy as usize] - centre[1];
                libm::hypotf(dx, dy) - radius
            }
            SignalMap::Box {
                x: ix,
                y: iy,
                lo,
                hi,
            } => {
                let p = [x[ix as usize], x[iy as usize]];
                box_distance(p, lo, hi).0
            }
            SignalMap::Affine { weights, bias } => {
                let mut acc = bias;
                for (w, v) in weights.iter().zip(x.iter()) {
                    acc += w * v;
                }
                acc
            }
        }
    }

    /// Accumulates `g · ∂signal/∂x` into `dx` (a subgradient where the map has a kink: zero at
    /// a disc's centre; the first nearest face inside a box).
    pub fn vjp(&self, x: &[f32], g: f32, dx: &mut [f32]) {
        match *self {
            SignalMap::Component { index } => dx[index as usize] += g,
            SignalMap::Circle {
                x: ix,
                y: iy,
                centre,
                ..
            } => {
                let ex = x[ix as usize] - centre[0];
                let ey = x[iy as usize] - centre[1];
                let r = libm::hypotf(ex, ey);
                if r > 0.0 {
                    dx[ix as usize] += g * ex / r;
                    dx[iy as usize] += g * ey / r;
                }
            }
            SignalMap::Box {
                x: ix,
                y: iy,
                lo,
                hi,
            } => {
                let p = [x[ix as usize], x[iy as usize]];
                let (_, d) = box_distance(p, lo, hi);
                dx[ix as usize] += g * d[0];
                dx[iy as usize] += g * d[1];
            }
            SignalMap::Affine { weights, .. } => {
                for (d, w) in dx.iter_mut().zip(weights.iter()) {
                    *d += g * w;
                }
            }
        }
    }
}

/// Signed distance from `p` to the box `[lo, hi]` and its gradient.
fn box_distance(p: [f32; 2], lo: [f32; 2], hi: [f32; 2]) -> (f32, [f32; 2]) {
    let mut out = [0.0f32; 2];
    let mut outside = false;
    for k in 0..2 {
        if p[k] < lo[k] {
            out[k] = p[k] - lo[k];
            outside = true;
        } else if p[k] > hi[k] {
            out[k] = p[k] - hi[k];
            outside = true;
        }
    }
    if outside {
        let d = libm::hypotf(out[0], out[1]);
        return (d, [out[0] / d, out[1] / d]);
    }
    // Inside (or on the boundary): minus the distance to the nearest face, first face wins.
    let faces = [
        (p[0] - lo[0], [-1.0, 0.0]),
        (hi[0] - p[0], [1.0, 0.0]),
        (p[1] - lo[1], [0.0, -1.0]),
        (hi[1] - p[1], [0.0, 1.0]),
    ];
    let mut best = faces[0];
    for f in &faces[1..] {
        if f.0 < best.0 {
            best = *f;
        }
    }
    (-best.0, best.1)
}

/// A fixed-capacity set of named signal maps; signal `i` is the `i`-th map.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct SignalSet<const NS: usize> {
    names: heapless::Vec<heapless::String<NAME_LEN>, NS>,
    maps: heapless::Vec<SignalMap, NS>,
}

/// `size_of::<SignalSet<ns>>()`.
pub const fn signal_set_bytes(abi: Abi, ns: usize) -> usize {
    let name = heapless_vec(abi, 1, 1, NAME_LEN);
    let names = heapless_vec(abi, name, abi.usize_bytes, ns);
    let maps = heapless_vec(abi, size_of::<SignalMap>(), align_of::<SignalMap>(), ns);
    record(&[names, maps], abi.usize_bytes)
}

impl<const NS: usize> SignalSet<NS> {
    /// An empty set.
    pub const fn new() -> Self {
        SignalSet {
            names: heapless::Vec::new(),
            maps: heapless::Vec::new(),
        }
    }

    /// Adds a named map; returns its signal index.
    pub fn push(&mut self, name: &str, map: SignalMap) -> Result<u16, SignalError> {
        if self.maps.len() >= NS {
            return Err(SignalError::CapacityExceeded);
        }
        if name.is_empty() || self.index_of(name).is_some() {
            return Err(SignalError::BadName);
        }
        let mut s = heapless::String::new();
        s.push_str(name).map_err(|_| SignalError::BadName)?;
        self.names
            .push(s)
            .map_err(|_| SignalError::CapacityExceeded)?;
        self.maps
            .push(map)
            .map_err(|_| SignalError::CapacityExceeded)?;
        Ok((self.maps.len() - 1) as u16)
    }

    /// Number of signals.
    pub fn len(&self) -> usize {
        self.maps.len()
    }

    /// Whether the set is empty.
    pub fn is_empty(&self) -> bool {
        self.maps.is_empty()
    }

    /// Name of signal `i`.
    pub fn name(&self, i: usize) -> Option<&str> {
        self.names.get(i).map(|s| s.as_str())
    }

    /// Map of signal `i`.
    pub fn map(&self, i: usize) -> Option<&SignalMap> {
        self.maps.get(i)
    }

    /// Index of the signal called `name`.
    pub fn index_of(&self, name: &str) -> Option<u16> {
        self.names
            .iter()
            .position(|n| n.as_str() == name)
            .map(|i| i as u16)
    }

    /// Checks every map against the state dimension `nx` and the names for uniqueness.
    pub fn check(&self, nx: usize) -> Result<(), SignalError> {
        if self.names.len() != self.maps.len() {
            return Err(SignalError::LengthMismatch);
        }
        for (i, n) in self.names.iter().enumerate() {
            if n.is_empty() || self.names[..i].contains(n) {
                return Err(SignalError::BadName);
            }
        }
        self.maps.iter().try_for_each(|m| m.check(nx))
    }

    /// Evaluates every signal on every state into `out`, laid out `[signal][t]`
    /// (`out.len() == len() · states.len()`).
    pub fn eval_states<const NX: usize>(
        &self,
        states: &[[f32; NX]],
        out: &mut [f32],
    ) -> Result<(), SignalError> {
        let n = states.len();
        if out.len() != self.maps.len() * n {
            return Err(SignalError::LengthMismatch);
        }
        for (t, x) in states.iter().enumerate() {
            self.eval_at(x, t, n, out)?;
        }
        Ok(())
    }

    /// Evaluates every signal on state `x`, sample `t` of `n`, into column `t` of `out`
    /// (laid out `[signal][t]`, `out.len() == len() · n`), so a trajectory held in pieces needs
    /// no contiguous copy.
    pub fn eval_at<const NX: usize>(
        &self,
        x: &[f32; NX],
        t: usize,
        n: usize,
        out: &mut [f32],
    ) -> Result<(), SignalError> {
        if out.len() != self.maps.len() * n || t >= n {
            return Err(SignalError::LengthMismatch);
        }
        for (map, row) in self.maps.iter().zip(out.chunks_exact_mut(n)) {
            row[t] = map.eval(x);
        }
        Ok(())
    }

    /// Accumulates into `dstates` the state gradient of signal gradients `dsignals`
    /// (laid out `[signal][t]`, as from [`SignalSet::eval_states`]).
    pub fn vjp_states<const NX: usize>(
        &self,
        states: &[[f32; NX]],
        dsignals: &[f32],
        dstates: &mut [[f32; NX]],
    ) -> Result<(), SignalError> {
        let n = states.len();
        if dsignals.len() != self.maps.len() * n || dstates.len() != n {
            return Err(SignalError::LengthMismatch);
        }
        for (t, (x, d)) in states.iter().zip(dstates.iter_mut()).enumerate() {
            self.vjp_at(x, dsignals, t, n, d)?;
        }
        Ok(())
    }

    /// Accumulates into `d` the gradient at state `x`, sample `t` of `n`, of signal gradients
    /// `dsignals` (laid out `[signal][t]`), adding the signals in index order (the same bits
    /// as [`SignalSet::vjp_states`] at that sample).
    pub fn vjp_at<const NX: usize>(
        &self,
        x: &[f32; NX],
        dsignals: &[f32],
        t: usize,
        n: usize,
        d: &mut [f32; NX],
    ) -> Result<(), SignalError> {
        if dsignals.len() != self.maps.len() * n || t >= n {
            return Err(SignalError::LengthMismatch);
        }
        for (map, row) in self.maps.iter().zip(dsignals.chunks_exact(n)) {
            let g = row[t];
            if g != 0.0 {
                map.vjp(x, g, d);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fd(map: &SignalMap, x: [f32; 4]) -> [f32; 4] {
        let mut g = [0.0; 4];
        let xd: [f64; 4] = x.map(|v| v as f64);
        for k in 0..4 {
            let h = 1e-3;
            let mut a = xd;
            let mut b = xd;
            a[k] += h;
            b[k] -= h;
            let fa = map.eval(&a.map(|v| v as f32)) as f64;
            let fb = map.eval(&b.map(|v| v as f32)) as f64;
            g[k] = ((fa - fb) / (2.0 * h)) as f32;
        }
        g
    }

    fn check_vjp(map: SignalMap, x: [f32; 4]) {
        let mut d = [0.0f32; 4];
        map.vjp(&x, 1.0, &mut d);
        let want = fd(&map, x);
        for k in 0..4 {
            assert!(
                (d[k] - want[k]).abs() < 2e-2,
                "{map:?} at {x:?}: {d:?} vs {want:?}"
            );
        }
    }

    #[test]
    fn circle_distance_and_gradient() {
        let m = SignalMap::Circle {
            x: 0,
            y: 1,
            centre: [5.0, 13.0],
            radius: 1.0,
        };
        assert!((m.eval(&[5.0, 10.0, 0.0, 0.0]) - 2.0).abs() < 1e-6);
        assert!((m.eval(&[5.0, 13.5, 0.0, 0.0]) + 0.5).abs() < 1e-6);
        check_vjp(m, [3.0, 11.0, 0.3, 1.0]);
        check_vjp(m, [5.2, 13.1, 0.3, 1.0]);
        let mut d = [0.0; 4];
        m.vjp(&[5.0, 13.0, 0.0, 0.0], 1.0, &mut d);
        assert_eq!(d, [0.0; 4]);
    }

    #[test]
    fn box_distance_inside_outside_and_corner() {
        let m = SignalMap::Box {
            x: 0,
            y: 1,
            lo: [0.0, 0.0],
            hi: [4.0, 2.0],
        };
        assert!((m.eval(&[1.0, 1.5, 0.0, 0.0]) + 0.5).abs() < 1e-6);
        assert!((m.eval(&[7.0, 6.0, 0.0, 0.0]) - 5.0).abs() < 1e-6);
        assert!((m.eval(&[2.0, -1.0, 0.0, 0.0]) - 1.0).abs() < 1e-6);
        for x in [[1.0, 1.5], [7.0, 6.0], [2.0, -1.0], [-0.5, 1.0], [3.7, 0.4]] {
            check_vjp(m, [x[0], x[1], 0.0, 0.0]);
        }
    }

    #[test]
    fn component_and_affine() {
        let c = SignalMap::Component { index: 3 };
        assert_eq!(c.eval(&[1.0, 2.0, 3.0, 4.0]), 4.0);
        check_vjp(c, [1.0, 2.0, 3.0, 4.0]);
        let mut w = [0.0; MAX_STATE];
        w[..4].copy_from_slice(&[0.5, -1.0, 2.0, 0.0]);
        let a = SignalMap::Affine {
            weights: w,
            bias: 1.0,
        };
        assert!((a.eval(&[2.0, 1.0, 0.5, 9.0]) - 2.0).abs() < 1e-6);
        check_vjp(a, [2.0, 1.0, 0.5, 9.0]);
        assert_eq!(a.check(2), Err(SignalError::ComponentOutOfRange));
        assert!(a.check(4).is_ok());
    }

    #[test]
    fn set_eval_and_vjp() {
        let mut s = SignalSet::<4>::new();
        s.push("V", SignalMap::Component { index: 3 }).unwrap();
        s.push(
            "d_goal",
            SignalMap::Circle {
                x: 0,
                y: 1,
                centre: [0.0, 0.0],
                radius: 1.0,
            },
        )
        .unwrap();
        assert_eq!(
            s.push("V", SignalMap::Component { index: 0 }),
            Err(SignalError::BadName)
        );
        let states = [[3.0, 4.0, 0.0, 1.5], [0.0, 2.0, 0.0, 0.5]];
        let mut out = [0.0; 4];
        s.eval_states(&states, &mut out).unwrap();
        assert_eq!(out, [1.5, 0.5, 4.0, 1.0]);
        let mut d = [[0.0; 4]; 2];
        s.vjp_states(&states, &[1.0, 0.0, 0.0, 2.0], &mut d)
            .unwrap();
        assert_eq!(d, [[0.0, 0.0, 0.0, 1.0], [0.0, 2.0, 0.0, 0.0]]);
        assert!(s.check(4).is_ok());
        assert_eq!(s.check(3), Err(SignalError::ComponentOutOfRange));
    }
}
