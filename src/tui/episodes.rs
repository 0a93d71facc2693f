//! The Episodes tab: the table of episodes and a preview of the selected one.

use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::Line;
use ratatui::widgets::{Block, Paragraph, Row, Table, TableState};
use ratatui::Frame;

use super::widgets::chart;
use super::Theme;
use crate::app::state::App;
use crate::episode::align::EXCLUDE_LABEL;
use crate::episode::meta::EpisodeKind;
use crate::link::zenoh::store::StoreEntryV1;

fn labels_text(l: &std::collections::BTreeMap<String, String>) -> String {
    l.iter()
        .filter(|(k, _)| k.as_str() != EXCLUDE_LABEL)
        .map(|(k, v)| format!("{k}={v}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The preview's camera frames side by side, each captioned with its tick.
fn draw_frames(
    frame: &mut Frame,
    theme: &Theme,
    area: Rect,
    frames: &[(usize, std::sync::Arc<crate::wire::image::Frame>)],
) {
    let block = Block::bordered().title(" Camera ");
    let inner = block.inner(area);
    frame.render_widget(block, area);
    let cells = Layout::horizontal(vec![
        Constraint::Ratio(1, frames.len() as u32);
        frames.len()
    ])
    .split(inner);
    for ((tick, image), cell) in frames.iter().zip(cells.iter()) {
        let mut lines = vec![Line::from(format!("tick {tick}"))];
        lines.extend(super::camera::frame_lines(
            image,
            cell.width.saturating_sub(1),
            cell.height.saturating_sub(1),
            theme,
        ));
        frame.render_widget(Paragraph::new(lines), *cell);
    }
}

/// An episode kind as the tables show it.
fn kind_text(kind: EpisodeKind) -> &'static str {
    match kind {
        EpisodeKind::Demonstration => "demo",
        EpisodeKind::PolicyRun => "policy",
    }
}

/// Width of the id column: the longest id, local or in the store (ids begin
/// with the station's name, `lab-pc-play-...`), within 25 to 44.
fn id_width(app: &App) -> usize {
    let local = app.episodes.iter().map(|e| e.id.len());
    let store = app.store.entries.iter().map(|e| e.entry.id.len());
    local.chain(store).max().unwrap_or(0).clamp(25, 44)
}

/// Rows of store episodes the store panel lists before it says how many more.
const STORE_ROWS: usize = 4;

/// The store panel: which of the store's episodes are not here, and the keys.
fn draw_store(
    frame: &mut Frame,
    app: &App,
    theme: &Theme,
    area: Rect,
    name: &str,
    missing: &[&StoreEntryV1],
) {
    let title = if app.store.busy {
        format!(" Store {name}: busy ")
    } else if app.store.listed {
        format!(
            " Store {name}: {} episodes, {} not here ",
            app.store.entries.len(),
            missing.len()
        )
    } else {
        format!(" Store {name}: not listed yet ")
    };
    let mut lines = Vec::new();
    if let Some(why) = &app.store.error {
        lines.push(Line::styled(
            format!("cannot list: {why}"),
            theme.fg(Color::Red),
        ));
    }
    let width = id_width(app);
    for e in missing.iter().take(STORE_ROWS) {
        let time = e
            .entry
            .start_time
            .get(11..19)
            .unwrap_or(&e.entry.start_time);
        let kind: &str = match e.entry.kind.parse::<EpisodeKind>() {
            Ok(k) => kind_text(k),
            Err(_) => &e.entry.kind,
        };
        lines.push(Line::from(format!(
            "{:<width$} {time} {:<7} {kind:<6} {:<9} {}",
            e.entry.id,
            e.entry
                .duration_s
                .map_or("-".into(), |d| format!("{d:.1} s")),
            e.entry.status,
            labels_text(&e.entry.labels)
        )));
    }
    if missing.len() > STORE_ROWS {
        lines.push(Line::from(format!(
            "... and {} more",
            missing.len() - STORE_ROWS
        )));
    }
    if app.store.listed && missing.is_empty() && app.store.error.is_none() {
        lines.push(Line::from("Every episode of the store is here."));
    }
    let keys = if missing.is_empty() {
        "s list the store".to_string()
    } else {
        format!("s list again   P pull the {} not here", missing.len())
    };
    lines.push(Line::styled(keys, theme.fg(Color::Cyan)));
    frame.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(title)),
        area,
    );
}

pub(super) fn draw(frame: &mut Frame, app: &App, theme: &Theme, area: Rect) {
    let [table_area, preview] =
        Layout::vertical([Constraint::Percentage(55), Constraint::Percentage(45)]).areas(area);
    let table_area = match &app.store.name {
        Some(name) => {
            let missing = app.store_only();
            let rows = missing.len().min(STORE_ROWS + 1);
            let errors = usize::from(app.store.error.is_some());
            let empty = usize::from(app.store.listed && rows == 0);
            let height = (rows + errors + empty + 3) as u16;
            let [table_area, store_area] =
                Layout::vertical([Constraint::Min(4), Constraint::Length(height)])
                    .areas(table_area);
            draw_store(frame, app, theme, store_area, name, &missing);
            table_area
        }
        None => table_area,
    };
    if app.episodes.is_empty() {
        frame.render_widget(
            Paragraph::new(vec![
                Line::from("No episodes yet."),
                Line::from("Record demonstrations on the Capture tab (1, then r)."),
            ])
            .block(Block::bordered().title(" Episodes ")),
            table_area,
        );
    } else {
        let rows: Vec<Row> = app
            .episodes
            .iter()
            .map(|e| {
                let excluded = e.meta.labels.get(EXCLUDE_LABEL).map(String::as_str) == Some("true");
                let time = crate::episode::meta::format_time(e.start_time);
                let style = if excluded {
                    Style::default().add_modifier(Modifier::DIM)
                } else {
                    Style::default()
                };
                Row::new(vec![
                    e.id.clone(),
                    time.get(11..19).unwrap_or(&time).to_string(),
                    e.duration_s.map_or("-".into(), |d| format!("{d:.1} s")),
                    kind_text(e.meta.kind).into(),
                    e.status.to_string(),
                    if excluded {
                        "excl".into()
                    } else {
                        String::new()
                    },
                    labels_text(&e.meta.labels),
                ])
                .style(style)
            })
            .collect();
        let table = Table::new(
            rows,
            [
                // Ids begin with the station's name (`lab-pc-play-...`).
                Constraint::Length(id_width(app) as u16),
                Constraint::Length(8),
                Constraint::Length(7),
                Constraint::Length(6),
                Constraint::Length(9),
                Constraint::Length(4),
                Constraint::Min(10),
            ],
        )
        .header(
            Row::new(vec!["id", "time", "length", "kind", "status", "", "labels"])
                .style(theme.fg(Color::Cyan).add_modifier(Modifier::BOLD)),
        )
        .row_highlight_style(Style::default().add_modifier(Modifier::REVERSED))
        .block(Block::bordered().title(format!(
            " Episodes: {} ({} for training) ",
            app.episodes.len(),
            app.training_episodes()
        )));
        let mut state = TableState::default().with_selected(Some(app.selected));
        frame.render_stateful_widget(table, table_area, &mut state);
    }
    let selected = app.selected_episode();
    let shown = app
        .preview
        .as_ref()
        .filter(|p| selected.is_some_and(|e| e.id == p.id));
    match shown {
        Some(p) => {
            let charts = if p.frames.is_empty() {
                preview
            } else {
                let [charts, frames] =
                    Layout::horizontal([Constraint::Percentage(55), Constraint::Percentage(45)])
                        .areas(preview);
                draw_frames(frame, theme, frames, &p.frames);
                charts
            };
            let [left, right] =
                Layout::horizontal([Constraint::Percentage(50), Constraint::Percentage(50)])
                    .areas(charts);
            let groups = super::capture::signal_groups(app);
            for (area, group) in [left, right].into_iter().zip(groups.iter()) {
                let (title, idx, scale, unit) = group;
                let ticks = p
                    .state
                    .iter()
                    .zip(&p.command)
                    .map(|(s, u)| (s.as_slice(), Some(u.as_slice())));
                let series = super::capture::signal_series(app, theme, idx, *scale, ticks);
                chart(
                    frame,
                    area,
                    &format!("{} {title} [{unit}]", p.id),
                    &series,
                    "",
                );
            }
        }
        None => {
            let text = match selected {
                Some(e) => format!(
                    "{}: {} messages, device {}, outcome {}, notes {:?}",
                    e.id, e.message_count, e.meta.device, e.outcome, e.notes
                ),
                None => String::new(),
            };
            frame.render_widget(
                Paragraph::new(text).block(Block::bordered().title(" Preview ")),
                preview,
            );
        }
    }
}
