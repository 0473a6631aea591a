//! Small multiples of demonstrations over their environments, as PNG (plotters, bitmap
//! backend, the embedded DejaVu Sans font: no system fonts needed).
//!
//! One panel per run, in index order, eight to a row: the world window with the initial set
//! (grey box) and the task's regions as discs or boxes (cover blue, avoid red, goal green, any
//! other region grey), the run's path in its own colour with a dot per sample (dots bunch up
//! where the car is slow), a ring at the start and a filled dot at the end, and a caption
//! with the run's number, environment and ρ.

use super::{Demo, DemoError};
use crate::figure::style::{FAMILY, run_colour};
use crate::figure::{self, EndMark, FigureError, Line, Panel};
use crate::task::Task;
use plotters::prelude::*;
use std::path::Path;

/// Panel width in pixels; the height adds the caption so the map itself is square.
const PANEL: u32 = 300;
/// Caption height in a panel.
const CAPTION: u32 = 24;
/// Panels per row at most.
const COLS: usize = 8;
/// Panels drawn at most (the first ones; the title says how many there are).
pub const MAX_PANELS: usize = 96;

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
