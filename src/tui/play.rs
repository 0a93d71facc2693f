//! The Play tab: the policy on the robot with live alpha, the PB update's
//! loss and terms, the trail of `p` over the `p_k`, and the robot's signals
//! against the nearest demonstration.

use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Paragraph};
use ratatui::Frame;

use super::widgets::{chart, Series};
use super::Theme;
use crate::app::event::PStart;
use crate::app::state::App;

fn alpha_text(v: f64, what_plus: &str, what_minus: &str) -> String {
    if v > 0.0 {
        format!("{v:+.2} (minimise: {what_plus})")
    } else if v < 0.0 {
        format!("{v:+.2} (maximise: {what_minus})")
    } else {
        "0 (off)".to_string()
    }
}

pub(super) fn draw(frame: &mut Frame, app: &App, theme: &Theme, area: Rect) {
    let pl = &app.play;
    let [top, middle, bottom] = Layout::vertical([
        Constraint::Length(7),
        Constraint::Percentage(50),
        Constraint::Min(4),
    ])
    .areas(area);
    let key = |k: &str| {
        Span::styled(
            k.to_string(),
            theme.fg(Color::Yellow).add_modifier(Modifier::BOLD),
        )
    };
    let start = match app.start_p() {
        PStart::Origin => "origin".to_string(),
        PStart::Episode(id) => format!("p_k of {id}"),
        PStart::Values(v) => format!(
            "picked ({})",
            v.iter()
                .map(|x| format!("{x:.2}"))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let recent: Vec<f64> = pl.tension.iter().rev().take(10).copied().collect();
    let recent_mean =
        (!recent.is_empty()).then(|| recent.iter().sum::<f64>() / recent.len() as f64);
    let state = if pl.running {
        Span::styled(
            if app.paused { "PAUSED" } else { "PLAYING" },
            theme.fg(Color::Green).add_modifier(Modifier::BOLD),
        )
    } else {
        Span::raw("stopped")
    };
    let p_now = pl.trail.back().map_or("-".into(), |p| {
        format!(
            "({})",
            p.iter()
                .map(|v| format!("{v:.3}"))
                .collect::<Vec<_>>()
                .join(", ")
        )
    });
    let lines = vec![
        Line::from(vec![
            state,
            Span::raw(format!("   start p: {start}  ")),
            key("[ ]"),
            Span::raw(format!("   p now: {p_now}  ")),
            key("z"),
            Span::raw(" reset"),
        ]),
        Line::from(vec![
            Span::raw(format!(
                "force alpha ({}): {}  ",
                pl.force_cost.map_or("-", |c| c.name()),
                alpha_text(pl.alpha_force, "gentler", "stronger")
            )),
            key("F/f"),
        ]),
        Line::from(vec![
            Span::raw(format!(
                "speed alpha ({}): {}  ",
                pl.speed_cost.map_or("-", |c| c.name()),
                alpha_text(pl.alpha_speed, "slower", "faster")
            )),
            key("V/v"),
        ]),
        Line::from(vec![
            Span::raw(format!(
                "online PB update {}  ",
                if pl.online { "ON" } else { "off" }
            )),
            key("o"),
            Span::raw(format!(
                "   term A {}  ",
                if pl.term_a { "ON" } else { "off" }
            )),
            key("a"),
            Span::raw(format!(
                "   tension now {}   last run mean {}",
                recent_mean.map_or("-".into(), |t| format!("{t:.0} N")),
                pl.last_mean_tension_n
                    .map_or("-".into(), |t| format!("{t:.0} N (run {})", pl.runs_ended))
            )),
        ]),
        Line::from(format!(
            "safety: {} sent, {} range-clamped, {} rate-limited, {} refused{}",
            app.safety.passed,
            app.safety.clamped_range,
            app.safety.clamped_rate,
            app.safety.refused(),
            if app.policy.is_none() {
                "   (no policy yet: train on tab 3)"
            } else {
                ""
            }
        )),
    ];
    frame.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(" Play (p starts / stops) ")),
        top,
    );

    let [pb_area, terms_area] =
        Layout::horizontal([Constraint::Percentage(45), Constraint::Percentage(55)]).areas(middle);
    let pks = app.policy.as_ref().map_or(Vec::new(), |p| p.pks.clone());
    let mut pb = super::train::pb_series(theme, &pks, &app.settings.colour_label);
    let trail: Vec<(f64, f64)> = pl
        .trail
        .iter()
        .filter_map(|p| Some((*p.first()?, *p.get(1).unwrap_or(&0.0))))
        .collect();
    pb.push(Series {
        name: "p".into(),
        points: trail,
        scatter: false,
        style: theme.fg(Color::White).add_modifier(Modifier::BOLD),
    });
    if let PStart::Values(v) = app.start_p() {
        pb.push(Series {
            name: "start".into(),
            points: vec![(
                v.first().copied().unwrap_or(0.0),
                v.get(1).copied().unwrap_or(0.0),
            )],
            scatter: true,
            style: theme.fg(Color::Red).add_modifier(Modifier::BOLD),
        });
    }
    chart(
        frame,
        pb_area,
        "p over the p_k (arrows pick the start)",
        &pb,
        "no policy yet",
    );

    let mut terms = vec![Series::line(
        "loss",
        pl.terms
            .iter()
            .enumerate()
            .map(|(t, x)| (t as f64, x.total))
            .collect(),
        theme,
        0,
    )];
    terms.push(Series::line(
        "term A",
        pl.terms
            .iter()
            .enumerate()
            .filter_map(|(t, x)| x.match_a.map(|a| (t as f64, a)))
            .collect(),
        theme,
        1,
    ));
    for (k, cost) in [pl.force_cost, pl.speed_cost]
        .into_iter()
        .flatten()
        .enumerate()
    {
        // Style costs differ by orders of magnitude: shown relative to their first value.
        let raw: Vec<(f64, f64)> = pl
            .terms
            .iter()
            .enumerate()
            .filter_map(|(t, x)| {
                x.style
                    .iter()
                    .find(|(c, _)| *c == cost)
                    .map(|(_, v)| (t as f64, *v))
            })
            .collect();
        let first = raw.first().map_or(1.0, |p| p.1.abs().max(1e-12));
        terms.push(Series::line(
            format!("{} (rel.)", cost.name()),
            raw.into_iter().map(|(t, v)| (t, v / first)).collect(),
            theme,
            2 + k,
        ));
    }
    chart(
        frame,
        terms_area,
        "PB update: loss and terms",
        &terms,
        "online PB update: the loss and each term appear here while playing",
    );

    // The robot's tension (sum) against the nearest demonstration's.
    let sum = |s: &[f64]| app.profile.total_tension_n(s).unwrap_or(0.0);
    let mut series = vec![Series::line(
        "robot",
        pl.tension
            .iter()
            .enumerate()
            .map(|(t, v)| (t as f64, *v))
            .collect(),
        theme,
        0,
    )];
    if let Some(p) = &app.preview {
        series.push(Series::line(
            "demo",
            p.state
                .iter()
                .enumerate()
                .map(|(t, s)| (t as f64, sum(s)))
                .collect(),
            theme,
            1,
        ));
    }
    let title = match &app.preview {
        Some(p) => format!("total muscle tension [N], demo: the nearest, {}", p.id),
        None => "total muscle tension [N]".to_string(),
    };
    chart(frame, bottom, &title, &series, "");
}
