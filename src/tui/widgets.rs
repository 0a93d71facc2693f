//! Chart helpers shared by the tabs.

use ratatui::layout::{Constraint, Flex, Layout, Rect};
use ratatui::style::Style;
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Block, Chart, Dataset, GraphType, LegendPosition, Paragraph};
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

/// Bounds over every finite point, padded when `pad`; `[0, 1]` when there
/// is none.
fn bounds(series: &[Series], pad: bool, pick: impl Fn(&(f64, f64)) -> f64) -> [f64; 2] {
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
    if !pad {
        return [lo, hi];
    }
    let pad = (hi - lo) * 0.05;
    [lo - pad, hi + pad]
}

/// Whether the legend box of `series` takes at most half the plot of a
/// chart in `area` each way, the plot laid out as ratatui lays it out
/// (inside the border, less the x labels and axis below and the y labels,
/// `label_width` wide, and axis to the left).
fn legend_fits(series: &[Series], area: Rect, label_width: u16) -> bool {
    let named: Vec<&Series> = series.iter().filter(|s| !s.name.is_empty()).collect();
    let Some(name_width) = named.iter().map(|s| s.name.chars().count()).max() else {
        return false;
    };
    let inner_w = area.width.saturating_sub(2);
    let inner_h = area.height.saturating_sub(2);
    let plot = Rect::new(
        0,
        0,
        inner_w.saturating_sub(label_width.min(inner_w / 3) + 1),
        inner_h.saturating_sub(2),
    );
    let [half_w] = Layout::horizontal([Constraint::Ratio(1, 2)])
        .flex(Flex::Start)
        .areas(plot);
    let [half_h] = Layout::vertical([Constraint::Ratio(1, 2)])
        .flex(Flex::Start)
        .areas(plot);
    name_width as u16 + 2 <= half_w.width && named.len() as u16 + 2 <= half_h.height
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
/// when there is nothing to draw yet. Every line is named: in the legend
/// box, or, where the chart is too small for one, in the title in its colour.
/// Lines span the x axis from their first point to their last; scatter
/// plots get a margin.
pub fn chart(frame: &mut Frame, area: Rect, title: &str, series: &[Series], empty: &str) {
    let nothing = series.iter().all(|s| s.points.is_empty()) || area.height < 4;
    let scatter = series.iter().any(|s| s.scatter);
    let x = bounds(series, scatter, |p| p.0);
    let mut y = bounds(series, true, |p| p.1);
    if scatter {
        // Room above the points for the legend, so it hides none of them.
        y[1] += (y[1] - y[0]) * 0.5;
    }
    let (x_labels, y_labels) = ([label(x[0]), label(x[1])], [label(y[0]), label(y[1])]);
    let label_width = y_labels
        .iter()
        .map(String::len)
        .chain([x_labels[0].len().saturating_sub(1)])
        .max()
        .unwrap_or(0) as u16;
    let boxed = legend_fits(series, area, label_width);
    let mut title_spans = vec![Span::raw(format!(" {title} "))];
    if !nothing && !boxed {
        for s in series.iter().filter(|s| !s.name.is_empty()) {
            title_spans.push(Span::styled(format!("- {} ", s.name), s.style));
        }
    }
    let block = Block::bordered().title(Line::from(title_spans));
    if nothing {
        frame.render_widget(Paragraph::new(empty).block(block), area);
        return;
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
        // Whether the legend shows is decided above, by `legend_fits`.
        .hidden_legend_constraints((Constraint::Ratio(1, 1), Constraint::Ratio(1, 1)))
        .legend_position(boxed.then_some(LegendPosition::TopRight))
        .x_axis(Axis::default().bounds(x).labels(x_labels))
        .y_axis(Axis::default().bounds(y).labels(y_labels));
    frame.render_widget(chart, area);
}
