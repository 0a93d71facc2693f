//! Chart helpers shared by the tabs.

use ratatui::layout::{Constraint, Rect};
use ratatui::style::Style;
use ratatui::symbols::Marker;
use ratatui::text::Span;
use ratatui::widgets::{Axis, Block, Chart, Dataset, GraphType, Paragraph};
use ratatui::Frame;

use super::Theme;

/// One series: name and `(x, y)` points.
pub struct Series {
    /// Legend name.
    pub name: String,
    /// Points.
    pub points: Vec<(f64, f64)>,
    /// Drawn as points rather than a line.
    pub scatter: bool,
    /// Style (colour).
    pub style: Style,
}

impl Series {
    /// A line series coloured by its index.
    pub fn line(name: impl Into<String>, points: Vec<(f64, f64)>, theme: &Theme, n: usize) -> Self {
        Self {
            name: name.into(),
            points,
            scatter: false,
            style: theme.series(n),
        }
    }

    /// A scatter series coloured by its index.
    pub fn dots(name: impl Into<String>, points: Vec<(f64, f64)>, theme: &Theme, n: usize) -> Self {
        Self {
            name: name.into(),
            points,
            scatter: true,
            style: theme.series(n),
        }
    }
}

/// Bounds over every finite point, padded; `[0, 1]` when there is none.
fn bounds(series: &[Series], pick: impl Fn(&(f64, f64)) -> f64) -> [f64; 2] {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for s in series {
        for p in &s.points {
            let v = pick(p);
            if v.is_finite() {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
    }
    if !lo.is_finite() {
        return [0.0, 1.0];
    }
    if hi - lo < 1e-9 {
        let pad = lo.abs().max(1.0) * 0.05;
        return [lo - pad, hi + pad];
    }
    let pad = (hi - lo) * 0.05;
    [lo - pad, hi + pad]
}

fn label(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(0.01..10_000.0).contains(&a) {
        format!("{v:.1e}")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else {
        format!("{v:.2}")
    }
}

/// Draw `series` as a chart titled `title` into `area`; a placeholder text
/// when there is nothing to draw yet.
pub fn chart(frame: &mut Frame, area: Rect, title: &str, series: &[Series], empty: &str) {
    let block = Block::bordered().title(Span::raw(format!(" {title} ")));
    if series.iter().all(|s| s.points.is_empty()) || area.height < 4 {
        frame.render_widget(Paragraph::new(empty).block(block), area);
        return;
    }
    let x = bounds(series, |p| p.0);
    let mut y = bounds(series, |p| p.1);
    if series.iter().any(|s| s.scatter) {
        // Room above the points for the legend, so it hides none of them.
        y[1] += (y[1] - y[0]) * 0.5;
    }
    let datasets: Vec<Dataset> = series
        .iter()
        .map(|s| {
            Dataset::default()
                .name(s.name.clone())
                .marker(if s.scatter {
                    Marker::Dot
                } else {
                    Marker::Braille
                })
                .graph_type(if s.scatter {
                    GraphType::Scatter
                } else {
                    GraphType::Line
                })
                .style(s.style)
                .data(&s.points)
        })
        .collect();
    let chart = Chart::new(datasets)
        .block(block)
        .hidden_legend_constraints((Constraint::Ratio(1, 2), Constraint::Ratio(1, 2)))
        .x_axis(Axis::default().bounds(x).labels([label(x[0]), label(x[1])]))
        .y_axis(Axis::default().bounds(y).labels([label(y[0]), label(y[1])]));
    frame.render_widget(chart, area);
}
