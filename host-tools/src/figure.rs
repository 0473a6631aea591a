//! Figures of closed-loop results (PNG via plotters' bitmap backend, in the shared look of
//! [`style`]): trajectories over their environments, box plots of robustness,
//! empirical distributions of step times, success-rate bars beside the paper's.
//!
//! Each drawing function draws into a caller's [`Area`], so a figure can combine several.

pub mod style;

use crate::stats::quantile;
use crate::task::{Channel, Env, Task};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::path::Path;
use style::{FAMILY, font_registered, outline, region_colour};

/// A drawing area of a bitmap.
pub type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// A figure that could not be drawn or written: one line.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FigureError(pub String);

impl std::fmt::Display for FigureError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for FigureError {}

fn err(e: impl std::fmt::Display) -> FigureError {
    FigureError(format!("drawing: {e}"))
}

/// Opens a `w × h` PNG at `path`, white, with the font registered; `draw` fills it.
pub fn png(
    path: &Path,
    (w, h): (u32, u32),
    draw: impl FnOnce(&Area<'_>) -> Result<(), FigureError>,
) -> Result<(), FigureError> {
    if !font_registered() {
        return Err(FigureError("the embedded font did not load".into()));
    }
    let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    draw(&root)?;
    root.present()
        .map_err(|e| FigureError(format!("{}: {e}", path.display())))
}

/// A title line at the top of `area`; returns the rest.
pub fn titled<'a>(area: &Area<'a>, title: &str) -> Result<Area<'a>, FigureError> {
    let (top, body) = area.split_vertically(36);
    top.draw(&Text::new(
        title.to_owned(),
        (12, 10),
        (FAMILY, 19).into_font().color(&BLACK),
    ))
    .map_err(err)?;
    Ok(body)
}

/// Colour of the paper's strategies by name, or a spread of hues for other labels.
pub fn strategy_colour(name: &str, i: usize) -> RGBColor {
    match name {
        "open-loop" => RGBColor(120, 120, 120),
        "tf" | "TF" => RGBColor(31, 119, 180),
        "tfstar1" | "TF*-1" => RGBColor(255, 127, 14),
        "tfstar3" | "TF*-3" => RGBColor(44, 160, 44),
        "baseline" => RGBColor(148, 103, 189),
        _ => style::run_colour(i),
    }
}

/// One path drawn over an environment.
#[derive(Clone, Debug)]
pub struct Line {
    /// Colour.
    pub colour: RGBColor,
    /// States `[x, y, …]`.
    pub states: Vec<[f32; 4]>,
    /// How its last sample is marked.
    pub end: EndMark,
}

/// The marker on a path's last sample.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EndMark {
    /// A dot in the path's colour (radius 4): several paths per panel.
    Colour,
    /// A larger black dot (radius 5): one path per panel, as in the demonstration plots.
    Black,
}

/// A map panel: an environment and paths over it.
#[derive(Clone, Debug)]
pub struct Panel {
    /// The environment whose regions are drawn.
    pub env: Env,
    /// Caption.
    pub caption: String,
    /// Paths.
    pub lines: Vec<Line>,
}

/// How a map panel is drawn beyond its regions and paths ([`MapLook::default`]: neither).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MapLook {
    /// Axis ticks with their values and the axis names `x (m)`, `y (m)`.
    pub axes: bool,
    /// Paths from the widest (the first) to the narrowest (the last), so that paths which
    /// coincide (strategies with the same trajectory) all stay visible.
    pub nested: bool,
}

/// Draws a map panel: the task's regions in `panel.env`, each path with a dot per sample,
/// a ring at its start and a filled dot at its end.
pub fn map_panel(area: &Area<'_>, task: &Task, panel: &Panel) -> Result<(), FigureError> {
    map_panel_with(area, task, panel, MapLook::default())
}

/// [`map_panel`] drawn with `look`.
pub fn map_panel_with(
    area: &Area<'_>,
    task: &Task,
    panel: &Panel,
    look: MapLook,
) -> Result<(), FigureError> {
    let world = task.world();
    let mut builder = ChartBuilder::on(area);
    builder.margin(6).caption(&panel.caption, (FAMILY, 15));
    if look.axes {
        builder.x_label_area_size(34).y_label_area_size(40);
    }
    let mut chart = builder
        .build_cartesian_2d(world.x[0]..world.x[1], world.y[0]..world.y[1])
        .map_err(err)?;
    if look.axes {
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(6)
            .y_labels(8)
            .x_desc("x (m)")
            .y_desc("y (m)")
            .label_style((FAMILY, 12))
            .axis_desc_style((FAMILY, 13))
            .draw()
            .map_err(err)?;
    }
    chart
        .plotting_area()
        .fill(&RGBColor(250, 250, 250))
        .map_err(err)?;
    for (c, shape) in task.channels().iter().zip(task.channel_shapes(&panel.env)) {
        let colour = match *c {
            Channel::Initial => RGBColor(200, 200, 200),
            Channel::Region(r) => region_colour(task, r),
        };
        chart
            .draw_series(std::iter::once(Polygon::new(
                outline(&shape),
                colour.mix(0.45).filled(),
            )))
            .map_err(err)?;
    }
    let n = panel.lines.len();
    for (j, line) in panel.lines.iter().enumerate() {
        let pts: Vec<(f64, f64)> = line
            .states
            .iter()
            .map(|x| (f64::from(x[0]), f64::from(x[1])))
            .collect();
        // Nested: the first path 2 px wider per path drawn after it, dots alike.
        let extra = if look.nested {
            2 * (n - 1 - j) as u32
        } else {
            0
        };
        chart
            .draw_series(LineSeries::new(
                pts.iter().copied(),
                line.colour.stroke_width(2 + extra),
            ))
            .map_err(err)?;
        chart
            .draw_series(
                pts.iter()
                    .map(|&p| Circle::new(p, 2 + extra / 2, line.colour.filled())),
            )
            .map_err(err)?;
        if let (Some(&first), Some(&last)) = (pts.first(), pts.last()) {
            let end = match line.end {
                EndMark::Colour => Circle::new(last, 4, line.colour.filled()),
                EndMark::Black => Circle::new(last, 5, BLACK.filled()),
            };
            chart
                .draw_series([Circle::new(first, 5, BLACK.stroke_width(2)), end])
                .map_err(err)?;
        }
    }
    chart
        .plotting_area()
        .draw(&Rectangle::new(
            [(world.x[0], world.y[0]), (world.x[1], world.y[1])],
            RGBColor(160, 160, 160).stroke_width(1),
        ))
        .map_err(err)?;
    Ok(())
}

/// Small multiples of map panels, `cols` to a row.
pub fn map_grid(
    area: &Area<'_>,
    task: &Task,
    panels: &[Panel],
    cols: usize,
) -> Result<(), FigureError> {
    map_grid_with(area, task, panels, cols, MapLook::default())
}

/// [`map_grid`] with every panel drawn with `look`.
pub fn map_grid_with(
    area: &Area<'_>,
    task: &Task,
    panels: &[Panel],
    cols: usize,
    look: MapLook,
) -> Result<(), FigureError> {
    if panels.is_empty() {
        return Ok(());
    }
    let cols = cols.clamp(1, panels.len());
    let rows = panels.len().div_ceil(cols);
    for (p, a) in panels.iter().zip(area.split_evenly((rows, cols)).iter()) {
        map_panel_with(a, task, p, look)?;
    }
    Ok(())
}

/// Legend entries for the regions [`map_panel`] fills: the initial set, then each region by
/// name, in the colours the panels show (the fill over the panel's background).
pub fn region_legend(task: &Task) -> Vec<(String, RGBColor)> {
    // The panels fill with 45 % opacity over RGB(250, 250, 250).
    let shown = |c: RGBColor| {
        let m = |v: u8| (0.45 * f64::from(v) + 0.55 * 250.0).round() as u8;
        RGBColor(m(c.0), m(c.1), m(c.2))
    };
    let mut v = Vec::new();
    for c in task.channels() {
        match *c {
            Channel::Initial => v.push(("initial set".to_owned(), shown(RGBColor(200, 200, 200)))),
            Channel::Region(r) => {
                if let Some(region) = task.regions().get(r) {
                    v.push((region.name.clone(), shown(region_colour(task, r))));
                }
            }
        }
    }
    v
}

/// A legend row: a coloured swatch and a label per entry.
pub fn legend(area: &Area<'_>, entries: &[(String, RGBColor)]) -> Result<(), FigureError> {
    let mut x = 12i32;
    for (label, c) in entries {
        area.draw(&Rectangle::new([(x, 8), (x + 22, 20)], c.filled()))
            .map_err(err)?;
        area.draw(&Text::new(
            label.clone(),
            (x + 28, 6),
            (FAMILY, 15).into_font().color(&BLACK),
        ))
        .map_err(err)?;
        x += 52 + 10 * label.chars().count() as i32;
    }
    Ok(())
}

fn label_at(labels: &[String], x: f64) -> String {
    let i = x.round();
    if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < labels.len() {
        labels[i as usize].clone()
    } else {
        String::new()
    }
}

fn value_range(groups: &[(String, Vec<f64>)], extra: &[f64]) -> (f64, f64) {
    let vals = groups
        .iter()
        .flat_map(|(_, v)| v.iter().copied())
        .chain(extra.iter().copied())
        .filter(|v| v.is_finite());
    let (lo, hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.08).max(0.05);
    (lo - pad, hi + pad)
}

/// A chart with one x slot per label (slot `i` at `x = i`) and a value axis over `y`, mesh and
/// labels drawn: the frame of [`boxplot`] and [`bars`].
fn category_chart<'a, 'b>(
    area: &'a Area<'b>,
    labels: &[String],
    y: std::ops::Range<f64>,
    y_label: &str,
) -> Result<
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    FigureError,
> {
    let k = labels.len().max(1);
    let mut chart = ChartBuilder::on(area)
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(-0.5..k as f64 - 0.5, y)
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(k)
        .x_label_formatter(&|x| label_at(labels, *x))
        .y_desc(y_label)
        .label_style((FAMILY, 14))
        .draw()
        .map_err(err)?;
    Ok(chart)
}

/// Box plots (quartiles, whiskers to the furthest value within 1.5 IQR, every value as a
/// jittered dot), one per group, with a dashed line at 0 and optional reference markers
/// (`paper[i]`: a red diamond at group `i`'s reference value).
pub fn boxplot(
    area: &Area<'_>,
    y_label: &str,
    groups: &[(String, Vec<f64>)],
    paper: &[Option<f64>],
) -> Result<(), FigureError> {
    let labels: Vec<String> = groups.iter().map(|g| g.0.clone()).collect();
    let refs: Vec<f64> = paper.iter().flatten().copied().collect();
    let (lo, hi) = value_range(groups, &refs);
    let k = groups.len().max(1);
    let mut chart = category_chart(area, &labels, lo..hi, y_label)?;
    if lo < 0.0 && hi > 0.0 {
        chart
            .draw_series(DashedLineSeries::new(
                [(-0.5, 0.0), (k as f64 - 0.5, 0.0)],
                6,
                4,
                RGBColor(200, 0, 0).stroke_width(1),
            ))
            .map_err(err)?;
    }
    for (i, (name, vals)) in groups.iter().enumerate() {
        let mut s: Vec<f64> = vals.iter().copied().filter(|v| v.is_finite()).collect();
        if s.is_empty() {
            continue;
        }
        s.sort_by(f64::total_cmp);
        let c = strategy_colour(name, i);
        let x = i as f64;
        let q = |p: f64| quantile(&s, p).unwrap_or(0.0);
        let (q1, q2, q3) = (q(0.25), q(0.5), q(0.75));
        let iqr = q3 - q1;
        let wlo = s
            .iter()
            .copied()
            .find(|&v| v >= q1 - 1.5 * iqr)
            .unwrap_or(q1);
        let whi = s
            .iter()
            .rev()
            .copied()
            .find(|&v| v <= q3 + 1.5 * iqr)
            .unwrap_or(q3);
        // Every value, jittered deterministically across the box width.
        chart
            .draw_series(s.iter().enumerate().map(|(j, &v)| {
                let jit = ((j as f64 * 0.618_034) % 1.0 - 0.5) * 0.5;
                Circle::new((x + jit, v), 2, c.mix(0.35).filled())
            }))
            .map_err(err)?;
        chart
            .draw_series([
                Rectangle::new([(x - 0.3, q1), (x + 0.3, q3)], c.stroke_width(2)),
                Rectangle::new([(x - 0.3, q1), (x + 0.3, q3)], c.mix(0.15).filled()),
            ])
            .map_err(err)?;
        let st = c.stroke_width(2);
        chart
            .draw_series([
                PathElement::new([(x - 0.3, q2), (x + 0.3, q2)], BLACK.stroke_width(3)),
                PathElement::new([(x, q3), (x, whi)], st),
                PathElement::new([(x, q1), (x, wlo)], st),
                PathElement::new([(x - 0.15, whi), (x + 0.15, whi)], st),
                PathElement::new([(x - 0.15, wlo), (x + 0.15, wlo)], st),
            ])
            .map_err(err)?;
        if let Some(Some(p)) = paper.get(i) {
            let d = 0.08;
            chart
                .draw_series(std::iter::once(Polygon::new(
                    vec![
                        (x + 0.42 - d, *p),
                        (x + 0.42, *p + (hi - lo) * 0.015),
                        (x + 0.42 + d, *p),
                        (x + 0.42, *p - (hi - lo) * 0.015),
                    ],
                    RGBColor(220, 0, 0).filled(),
                )))
                .map_err(err)?;
        }
    }
    Ok(())
}

/// Empirical distribution functions of positive values (e.g. step times in ms) on a log
/// axis, one curve per group.
pub fn ecdf(
    area: &Area<'_>,
    x_label: &str,
    groups: &[(String, Vec<f64>)],
) -> Result<(), FigureError> {
    let all = groups
        .iter()
        .flat_map(|(_, v)| v.iter().copied())
        .filter(|v| v.is_finite() && *v > 0.0);
    let (lo, hi) = all.fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
    let (lo, hi) = if lo.is_finite() {
        (lo / 1.5, hi * 1.5)
    } else {
        (1e-3, 1.0)
    };
    let mut chart = ChartBuilder::on(area)
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d((lo..hi).log_scale(), 0.0..1.0)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc("fraction of steps ≤ x")
        .label_style((FAMILY, 14))
        .draw()
        .map_err(err)?;
    for (i, (name, vals)) in groups.iter().enumerate() {
        let mut s: Vec<f64> = vals
            .iter()
            .copied()
            .filter(|v| v.is_finite() && *v > 0.0)
            .collect();
        if s.is_empty() {
            continue;
        }
        s.sort_by(f64::total_cmp);
        let n = s.len() as f64;
        let c = strategy_colour(name, i);
        let pts: Vec<(f64, f64)> = s
            .iter()
            .enumerate()
            .map(|(j, &v)| (v, (j + 1) as f64 / n))
            .collect();
        chart
            .draw_series(LineSeries::new(pts, c.stroke_width(2)))
            .map_err(err)?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], c.stroke_width(3)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FAMILY, 14))
        .draw()
        .map_err(err)?;
    Ok(())
}

/// Bars of our values (filled) beside reference values (hatched grey), in percent.
pub fn bars(
    area: &Area<'_>,
    y_label: &str,
    groups: &[(String, f64, Option<f64>)],
) -> Result<(), FigureError> {
    let labels: Vec<String> = groups.iter().map(|g| g.0.clone()).collect();
    let mut chart = category_chart(area, &labels, 0.0..105.0, y_label)?;
    for (i, (name, ours, paper)) in groups.iter().enumerate() {
        let x = i as f64;
        let c = strategy_colour(name, i);
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(x - 0.35, 0.0), (x, *ours)],
                c.filled(),
            )))
            .map_err(err)?;
        if let Some(p) = paper {
            chart
                .draw_series([
                    Rectangle::new([(x, 0.0), (x + 0.35, *p)], RGBColor(200, 200, 200).filled()),
                    Rectangle::new([(x, 0.0), (x + 0.35, *p)], BLACK.stroke_width(1)),
                ])
                .map_err(err)?;
        }
    }
    Ok(())
}
