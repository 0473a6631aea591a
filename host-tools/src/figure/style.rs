//! The look every figure shares: the embedded font, the colour of a run and of a region, and
//! a region's outline.

use crate::task::{Shape, Task};
use plotters::style::{FontStyle, RGBColor, register_font};
use std::sync::OnceLock;

/// DejaVu Sans (see `host-tools/assets/DejaVuSans-LICENSE.txt`).
const FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
/// The family name the embedded font is registered under.
pub const FAMILY: &str = "sans-serif";

/// Registers the embedded font once; whether it loaded.
pub fn font_registered() -> bool {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    *REGISTERED.get_or_init(|| register_font(FAMILY, FontStyle::Normal, FONT).is_ok())
}

/// A colour per run: evenly spaced hues, darkened for contrast on white.
pub fn run_colour(i: usize) -> RGBColor {
    let h = (i as f64 * 0.618_034) % 1.0;
    let (r, g, b) = hsv(h, 0.85, 0.75);
    RGBColor(r, g, b)
}

fn hsv(h: f64, s: f64, v: f64) -> (u8, u8, u8) {
    let k = |n: f64| {
        let k = (n + h * 6.0) % 6.0;
        v - v * s * k.min(4.0 - k).clamp(0.0, 1.0)
    };
    let c = |x: f64| (x * 255.0).round().clamp(0.0, 255.0) as u8;
    (c(k(5.0)), c(k(3.0)), c(k(1.0)))
}

/// The outline of `shape` as a polygon in world coordinates.
pub fn outline(shape: &Shape) -> Vec<(f64, f64)> {
    match *shape {
        Shape::Disc { centre, radius } => (0..96)
            .map(|k| {
                let t = std::f64::consts::TAU * k as f64 / 96.0;
                (
                    centre[0] as f64 + radius as f64 * libm::cos(t),
                    centre[1] as f64 + radius as f64 * libm::sin(t),
                )
            })
            .collect(),
        Shape::Box { lo, hi } => {
            let (a, b, c, d) = (lo[0] as f64, lo[1] as f64, hi[0] as f64, hi[1] as f64);
            vec![(a, b), (c, b), (c, d), (a, d)]
        }
    }
}

/// Fill colour of a region by its role in the task's `[driver]` (or grey).
pub fn region_colour(task: &Task, i: usize) -> RGBColor {
    match task.driver() {
        Some(r) if r.cover == i => RGBColor(120, 160, 235),
        Some(r) if r.avoid == i => RGBColor(230, 110, 100),
        Some(r) if r.goal == i => RGBColor(110, 200, 120),
        _ => RGBColor(170, 170, 170),
    }
}
