//! The Capture tab: live signals, the teleoperation source, recording.

use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Paragraph, Wrap};
use ratatui::Frame;

use super::widgets::{chart, Series};
use super::{log_lines, Theme};
use crate::app::state::App;
use crate::profile::{SignalKind, SignalRole};

/// Chart groups of a profile: (title, signal indices into `x = (s, u)`, scale, unit).
pub(crate) fn signal_groups(app: &App) -> Vec<(String, Vec<usize>, f64, String)> {
    let p = &app.profile;
    let mut groups: Vec<(String, Vec<usize>, f64, String)> = Vec::new();
    let kinds = [
        (SignalKind::JointAngle, "joint angles", "deg"),
        (SignalKind::JointVelocity, "joint velocities", "rad/s"),
        (SignalKind::MuscleTension, "muscle tensions", "N"),
        (SignalKind::MuscleLength, "muscle lengths", "m"),
    ];
    for (kind, title, unit) in kinds {
        let idx: Vec<usize> = p
            .signals
            .iter()
            .enumerate()
            .filter(|(_, s)| s.kind == kind && s.role == SignalRole::State)
            .map(|(i, _)| i)
            .collect();
        if !idx.is_empty() {
            let scale = if kind == SignalKind::JointAngle {
                180.0 / std::f64::consts::PI
            } else {
                1.0
            };
            groups.push((title.to_string(), idx, scale, unit.to_string()));
        }
    }
    let n_state = p.n_state();
    let cmd: Vec<usize> = (n_state..n_state + p.n_command()).collect();
    if !cmd.is_empty() {
        let unit = p
            .signals
            .get(n_state)
            .map_or(String::new(), |s| s.unit.clone());
        groups.push(("commands".to_string(), cmd, 1.0, unit));
    }
    groups
}

/// One series per signal of `indices` (into `x = (s, u)`, scaled by
/// `scale`) over `rows` of (state, command), one row per tick.
pub(crate) fn signal_series<'a>(
    app: &App,
    theme: &Theme,
    indices: &[usize],
    scale: f64,
    rows: impl Iterator<Item = (&'a [f64], Option<&'a [f64]>)> + Clone,
) -> Vec<Series> {
    let n_state = app.profile.n_state();
    indices
        .iter()
        .enumerate()
        .map(|(k, &i)| {
            let points = rows
                .clone()
                .enumerate()
                .filter_map(|(t, (s, u))| {
                    let v = if i < n_state {
                        s.get(i).copied()
                    } else {
                        u.and_then(|c| c.get(i - n_state).copied())
                    };
                    v.map(|v| (t as f64, v * scale))
                })
                .collect();
            let name = app
                .profile
                .signals
                .get(i)
                .map_or("?".into(), |s| s.name.clone());
            Series::line(name, points, theme, k)
        })
        .collect()
}

pub(super) fn draw(frame: &mut Frame, app: &App, theme: &Theme, area: Rect) {
    let [charts, side] =
        Layout::horizontal([Constraint::Percentage(64), Constraint::Percentage(36)]).areas(area);
    let groups = signal_groups(app);
    // A robot with a camera shows it (and what the network sees) on top,
    // a mirrored one its leader beside the follower.
    let mut charts = charts;
    if app.profile.camera.is_some() {
        let [camera, rest] =
            Layout::vertical([Constraint::Percentage(55), Constraint::Min(4)]).areas(charts);
        super::camera::draw_camera(frame, app, theme, camera);
        charts = rest;
    }
    if !app.profile.mirror.is_empty() {
        let height =
            (app.profile.mirror.len() as u16 + 3).min(charts.height.saturating_sub(6).max(3));
        let [table, rest] =
            Layout::vertical([Constraint::Length(height), Constraint::Min(3)]).areas(charts);
        super::camera::draw_mirror(frame, app, table);
        charts = rest;
    }
    let rows = Layout::vertical(vec![
        Constraint::Ratio(1, groups.len().max(1) as u32);
        groups.len().max(1)
    ])
    .split(charts);
    for ((title, idx, scale, unit), row) in groups.iter().zip(rows.iter()) {
        let ticks = app
            .history
            .iter()
            .map(|t| (t.state.as_slice(), t.command.as_deref()));
        let series = signal_series(app, theme, idx, *scale, ticks);
        chart(
            frame,
            *row,
            &format!("{title} [{unit}]"),
            &series,
            "waiting for the robot's state...",
        );
    }
    let key = |k: &str| {
        Span::styled(
            k.to_string(),
            theme.fg(Color::Yellow).add_modifier(Modifier::BOLD),
        )
    };
    let source_lines = source_lines(app, &key);
    let hand = hand_panel(app, theme);
    let inner_width = side.width.saturating_sub(2) as usize;
    let warning_rows = hand
        .as_ref()
        .and_then(|(_, w)| w.as_ref())
        .map_or(0, |w| super::wrapped_rows(w, inner_width));
    let status_height = hand
        .as_ref()
        .map_or(0, |(lines, _)| (lines.len() + warning_rows) as u16 + 2);
    let [source, status, rec, log] = Layout::vertical([
        Constraint::Length((source_lines.len() as u16 + 2).max(7)),
        Constraint::Length(status_height),
        Constraint::Length(7),
        Constraint::Min(3),
    ])
    .areas(side);
    frame.render_widget(
        Paragraph::new(source_lines).block(Block::bordered().title(" Source ")),
        source,
    );
    if let Some((lines, warning)) = hand {
        let block = Block::bordered().title(" Hand ");
        let [values, warned] =
            Layout::vertical([Constraint::Length(lines.len() as u16), Constraint::Min(0)])
                .areas(block.inner(status));
        frame.render_widget(block, status);
        frame.render_widget(Paragraph::new(lines), values);
        if let Some(w) = warning {
            frame.render_widget(Paragraph::new(w).wrap(Wrap { trim: true }), warned);
        }
    }
    let mut rec_lines = match (&app.recording, &app.pending) {
        (Some(r), _) => vec![
            Line::from(Span::styled(
                format!("REC {}", r.id.as_deref().unwrap_or("starting")),
                theme.fg(Color::Red).add_modifier(Modifier::BOLD),
            )),
            Line::from(format!(
                "{:.1} s  {} ticks  {} msgs synced",
                app.now_s - r.started_s,
                app.history.back().map_or(0, |t| t.ticks_in_mode),
                r.synced_messages
            )),
            Line::from(vec![
                key("Enter"),
                Span::raw(" keep  "),
                key("d"),
                Span::raw(" discard"),
            ]),
        ],
        (None, Some(_)) => vec![Line::from("homing the robot (not recorded)...")],
        (None, None) => vec![
            Line::from(vec![key("r"), Span::raw(" record an episode")]),
            Line::from(match &app.last_kept {
                Some(id) => format!("last: {id}  (R records it again)"),
                None => "no episode yet".into(),
            }),
        ],
    };
    let s = &app.safety;
    rec_lines.push(Line::from(format!(
        "safety {} ok {} clamp {} refused",
        s.passed,
        s.clamped_range + s.clamped_rate,
        s.refused()
    )));
    let jitter_ms = app.jitter_s.iter().copied().fold(0.0, f64::max) * 1e3;
    rec_lines.push(Line::from(format!(
        "{} eps ({} train), jitter {jitter_ms:.1} ms",
        app.episodes.len(),
        app.training_episodes()
    )));
    frame.render_widget(
        Paragraph::new(rec_lines).block(Block::bordered().title(" Recording ")),
        rec,
    );
    let n = log.height.saturating_sub(2) as usize;
    frame.render_widget(
        Paragraph::new(log_lines(app, theme, n)).block(Block::bordered().title(" Log ")),
        log,
    );
}

/// What the source showed of itself in the last teleoperation tick (its
/// hand target, IK, tracker): its values, a line each, and its warning in
/// red (wrapped to the panel); none outside teleoperation.
fn hand_panel<'a>(app: &App, theme: &Theme) -> Option<(Vec<Line<'a>>, Option<Line<'a>>)> {
    let status = app
        .history
        .back()
        .filter(|t| t.mode == crate::app::event::ModeKind::Teleop)
        .and_then(|t| t.source_status.as_ref())?;
    let name_width = status.lines.iter().map(|(k, _)| k.len()).max().unwrap_or(0);
    let lines = status
        .lines
        .iter()
        .map(|(k, v)| Line::from(format!("{k:<name_width$} {v}")))
        .collect();
    let warning = status.warning.as_ref().map(|w| {
        Line::from(Span::styled(
            w.clone(),
            theme.fg(Color::Red).add_modifier(Modifier::BOLD),
        ))
    });
    Some((lines, warning))
}

/// The source panel: the active source, its parameters and jog axes with
/// their keys, the episode length, and the key to the next source.
fn source_lines<'a>(app: &App, key: &dyn Fn(&str) -> Span<'a>) -> Vec<Line<'a>> {
    let Some(info) = app.active_source() else {
        return vec![
            Line::from("no teleoperation source"),
            Line::from(format!("for robot `{}`", app.robot)),
        ];
    };
    let mut lines = vec![Line::from(info.title)];
    let width = info.params.iter().map(|p| p.name.len()).max().unwrap_or(0);
    for (p, v) in info.params.iter().zip(app.source_values()) {
        lines.push(Line::from(vec![
            Span::raw(format!(
                "{:<width$} {:>6} {:<3} ",
                p.name,
                format!("{}", p.snap(*v)),
                p.unit
            )),
            key(&format!("{}/{}", p.keys.0, p.keys.1)),
        ]));
    }
    for a in &info.axes {
        lines.push(Line::from(vec![
            key(&format!("{}/{}", a.keys.0, a.keys.1)),
            Span::raw(format!(" {} -/+ {} {}", a.name, a.step, a.unit)),
        ]));
    }
    if info.scripted {
        lines.push(Line::from(format!(
            "episode     {}",
            if app.settings.episode_ticks > 0 {
                format!("{} ticks", app.settings.episode_ticks)
            } else {
                "until stopped".into()
            }
        )));
    }
    if info.name == crate::teleop::tracker::TRACKER_SOURCE {
        lines.push(Line::from(vec![
            key("C"),
            Span::raw(" calibrate: controller at the hand"),
        ]));
    }
    if app.sources.len() > 1 {
        let next = &app.sources[(app.source.active + 1) % app.sources.len()];
        lines.push(Line::from(vec![
            key("s"),
            Span::raw(format!(" {} instead", next.title)),
        ]));
    }
    lines
}
