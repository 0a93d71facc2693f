//! The three figures, each drawn once, generic over the plotters backend.

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{Curve, Figure, PbPoint, UpdatedPb, FONT_FAMILY};

mod panels;

pub(super) use panels::PanelsFigure;

/// Result of drawing onto a backend `DB`.
type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// Strong, distinct colours (Tableau 10) for groups and runs.
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Dark colours for updated PB markers, distinct from the light group dots.
const DARK: [RGBColor; 6] = [
    RGBColor(0, 0, 0),
    RGBColor(178, 24, 43),
    RGBColor(33, 65, 154),
    RGBColor(0, 104, 55),
    RGBColor(106, 61, 154),
    RGBColor(140, 81, 10),
];

/// Colour of the dashed task-angle line.
const TASK_GREY: RGBColor = RGBColor(60, 60, 60);

/// Colour of demonstration curves.
const DEMO_GREY: RGBColor = RGBColor(175, 175, 175);

/// The embedded font at `size` pixels.
fn font(size: u32) -> TextStyle<'static> {
    TextStyle::from((FONT_FAMILY, f64::from(size)).into_font())
}

/// Min and max of the finite values, or `None` if there are none.
fn finite_range(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// Pads `(lo, hi)` by `frac` of its width on each side; a (near) constant
/// range gets a fixed pad so the axis is never degenerate.
fn padded((lo, hi): (f64, f64), frac: f64) -> (f64, f64) {
    let width = hi - lo;
    let scale = lo.abs().max(hi.abs());
    if width <= 1e-12 * scale.max(1.0) {
        let pad = (scale * 0.1).max(0.1);
        (lo - pad, hi + pad)
    } else {
        (lo - width * frac, hi + width * frac)
    }
}

/// Splits a sequence of points into runs of finite points (a NaN breaks the line).
fn finite_runs(points: impl IntoIterator<Item = (f64, f64)>) -> Vec<Vec<(f64, f64)>> {
    let mut runs = Vec::new();
    let mut cur = Vec::new();
    for (x, y) in points {
        if x.is_finite() && y.is_finite() {
            cur.push((x, y));
        } else if !cur.is_empty() {
            runs.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        runs.push(cur);
    }
    runs
}

/// Formats a tick value compactly in scientific notation (`1e-3`, `2.5e-2`).
fn sci(v: f64) -> String {
    let s = format!("{v:.1e}");
    s.replace(".0e", "e")
}

/// Shortens `s` to at most `max` characters, ending in an ellipsis if cut.
fn truncate(s: &str, max: usize) -> String {
    if s.chars().count() <= max {
        s.to_string()
    } else {
        let mut t: String = s.chars().take(max.saturating_sub(1)).collect();
        t.push('…');
        t
    }
}

/// How a legend entry is drawn.
enum Mark {
    /// A filled dot.
    Dot(RGBColor),
    /// Updated-PB marker number `.0` (see [`draw_marker`]).
    Marker(usize, RGBColor),
    /// A solid line of the given width.
    Line(RGBColor, u32),
    /// A dashed line.
    Dashed(RGBColor),
}

/// Draws updated-PB marker shape `shape` (cross, triangle, square, cycling) at `at`.
fn draw_marker<DB: DrawingBackend, CT: CoordTranslate>(
    area: &DrawingArea<DB, CT>,
    at: CT::From,
    shape: usize,
    col: RGBColor,
) -> DrawResult<DB>
where
    CT::From: Clone + 'static,
{
    match shape % 3 {
        0 => area.draw(&(EmptyElement::at(at) + Cross::new((0, 0), 8, col.stroke_width(3)))),
        1 => area.draw(&(EmptyElement::at(at) + TriangleMarker::new((0, 0), 10, col.filled()))),
        _ => area.draw(&(EmptyElement::at(at) + Rectangle::new([(-7, -7), (7, 7)], col.filled()))),
    }
}

/// Draws a framed legend into the side panel `area`.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(Mark, String)],
) -> DrawResult<DB> {
    if entries.is_empty() {
        return Ok(());
    }
    const ROW: i32 = 26;
    const TOP: i32 = 40;
    let (w, _) = area.dim_in_pixel();
    let w = i32::try_from(w).unwrap_or(i32::MAX);
    let rows = i32::try_from(entries.len()).unwrap_or(i32::MAX / ROW - 4);
    area.draw(&Rectangle::new(
        [(4, TOP - 24), (w - 10, TOP + rows * ROW)],
        WHITE.filled(),
    ))?;
    area.draw(&Rectangle::new(
        [(4, TOP - 24), (w - 10, TOP + rows * ROW)],
        BLACK.mix(0.5).stroke_width(1),
    ))?;
    let text_style = font(15).pos(Pos::new(HPos::Left, VPos::Center));
    for (i, (mark, text)) in entries.iter().enumerate() {
        let y = TOP + i32::try_from(i).unwrap_or(0) * ROW;
        match mark {
            Mark::Dot(c) => area.draw(&Circle::new((25, y), 6, c.filled()))?,
            Mark::Marker(k, c) => draw_marker(area, (25, y), *k, *c)?,
            Mark::Line(c, width) => area.draw(&PathElement::new(
                vec![(10, y), (40, y)],
                c.stroke_width(*width),
            ))?,
            Mark::Dashed(c) => area.draw(&DashedPathElement::new(
                vec![(10, y), (40, y)],
                7,
                4,
                c.stroke_width(2),
            ))?,
        }
        let max_chars = usize::try_from((w - 60) / 8).unwrap_or(10).max(6);
        area.draw(&Text::new(
            truncate(text, max_chars),
            (48, y),
            text_style.clone(),
        ))?;
    }
    Ok(())
}

/// Writes `msg` centred in `area` (used when there is nothing to plot).
fn draw_no_data<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, msg: &str) -> DrawResult<DB> {
    let (w, h) = area.dim_in_pixel();
    let w = i32::try_from(w).unwrap_or(0);
    let h = i32::try_from(h).unwrap_or(0);
    area.draw(&Text::new(
        msg.to_string(),
        (w / 2, h / 2),
        font(20)
            .color(&BLACK.mix(0.6))
            .pos(Pos::new(HPos::Center, VPos::Center)),
    ))
}

/// The training-loss figure.
pub(super) struct LossFigure<'a> {
    /// Loss per epoch.
    pub loss: &'a [f64],
}

impl Figure for LossFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let valid = |v: f64| v.is_finite() && v > 0.0;
        let good: Vec<f64> = self.loss.iter().copied().filter(|&v| valid(v)).collect();
        let mut title = String::from("Training loss");
        if let (Some(last), Some(min)) = (good.last(), good.iter().copied().reduce(f64::min)) {
            title.push_str(&format!(
                " ({} epochs; final {}, min {})",
                self.loss.len(),
                sci(*last),
                sci(min)
            ));
        }
        let area = root.margin(8, 0, 0, 0).titled(&title, font(24))?;
        let (lo, hi) = match finite_range(good.iter().copied()) {
            None => (1e-3, 1.0),
            Some((lo, hi)) if hi / lo < 1.01 => (lo / 2.0, hi * 2.0),
            Some((lo, hi)) => {
                let k = (hi / lo).powf(0.05);
                (lo / k, hi * k)
            }
        };
        let n = self.loss.len();
        let (x0, x1) = if n <= 1 { (0.0, 2.0) } else { (1.0, n as f64) };
        let mut chart = ChartBuilder::on(&area)
            .margin(15)
            .margin_right(35)
            .x_label_area_size(55)
            .y_label_area_size(85)
            .build_cartesian_2d(x0..x1, (lo..hi).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("epoch")
            .y_desc("loss (log scale)")
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| sci(*v))
            .label_style(font(15))
            .axis_desc_style(font(18))
            .max_light_lines(4)
            .light_line_style(BLACK.mix(0.05))
            .bold_line_style(BLACK.mix(0.15))
            .draw()?;
        let pts = self.loss.iter().enumerate().map(|(i, &v)| {
            let y = if valid(v) { v } else { f64::NAN };
            ((i + 1) as f64, y)
        });
        for run in finite_runs(pts) {
            if run.len() == 1 {
                chart.draw_series(std::iter::once(Circle::new(run[0], 4, PALETTE[0].filled())))?;
            } else {
                chart.draw_series(LineSeries::new(run, PALETTE[0].stroke_width(2)))?;
            }
        }
        if good.is_empty() {
            draw_no_data(&area, "no finite positive loss values")?;
        }
        Ok(())
    }
}

/// First two dimensions of `p` as a plot coordinate (`p2 = 0` for 1-D).
fn xy(p: &[f64]) -> Option<(f64, f64)> {
    let c = match p {
        [] => return None,
        [a] => (*a, 0.0),
        [a, b, ..] => (*a, *b),
    };
    (c.0.is_finite() && c.1.is_finite()).then_some(c)
}

/// The parametric-bias space figure.
pub(super) struct PbFigure<'a> {
    /// Learnt PB vectors.
    pub points: &'a [PbPoint],
    /// Updated PB vectors.
    pub updated: &'a [UpdatedPb],
}

impl Figure for PbFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let dim = self
            .points
            .iter()
            .map(|p| p.p.len())
            .chain(self.updated.iter().map(|u| u.p.len()))
            .max()
            .unwrap_or(0);
        let mut title = String::from("Parametric bias space");
        if dim > 2 {
            title.push_str(&format!(" (first 2 of {dim} PB dimensions)"));
        } else if dim == 1 {
            title.push_str(" (1-D PB, plotted at p2 = 0)");
        }
        let area = root.margin(8, 0, 0, 0).titled(&title, font(24))?;
        let w = i32::try_from(area.dim_in_pixel().0).unwrap_or(0);
        let (plot, legend) = area.split_horizontally(w * 76 / 100);

        let coords: Vec<(f64, f64)> = self
            .points
            .iter()
            .filter_map(|p| xy(&p.p))
            .chain(self.updated.iter().flat_map(|u| {
                u.trail
                    .iter()
                    .filter_map(|t| xy(t))
                    .chain(xy(&u.p))
                    .collect::<Vec<_>>()
            }))
            .collect();
        let (xl, xh) = finite_range(coords.iter().map(|c| c.0)).unwrap_or((-1.0, 1.0));
        let (yl, yh) = finite_range(coords.iter().map(|c| c.1)).unwrap_or((-1.0, 1.0));
        let (xl, xh) = padded((xl, xh), 0.08);
        let (yl, yh) = padded((yl, yh), 0.08);
        // Extra room on the right and top for the text labels.
        let (xl, xh) = (xl, xh + (xh - xl) * 0.12);
        let (yl, yh) = (yl, yh + (yh - yl) * 0.05);

        let mut chart = ChartBuilder::on(&plot)
            .margin(15)
            .x_label_area_size(55)
            .y_label_area_size(75)
            .build_cartesian_2d(xl..xh, yl..yh)?;
        chart
            .configure_mesh()
            .x_desc("p1")
            .y_desc(if dim == 1 {
                "p2 (absent: 1-D PB)"
            } else {
                "p2"
            })
            .label_style(font(15))
            .axis_desc_style(font(18))
            .max_light_lines(4)
            .light_line_style(BLACK.mix(0.05))
            .bold_line_style(BLACK.mix(0.15))
            .draw()?;

        let mut groups: Vec<&str> = Vec::new();
        for p in self.points {
            if !groups.contains(&p.group.as_str()) {
                groups.push(&p.group);
            }
        }
        let group_colour = |g: &str| {
            let i = groups.iter().position(|x| *x == g).unwrap_or(0);
            PALETTE[i % PALETTE.len()]
        };

        chart.draw_series(self.points.iter().filter_map(|pt| {
            let c = xy(&pt.p)?;
            let col = group_colour(&pt.group);
            Some(
                EmptyElement::at(c)
                    + Circle::new((0, 0), 6, col.filled())
                    + Text::new(pt.label.clone(), (9, -18), font(14)),
            )
        }))?;

        let plotting = chart.plotting_area();
        let mut any_trail = false;
        for (i, u) in self.updated.iter().enumerate() {
            let col = DARK[i % DARK.len()];
            let trail: Vec<(f64, f64)> = u.trail.iter().filter_map(|t| xy(t)).collect();
            if !trail.is_empty() {
                any_trail = true;
                let mut line = trail.clone();
                line.extend(xy(&u.p));
                plotting.draw(&PathElement::new(line, col.mix(0.6).stroke_width(1)))?;
                for &c in &trail {
                    plotting.draw(&Circle::new(c, 2, col.mix(0.6).filled()))?;
                }
                plotting.draw(&Circle::new(trail[0], 5, col.mix(0.8).stroke_width(1)))?;
            }
            if let Some(c) = xy(&u.p) {
                draw_marker(plotting, c, i, col)?;
                plotting.draw(
                    &(EmptyElement::at(c)
                        + Text::new(u.condition.clone(), (11, 2), font(17).color(&col))),
                )?;
            }
        }

        if coords.is_empty() {
            draw_no_data(&plot, "no parametric bias values to plot")?;
        }

        let mut entries: Vec<(Mark, String)> = groups
            .iter()
            .enumerate()
            .map(|(i, g)| (Mark::Dot(PALETTE[i % PALETTE.len()]), (*g).to_string()))
            .collect();
        for (i, u) in self.updated.iter().enumerate() {
            entries.push((
                Mark::Marker(i, DARK[i % DARK.len()]),
                format!("updated p: {}", u.condition),
            ));
        }
        if any_trail {
            entries.push((
                Mark::Line(RGBColor(90, 90, 90), 1),
                "update trail".to_string(),
            ));
        }
        draw_legend(&legend, &entries)
    }
}

/// The angle and force figure.
pub(super) struct CurvesFigure<'a> {
    /// Demonstrations (thin grey).
    pub demos: &'a [Curve],
    /// Generated runs (strong colours).
    pub runs: &'a [Curve],
    /// Task angle \[deg\].
    pub theta_task_deg: f64,
}

/// A tick-indexed series as plot points (NaN kept: [`finite_runs`] splits on it).
fn series(values: &[f64]) -> impl Iterator<Item = (f64, f64)> + '_ {
    values.iter().enumerate().map(|(i, &v)| (i as f64, v))
}

/// What one panel of [`CurvesFigure`] shows.
struct Panel<'a> {
    /// Selects the series of a curve.
    pick: fn(&Curve) -> &[f64],
    /// Y axis caption.
    y_desc: &'a str,
    /// X axis caption (empty: none).
    x_desc: &'a str,
    /// X range.
    x: (f64, f64),
    /// Y range.
    y: (f64, f64),
    /// Task angle line, if any.
    task: Option<f64>,
}

impl CurvesFigure<'_> {
    /// Draws one panel: `pick` selects the series of a curve.
    fn panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        spec: &Panel<'_>,
    ) -> DrawResult<DB> {
        let Panel {
            pick,
            y_desc,
            x_desc,
            x: (x0, x1),
            y: (y0, y1),
            task,
        } = *spec;
        let mut chart = ChartBuilder::on(area)
            .margin(12)
            .x_label_area_size(if x_desc.is_empty() { 30 } else { 50 })
            .y_label_area_size(75)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        let mut mesh = chart.configure_mesh();
        mesh.y_desc(y_desc)
            .x_label_formatter(&|v| format!("{v:.0}"))
            .label_style(font(15))
            .axis_desc_style(font(18))
            .max_light_lines(4)
            .light_line_style(BLACK.mix(0.05))
            .bold_line_style(BLACK.mix(0.15));
        if !x_desc.is_empty() {
            mesh.x_desc(x_desc);
        }
        mesh.draw()?;
        for d in self.demos {
            for run in finite_runs(series(pick(d))) {
                chart.draw_series(LineSeries::new(run, DEMO_GREY.stroke_width(1)))?;
            }
        }
        if let Some(t) = task {
            chart.draw_series(DashedLineSeries::new(
                vec![(x0, t), (x1, t)],
                10,
                6,
                TASK_GREY.stroke_width(2),
            ))?;
        }
        for (i, r) in self.runs.iter().enumerate() {
            let col = PALETTE[i % PALETTE.len()];
            for run in finite_runs(series(pick(r))) {
                if run.len() == 1 {
                    chart.draw_series(std::iter::once(Circle::new(run[0], 3, col.filled())))?;
                } else {
                    chart.draw_series(LineSeries::new(run, col.stroke_width(3)))?;
                }
            }
        }
        Ok(())
    }
}

impl Figure for CurvesFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let area = root.margin(8, 0, 0, 0).titled(
            "Joint angle and force: demonstrations vs. generated runs",
            font(24),
        )?;
        let w = i32::try_from(area.dim_in_pixel().0).unwrap_or(0);
        let (plots, legend) = area.split_horizontally(w * 76 / 100);
        let panels = plots.split_evenly((2, 1));

        let all = || self.demos.iter().chain(self.runs.iter());
        let len = all()
            .map(|c| c.theta_deg.len().max(c.force_n.len()))
            .max()
            .unwrap_or(0);
        let x_range = (0.0, (len.saturating_sub(1)).max(1) as f64);
        let task = self
            .theta_task_deg
            .is_finite()
            .then_some(self.theta_task_deg);
        let theta = finite_range(all().flat_map(|c| c.theta_deg.iter().copied()).chain(task))
            .map_or((0.0, 90.0), |r| padded(r, 0.06));
        let force = finite_range(
            all()
                .flat_map(|c| c.force_n.iter().copied())
                .chain(std::iter::once(0.0)),
        )
        .map_or((0.0, 1.0), |r| {
            let (lo, hi) = padded(r, 0.06);
            (if r.0 >= 0.0 { 0.0 } else { lo }, hi)
        });

        self.panel(
            &panels[0],
            &Panel {
                pick: |c| &c.theta_deg,
                y_desc: "angle θ [deg]",
                x_desc: "",
                x: x_range,
                y: theta,
                task,
            },
        )?;
        self.panel(
            &panels[1],
            &Panel {
                pick: |c| &c.force_n,
                y_desc: "||f|| [N]",
                x_desc: "tick",
                x: x_range,
                y: force,
                task: None,
            },
        )?;
        if len == 0 {
            draw_no_data(&plots, "no curves to plot")?;
        }

        let mut entries: Vec<(Mark, String)> = Vec::new();
        if !self.demos.is_empty() {
            entries.push((
                Mark::Line(DEMO_GREY, 2),
                format!("demonstrations ({})", self.demos.len()),
            ));
        }
        for (i, r) in self.runs.iter().enumerate() {
            entries.push((Mark::Line(PALETTE[i % PALETTE.len()], 3), r.label.clone()));
        }
        if let Some(t) = task {
            entries.push((Mark::Dashed(TASK_GREY), format!("task angle {t:.1}°")));
        }
        draw_legend(&legend, &entries)
    }
}
