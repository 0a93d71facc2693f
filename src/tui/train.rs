//! The Train tab: progress, the loss (log scale) and the PB space.

use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::Color;
use ratatui::text::Line;
use ratatui::widgets::{Block, Gauge, Paragraph};
use ratatui::Frame;

use super::widgets::{chart, Series};
use super::Theme;
use crate::app::state::App;

/// Points of the PB plot grouped by the value of label `key`: one series per value.
pub(crate) fn pb_series(
    theme: &Theme,
    pks: &[(String, std::collections::BTreeMap<String, String>, Vec<f64>)],
    key: &str,
) -> Vec<Series> {
    let mut values: Vec<String> = pks
        .iter()
        .map(|(_, l, _)| l.get(key).cloned().unwrap_or_else(|| "-".into()))
        .collect();
    values.sort_by(|a, b| match (a.parse::<f64>(), b.parse::<f64>()) {
        (Ok(x), Ok(y)) => x.total_cmp(&y),
        _ => a.cmp(b),
    });
    values.dedup();
    values
        .iter()
        .enumerate()
        .map(|(n, v)| {
            let pts = pks
                .iter()
                .filter(|(_, l, _)| l.get(key).map_or("-", String::as_str) == v)
                .filter_map(|(_, _, p)| Some((*p.first()?, *p.get(1).unwrap_or(&0.0))))
                .collect();
            Series::dots(format!("{key}={v}"), pts, theme, n)
        })
        .collect()
}

pub(super) fn draw(frame: &mut Frame, app: &App, theme: &Theme, area: Rect) {
    let t = &app.trainer;
    let [top, charts] = Layout::vertical([Constraint::Length(5), Constraint::Min(5)]).areas(area);
    let [gauge_area, info] =
        Layout::horizontal([Constraint::Percentage(50), Constraint::Percentage(50)]).areas(top);
    let ratio = if t.epochs > 0 {
        (t.epoch as f64 / t.epochs as f64).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let eta = t.eta_s.max(0.0).round() as u64;
    let label = if t.running {
        format!(
            "{}epoch {}/{}  ETA {}:{:02}",
            t.phase.map_or(String::new(), |p| format!("{}: ", p.name())),
            t.epoch,
            t.epochs,
            eta / 60,
            eta % 60
        )
    } else {
        t.last_result
            .clone()
            .unwrap_or_else(|| "not training".into())
    };
    let title = match &app.trains_on {
        Some(server) => format!(" Training on `{server}` "),
        None => " Training ".to_string(),
    };
    frame.render_widget(
        Gauge::default()
            .block(Block::bordered().title(title))
            .gauge_style(theme.fg(Color::Magenta))
            .ratio(ratio)
            .label(label),
        gauge_area,
    );
    let last_loss = t
        .loss
        .last()
        .map_or("-".into(), |(_, l)| format!("{l:.3e}"));
    let lines = vec![
        Line::from(format!(
            "episodes: {} for training of {} (e on the Episodes tab excludes)",
            app.training_episodes(),
            app.episodes.len()
        )),
        Line::from(format!(
            "loss {last_loss}   epochs per run {}",
            app.settings.epochs
        )),
        Line::from(match &app.policy {
            Some(p) => format!(
                "policy: {} ({} p_k)",
                p.path
                    .file_name()
                    .map_or("?".into(), |f| f.to_string_lossy().into_owned()),
                p.pks.len()
            ),
            None => "policy: none yet (t trains one)".into(),
        }),
    ];
    frame.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(" Run ")),
        info,
    );
    let [loss_area, pb_area] =
        Layout::horizontal([Constraint::Percentage(55), Constraint::Percentage(45)]).areas(charts);
    let loss: Vec<(f64, f64)> = t
        .loss
        .iter()
        .filter(|(_, l)| *l > 0.0 && l.is_finite())
        .map(|(e, l)| (*e as f64, l.log10()))
        .collect();
    chart(
        frame,
        loss_area,
        "loss (log10)",
        &[Series::line("loss", loss, theme, 0)],
        "t starts training; the loss appears here",
    );
    // Live p_k while training, else the current policy's.
    let pks: Vec<_> = if !t.pks.is_empty() {
        t.episodes
            .iter()
            .zip(&t.labels)
            .zip(&t.pks)
            .map(|((id, l), p)| (id.clone(), l.clone(), p.clone()))
            .collect()
    } else {
        app.policy.as_ref().map_or(Vec::new(), |p| p.pks.clone())
    };
    chart(
        frame,
        pb_area,
        &format!("PB space by {} (g)", app.settings.colour_label),
        &pb_series(theme, &pks, &app.settings.colour_label),
        "no p_k yet",
    );
}
