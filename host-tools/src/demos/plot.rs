//! Small multiples of demonstrations over their environments, as PNG (plotters, bitmap
//! backend, the embedded DejaVu Sans font: no system fonts needed).
//!
//! One panel per run, in index order, eight to a row: the world window with the initial set
//! (grey box) and the task's regions as discs or boxes (cover blue, avoid red, goal green, any
//! other region grey), the run's path in its own colour with a dot per sample (dots bunch up
//! where the car is slow), a ring at the start and a filled dot at the end, and a caption
//! with the run's number, environment and ρ.

use super::{Demo, DemoError};
use crate::figure::{self, EndMark, FigureError, Line, Panel};
use crate::task::{Shape, Task};
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};
use std::path::Path;
use std::sync::OnceLock;

/// DejaVu Sans (see `host-tools/assets/DejaVuSans-LICENSE.txt`).
const FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
/// The family name the embedded font is registered under.
pub(crate) const FAMILY: &str = "sans-serif";
/// Panel width in pixels; the height adds the caption so the map itself is square.
const PANEL: u32 = 300;
/// Caption height in a panel.
const CAPTION: u32 = 24;
/// Panels per row at most.
const COLS: usize = 8;
/// Panels drawn at most (the first ones; the title says how many there are).
pub const MAX_PANELS: usize = 96;

/// Registers the embedded font once; whether it loaded.
pub(crate) fn font_registered() -> bool {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    *REGISTERED.get_or_init(|| register_font(FAMILY, FontStyle::Normal, FONT).is_ok())
}

/// A colour per run: evenly spaced hues, darkened for contrast on white.
pub(crate) fn run_colour(i: usize) -> RGBColor {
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
pub(crate) fn outline(shape: &Shape) -> Vec<(f64, f64)> {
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
pub(crate) fn region_colour(task: &Task, i: usize) -> RGBColor {
    match task.driver() {
        Some(r) if r.cover == i => RGBColor(120, 160, 235),
        Some(r) if r.avoid == i => RGBColor(230, 110, 100),
        Some(r) if r.goal == i => RGBColor(110, 200, 120),
        _ => RGBColor(170, 170, 170),
    }
}

/// Draws `demos` of `task` as small multiples into the PNG file `out`.
pub fn plot(task: &Task, demos: &[Demo], out: &Path) -> Result<(), DemoError> {
    let total = demos.len();
    let n = total.min(MAX_PANELS);
    let (lo, hi) = task.env_range();
    let shown = if n < total {
        format!("the first {n} of {total}")
    } else {
        n.to_string()
    };
    let title = format!(
        "{shown} demonstrations of task `{}` (environments drawn from [{}] .. [{}]); dots every {} s",
        task.name(),
        lo.iter()
            .map(|v| v.to_string())
            .collect::<Vec<_>>()
            .join(", "),
        hi.iter()
            .map(|v| v.to_string())
            .collect::<Vec<_>>()
            .join(", "),
        task.dynamics().dt
    );
    plot_titled(task, demos, &title, out)
}

/// [`plot`] with the given title line (e.g. for closed-loop runs of a trained controller); at
/// most [`MAX_PANELS`] panels.
pub fn plot_titled(task: &Task, demos: &[Demo], title: &str, out: &Path) -> Result<(), DemoError> {
    if demos.is_empty() {
        return Err(DemoError::Plot("no demonstrations to draw".into()));
    }
    let demos = &demos[..demos.len().min(MAX_PANELS)];
    let cols = demos.len().min(COLS);
    let rows = demos.len().div_ceil(cols);
    let title_h = 44u32;
    let size = (
        cols as u32 * PANEL,
        rows as u32 * (PANEL + CAPTION) + title_h,
    );
    let panels: Vec<Panel> = demos
        .iter()
        .enumerate()
        .map(|(i, d)| {
            let env_text = task
                .env_names()
                .iter()
                .zip(d.env.params())
                .map(|(k, v)| format!("{k}={v:.2}"))
                .collect::<Vec<_>>()
                .join(" ");
            Panel {
                env: d.env.clone(),
                caption: format!("#{i} {env_text} ρ={:.3}", d.rho),
                lines: vec![Line {
                    colour: run_colour(i),
                    states: d.states.clone(),
                    end: EndMark::Black,
                }],
            }
        })
        .collect();
    figure::png(out, size, |root| {
        let (top, body) = root.split_vertically(title_h);
        top.draw(&Text::new(
            title.to_owned(),
            (12, 12),
            (FAMILY, 20).into_font().color(&BLACK),
        ))
        .map_err(|e| FigureError(e.to_string()))?;
        figure::map_grid(&body, task, &panels, cols)
    })
    .map_err(|e| DemoError::Plot(e.0))
}
