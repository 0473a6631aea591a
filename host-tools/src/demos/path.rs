//! Plane geometry for the scripted driver: polylines with arc length, and the shortest path
//! around a disc on a chosen side.

use std::f64::consts::{PI, TAU};

/// A point in the plane (m).
pub type P = [f64; 2];

fn sub(a: P, b: P) -> P {
    [a[0] - b[0], a[1] - b[1]]
}

fn norm(a: P) -> f64 {
    libm::hypot(a[0], a[1])
}

/// Distance from `a` to `b`.
pub fn dist(a: P, b: P) -> f64 {
    norm(sub(a, b))
}

/// Angle `a` wrapped to `(−π, π]`.
pub fn wrap(a: f64) -> f64 {
    let mut x = a % TAU;
    if x > PI {
        x -= TAU;
    } else if x <= -PI {
        x += TAU;
    }
    x
}

/// Distance from `o` to the segment `a–b`.
fn seg_dist(a: P, b: P, o: P) -> f64 {
    let ab = sub(b, a);
    let l2 = ab[0] * ab[0] + ab[1] * ab[1];
    let t = if l2 > 0.0 {
        (((o[0] - a[0]) * ab[0] + (o[1] - a[1]) * ab[1]) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    dist([a[0] + t * ab[0], a[1] + t * ab[1]], o)
}

/// Which way round a disc: `Ccw` keeps it on the left of the direction of travel (the path
/// passes on its right), `Cw` on the right.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// Counter-clockwise round the disc.
    Ccw,
    /// Clockwise round the disc.
    Cw,
}

impl Side {
    fn sign(self) -> f64 {
        match self {
            Side::Ccw => 1.0,
            Side::Cw => -1.0,
        }
    }
}

/// The shortest path from `a` to `g` that keeps outside the disc `(o, r)` and goes round it on
/// `side`: tangent, arc (sampled every ~0.25 m), tangent. A straight segment if that clears the
/// disc on the same side. Points inside the disc shrink the radius for the tangents.
pub fn around(a: P, g: P, o: P, r: f64, side: Side) -> Vec<P> {
    let s = side.sign();
    let cross = |p: P| {
        let d = sub(g, a);
        let q = sub(p, a);
        d[0] * q[1] - d[1] * q[0]
    };
    // The disc centre lies left of a→g (cross > 0) when we pass it on the right (Ccw).
    if seg_dist(a, g, o) >= r && cross(o) * s >= 0.0 {
        return vec![a, g];
    }
    let (da, dg) = (dist(a, o), dist(g, o));
    let r = r.min(0.99 * da).min(0.99 * dg);
    let ang = |p: P| libm::atan2(p[1] - o[1], p[0] - o[0]);
    let ta = ang(a) + s * libm::acos(r / da);
    let tg = ang(g) - s * libm::acos(r / dg);
    let sweep = (s * (tg - ta)).rem_euclid(TAU);
    let n = ((r * sweep / 0.25).ceil() as usize).max(1);
    let mut out = vec![a];
    for k in 0..=n {
        let t = ta + s * sweep * k as f64 / n as f64;
        out.push([o[0] + r * libm::cos(t), o[1] + r * libm::sin(t)]);
    }
    out.push(g);
    out
}

/// Like [`around`], but with turns no tighter than `turn_r`: the arc is one of radius
/// `turn_r` (when that exceeds `r`) whose circle holds the disc `(o, r)` and touches it on the
/// passing side, so a car that cannot turn tighter than `turn_r` can follow it and still keep
/// `r` from `o`.
pub fn around_turning(a: P, g: P, o: P, r: f64, turn_r: f64, side: Side) -> Vec<P> {
    let d = (turn_r - r).max(0.0);
    let ag = sub(g, a);
    let l = norm(ag).max(1e-12);
    // The passing side: right of a→g for Ccw (the disc on the left), left for Cw.
    let s = side.sign();
    let n = [s * ag[1] / l, -s * ag[0] / l];
    let c = [o[0] - d * n[0], o[1] - d * n[1]];
    around(a, g, c, r + d, side)
}

/// Length of a polyline.
pub fn length(pts: &[P]) -> f64 {
    pts.windows(2).map(|w| dist(w[0], w[1])).sum()
}

/// A polyline with cumulative arc length.
#[derive(Clone, Debug)]
pub struct Path {
    pts: Vec<P>,
    cum: Vec<f64>,
}

impl Path {
    /// A path through `pts` (consecutive duplicates dropped; at least one point).
    pub fn new(pts: Vec<P>) -> Path {
        let mut clean: Vec<P> = Vec::with_capacity(pts.len());
        for p in pts {
            if clean.last().is_none_or(|q| dist(*q, p) > 1e-9) {
                clean.push(p);
            }
        }
        let mut cum = vec![0.0];
        for w in clean.windows(2) {
            let l = cum[cum.len() - 1] + dist(w[0], w[1]);
            cum.push(l);
        }
        Path { pts: clean, cum }
    }

    /// Total length.
    pub fn total(&self) -> f64 {
        self.cum[self.cum.len() - 1]
    }

    /// The last point.
    pub fn end(&self) -> P {
        self.pts[self.pts.len() - 1]
    }

    /// The point at arc length `s` (clamped to the path).
    pub fn at(&self, s: f64) -> P {
        let s = s.clamp(0.0, self.total());
        let i = self
            .cum
            .partition_point(|&c| c <= s)
            .clamp(1, self.pts.len().max(2) - 1);
        if self.pts.len() == 1 {
            return self.pts[0];
        }
        let (a, b) = (self.pts[i - 1], self.pts[i]);
        let l = self.cum[i] - self.cum[i - 1];
        let t = if l > 0.0 {
            (s - self.cum[i - 1]) / l
        } else {
            0.0
        };
        [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
    }

    /// Arc length of the point nearest to `p` among those with arc length in `[lo, hi]`.
    pub fn project(&self, p: P, lo: f64, hi: f64) -> f64 {
        let mut best = (f64::INFINITY, lo.clamp(0.0, self.total()));
        for i in 1..self.pts.len() {
            let (c0, c1) = (self.cum[i - 1], self.cum[i]);
            if c1 < lo || c0 > hi {
                continue;
            }
            let (a, b) = (self.pts[i - 1], self.pts[i]);
            let ab = sub(b, a);
            let l2 = ab[0] * ab[0] + ab[1] * ab[1];
            let mut t = if l2 > 0.0 {
                ((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / l2
            } else {
                0.0
            };
            let len = c1 - c0;
            let (tlo, thi) = if len > 0.0 {
                (((lo - c0) / len).max(0.0), ((hi - c0) / len).min(1.0))
            } else {
                (0.0, 1.0)
            };
            t = t.clamp(tlo, thi.max(tlo));
            let q = [a[0] + t * ab[0], a[1] + t * ab[1]];
            let d = dist(p, q);
            if d < best.0 {
                best = (d, c0 + t * len);
            }
        }
        best.1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn around_keeps_clear_and_picks_the_side() {
        let (a, g, o, r) = ([0.0, -3.0], [0.0, 3.0], [0.0, 0.0], 1.0);
        for side in [Side::Ccw, Side::Cw] {
            let p = around(a, g, o, r, side);
            let path = Path::new(p.clone());
            for k in 0..=200 {
                let q = path.at(path.total() * k as f64 / 200.0);
                assert!(dist(q, o) >= r - 0.02, "{side:?} {q:?}");
            }
            let mid = p[p.len() / 2];
            // Ccw round the disc passes it with x > 0 when travelling up.
            assert_eq!(mid[0] > 0.0, side == Side::Ccw, "{side:?} {mid:?}");
            // Tangent–arc–tangent: 2·√8 + 2·asin(1/3)·1 ≈ 6.3366.
            let want = 2.0 * 8f64.sqrt() + 2.0 * (1.0f64 / 3.0).asin();
            assert!((length(&p) - want).abs() < 0.01, "{}", length(&p));
        }
        // A segment that clears the disc on the requested side is kept straight.
        assert_eq!(around([2.0, -3.0], [2.0, 3.0], o, r, Side::Ccw).len(), 2);
        assert!(around([2.0, -3.0], [2.0, 3.0], o, r, Side::Cw).len() > 2);
    }

    #[test]
    fn path_at_and_project() {
        let p = Path::new(vec![[0.0, 0.0], [3.0, 0.0], [3.0, 4.0]]);
        assert_eq!(p.total(), 7.0);
        assert_eq!(p.at(5.0), [3.0, 2.0]);
        assert_eq!(p.at(99.0), [3.0, 4.0]);
        assert!((p.project([1.0, 1.0], 0.0, 7.0) - 1.0).abs() < 1e-12);
        assert!((p.project([4.0, 3.0], 0.0, 7.0) - 6.0).abs() < 1e-12);
        // Restricted to [4, 7] the nearest point of (1, 1) is (3, 1).
        assert!((p.project([1.0, 1.0], 4.0, 7.0) - 4.0).abs() < 1e-12);
        assert!((wrap(3.0 * PI) - PI).abs() < 1e-12);
    }
}
