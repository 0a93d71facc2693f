//! A grid of small panels of lines over time, one legend for all: the
//! paper's `||theta_t - theta_init||_2` figure (trials before and after an
//! update, and their averages, per condition).

use plotters::coord::Shift;
use plotters::prelude::*;

use super::super::{Figure, SeriesPanel};
use super::PALETTE;
use super::{draw_legend, draw_no_data, finite_range, finite_runs, font, padded, DrawResult, Mark};

/// Every panel of one figure, laid out in `columns` columns.
pub(in crate::experiment::report) struct PanelsFigure<'a> {
    /// Figure title.
    pub title: &'a str,
    /// The panels, in reading order.
    pub panels: &'a [SeriesPanel],
    /// Columns of the grid.
    pub columns: usize,
    /// Seconds per sample of every line.
    pub dt_s: f64,
    /// Y axis caption.
    pub y_desc: &'a str,
    /// Each panel its own y range (signals of different units), instead of
    /// one range from 0 for all.
    pub per_panel_y: bool,
}

impl<'a> PanelsFigure<'a> {
    /// `panels` in `columns` columns, sampled every `dt_s` seconds, one y
    /// range from 0 for all and no y caption.
    pub fn new(title: &'a str, panels: &'a [SeriesPanel], columns: usize, dt_s: f64) -> Self {
        PanelsFigure {
            title,
            panels,
            columns,
            dt_s,
            y_desc: "",
            per_panel_y: false,
        }
    }
}

/// The colour of line group `group`.
fn colour(group: usize) -> RGBColor {
    PALETTE[group % PALETTE.len()]
}

impl Figure for PanelsFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let area = root.margin(8, 0, 0, 0).titled(self.title, font(24))?;
        let w = i32::try_from(area.dim_in_pixel().0).unwrap_or(0);
        let (plots, legend) = area.split_horizontally(w * 80 / 100);
        if self.panels.is_empty() {
            return draw_no_data(&plots, "no trials to plot");
        }
        let columns = self.columns.max(1);
        let rows = self.panels.len().div_ceil(columns);
        let cells = plots.split_evenly((rows, columns));
        let lines = || self.panels.iter().flat_map(|p| p.lines.iter());
        let len = lines().map(|l| l.values.len()).max().unwrap_or(0);
        let x_max = (len.saturating_sub(1)).max(1) as f64 * self.dt_s;
        let y = finite_range(
            lines()
                .flat_map(|l| l.values.iter().copied())
                .chain(std::iter::once(0.0)),
        )
        .map_or((0.0, 1.0), |r| (0.0, padded(r, 0.05).1));
        for (panel, cell) in self.panels.iter().zip(&cells) {
            let y = if self.per_panel_y {
                finite_range(panel.lines.iter().flat_map(|l| l.values.iter().copied()))
                    .map_or((0.0, 1.0), |r| padded(r, 0.05))
            } else {
                y
            };
            let mut chart = ChartBuilder::on(cell)
                .caption(&panel.title, font(17))
                .margin(8)
                .x_label_area_size(40)
                .y_label_area_size(55)
                .build_cartesian_2d(0.0..x_max, y.0..y.1)?;
            chart
                .configure_mesh()
                .x_desc("time [s]")
                .y_desc(self.y_desc)
                .label_style(font(13))
                .axis_desc_style(font(14))
                .max_light_lines(3)
                .light_line_style(BLACK.mix(0.05))
                .bold_line_style(BLACK.mix(0.15))
                .draw()?;
            // Thin lines first, the bold ones (averages) on top.
            for bold in [false, true] {
                for line in panel.lines.iter().filter(|l| l.bold == bold) {
                    let style = if bold {
                        colour(line.group).stroke_width(3)
                    } else {
                        colour(line.group).mix(0.45).stroke_width(1)
                    };
                    let points = line
                        .values
                        .iter()
                        .enumerate()
                        .map(|(i, &v)| (i as f64 * self.dt_s, v));
                    for run in finite_runs(points) {
                        chart.draw_series(LineSeries::new(run, style))?;
                    }
                }
            }
        }
        // One legend entry per (group, bold) kind, as the first panel names them.
        let mut entries: Vec<(Mark, String)> = Vec::new();
        let mut seen = Vec::new();
        for line in lines() {
            if !seen.contains(&(line.group, line.bold)) {
                seen.push((line.group, line.bold));
                let width = if line.bold { 3 } else { 1 };
                entries.push((Mark::Line(colour(line.group), width), line.legend.clone()));
            }
        }
        draw_legend(&legend, &entries)
    }
}
