//! The terminal front end: drawing the station ([`draw`], a pure function
//! of the [`App`]) and the event loop that feeds keys, ticks and the
//! session's events through it ([`run`]).

use std::io::Stdout;
use std::time::{Duration, Instant};

use ratatui::backend::CrosstermBackend;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Clear, Paragraph, Tabs, Wrap};
use ratatui::{Frame, Terminal};

use crate::app::event::{Level, ModeKind, Tab};
use crate::app::session::Session;
use crate::app::state::{App, Binding, Popup, Scope, FORM_FIELDS};
use crate::app::Event;

mod camera;
mod capture;
mod episodes;
mod play;
mod train;
mod widgets;

/// Colours, or none (`NO_COLOR`, monochrome terminals).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Theme {
    /// Use colour.
    pub colour: bool,
}

impl Theme {
    /// From the environment: no colour when `NO_COLOR` is set (to anything).
    pub fn from_env() -> Self {
        Self {
            colour: std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty()),
        }
    }

    /// A foreground colour, or plain when colour is off.
    pub fn fg(&self, c: Color) -> Style {
        if self.colour {
            Style::default().fg(c)
        } else {
            Style::default()
        }
    }

    /// Something that must stand out (e-stop, errors): colour and bold, or
    /// reversed without colour.
    pub fn alarm(&self) -> Style {
        if self.colour {
            Style::default()
                .fg(Color::White)
                .bg(Color::Red)
                .add_modifier(Modifier::BOLD)
        } else {
            Style::default().add_modifier(Modifier::REVERSED | Modifier::BOLD)
        }
    }

    /// The n-th series colour (16-colour palette).
    pub fn series(&self, n: usize) -> Style {
        const C: [Color; 6] = [
            Color::Cyan,
            Color::Yellow,
            Color::Magenta,
            Color::Green,
            Color::Blue,
            Color::Red,
        ];
        self.fg(C[n % C.len()])
    }
}

/// Draw the whole station for `app`.
pub fn draw(frame: &mut Frame, app: &App, theme: &Theme) {
    let area = frame.area();
    if area.width < 20 || area.height < 6 {
        frame.render_widget(Paragraph::new("kata: window too small"), area);
        return;
    }
    let hints = key_hints(app, theme);
    // The hints take up to four lines when one is too narrow for them, so that every key of the tab, and help, quit and e-stop, stay
    // on screen.
    let hint_rows = wrapped_rows(&hints, area.width as usize).clamp(1, 4) as u16;
    let [tabs, body, status, keys] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Min(3),
        Constraint::Length(1),
        Constraint::Length(hint_rows),
    ])
    .areas(area);
    draw_tabs(frame, app, theme, tabs);
    match app.tab {
        Tab::Capture => capture::draw(frame, app, theme, body),
        Tab::Episodes => episodes::draw(frame, app, theme, body),
        Tab::Train => train::draw(frame, app, theme, body),
        Tab::Play => play::draw(frame, app, theme, body),
    }
    draw_status(frame, app, theme, status);
    frame.render_widget(Paragraph::new(hints).wrap(Wrap { trim: true }), keys);
    match &app.popup {
        Some(Popup::Help) => draw_help(frame, app, theme, area),
        Some(Popup::ConfirmQuit) => draw_confirm(
            frame,
            theme,
            area,
            "Quit?",
            &if app.recording.is_some() {
                "Recording: the episode is kept as aborted. Quit? (y/n)".to_string()
            } else {
                "Training: the run is cancelled, the current policy stays. Quit? (y/n)".to_string()
            },
        ),
        Some(Popup::ConfirmDelete(id)) => draw_confirm(
            frame,
            theme,
            area,
            "Delete episode",
            &format!("Delete {id} for good? (y/n)"),
        ),
        Some(Popup::Form(f)) => draw_form(frame, theme, area, f),
        None => {}
    }
}

fn draw_tabs(frame: &mut Frame, app: &App, theme: &Theme, area: Rect) {
    let titles: Vec<Line> = Tab::ALL
        .iter()
        .enumerate()
        .map(|(i, t)| Line::from(format!("{} {}", i + 1, t.title())))
        .collect();
    let tabs = Tabs::new(titles)
        .select(app.tab.index())
        .highlight_style(
            theme
                .fg(Color::Yellow)
                .add_modifier(Modifier::BOLD | Modifier::REVERSED),
        )
        .divider("|");
    let [left, right] =
        Layout::horizontal([Constraint::Min(10), Constraint::Length(18)]).areas(area);
    frame.render_widget(tabs, left);
    frame.render_widget(
        Paragraph::new(Line::from(vec![
            Span::styled("kata", theme.fg(Color::Cyan).add_modifier(Modifier::BOLD)),
            Span::raw("  ? help"),
        ]))
        .right_aligned(),
        right,
    );
}

/// The status bar: robot, link, recording, trainer, mode, e-stop.
fn draw_status(frame: &mut Frame, app: &App, theme: &Theme, area: Rect) {
    let mut spans = vec![Span::styled(
        format!(" {} ", app.robot),
        theme.fg(Color::Cyan).add_modifier(Modifier::BOLD),
    )];
    let link = match (app.link_ok(), app.state_age_s()) {
        (true, Some(age)) => Span::styled(
            format!("link ok {:>4.0} ms", age * 1e3),
            theme.fg(Color::Green),
        ),
        (false, Some(age)) => Span::styled(format!("link DOWN {age:.1} s"), theme.alarm()),
        (_, None) => Span::styled("link waiting", theme.fg(Color::Yellow)),
    };
    spans.push(link);
    // The control loop's scheduling, once it has said (the log says why
    // when it is not real-time).
    match app.link.realtime {
        Some(true) => spans.push(Span::styled(" rt", theme.fg(Color::Green))),
        Some(false) => spans.push(Span::styled(" no-rt", theme.fg(Color::Yellow))),
        None => {}
    }
    spans.push(Span::raw(" | "));
    spans.push(match (&app.recording, &app.pending) {
        (Some(r), _) => Span::styled(
            format!(
                "REC {} {:.0} s",
                r.id.as_deref().unwrap_or("..."),
                app.now_s - r.started_s
            ),
            theme.fg(Color::Red).add_modifier(Modifier::BOLD),
        ),
        (None, Some(_)) => Span::styled("REC homing", theme.fg(Color::Yellow)),
        (None, None) => Span::raw("not recording"),
    });
    spans.push(Span::raw(" | "));
    spans.push(if app.trainer.running {
        Span::styled(
            format!("training {}/{}", app.trainer.epoch, app.trainer.epochs),
            theme.fg(Color::Magenta),
        )
    } else {
        Span::raw("trainer idle")
    });
    spans.push(Span::raw(" | "));
    spans.push(Span::raw(match (app.mode, app.paused) {
        (_, true) => "PAUSED",
        (ModeKind::Idle, _) => "idle",
        (ModeKind::Homing, _) => "homing",
        (ModeKind::Teleop, _) => "teleop",
        (ModeKind::Play, _) => "playing",
    }));
    if app.estopped {
        spans.push(Span::raw(" "));
        spans.push(Span::styled(" E-STOP (X resets) ", theme.alarm()));
    }
    frame.render_widget(Paragraph::new(Line::from(spans)), area);
}

/// The current tab's keys, then help, quit and e-stop, as one line of text.
fn key_hints(app: &App, theme: &Theme) -> Line<'static> {
    let mut spans = Vec::new();
    let bindings = app.bindings();
    let tab_keys = bindings
        .iter()
        .filter(|b| b.shown() && matches!(b.scope, Scope::Tab(t) if t == app.tab));
    let global = ["?", "q", "x"].into_iter().filter_map(|k| {
        bindings
            .iter()
            .find(|b| b.scope == Scope::Global && b.label == k)
    });
    for b in tab_keys.chain(global) {
        spans.push(Span::styled(
            b.label.to_string(),
            theme.fg(Color::Yellow).add_modifier(Modifier::BOLD),
        ));
        spans.push(Span::raw(format!(" {}  ", short(&b.what))));
    }
    Line::from(spans)
}

/// How many rows `line` takes when wrapped at word boundaries to `width`,
/// the spaces between words counted as they are (a wrapped row drops the
/// spaces it starts with).
fn wrapped_rows(line: &Line<'_>, width: usize) -> usize {
    let text: String = line.spans.iter().map(|s| s.content.as_ref()).collect();
    let (mut rows, mut used, mut gap) = (1, 0, 0);
    for word in text.split(' ') {
        if word.is_empty() {
            gap += 1;
            continue;
        }
        let w = word.chars().count();
        let need = if used == 0 { w } else { used + gap + 1 + w };
        if need <= width || used == 0 {
            used = need;
        } else {
            rows += 1;
            used = w;
        }
        gap = 0;
    }
    rows
}

/// The first few words of a key's description, for the hint line.
fn short(what: &str) -> &str {
    what.split(" (").next().unwrap_or(what)
}

fn centered(area: Rect, width: u16, height: u16) -> Rect {
    let w = width.min(area.width);
    let h = height.min(area.height);
    Rect {
        x: area.x + (area.width - w) / 2,
        y: area.y + (area.height - h) / 2,
        width: w,
        height: h,
    }
}

fn draw_help(frame: &mut Frame, app: &App, theme: &Theme, area: Rect) {
    let mut lines = Vec::new();
    let mut last_scope = None;
    let mut bindings: Vec<Binding> = app
        .bindings()
        .into_iter()
        .filter(|b| b.shown() && b.scope != Scope::Confirm)
        .collect();
    // The source's keys join the rest of the Capture tab's.
    bindings.sort_by_key(|b| match b.scope {
        Scope::Global => 0,
        Scope::Tab(t) => 1 + t.index(),
        Scope::Form => 10,
        Scope::Help => 11,
        Scope::Confirm => 12,
    });
    for b in &bindings {
        if last_scope != Some(b.scope) {
            let title = match b.scope {
                Scope::Global => "Everywhere".to_string(),
                Scope::Tab(t) => format!("{} tab", t.title()),
                Scope::Form => "Label form".to_string(),
                Scope::Help => "This help".to_string(),
                Scope::Confirm => "Questions".to_string(),
            };
            lines.push(Line::from(Span::styled(
                title,
                theme.fg(Color::Cyan).add_modifier(Modifier::BOLD),
            )));
            last_scope = Some(b.scope);
        }
        lines.push(Line::from(vec![
            Span::styled(format!("  {:<8}", b.label), theme.fg(Color::Yellow)),
            Span::raw(b.what.to_string()),
        ]));
    }
    let popup = centered(area, 64, area.height.saturating_sub(2));
    frame.render_widget(Clear, popup);
    frame.render_widget(
        Paragraph::new(lines)
            .block(Block::bordered().title(" Keys (Esc closes) "))
            .wrap(Wrap { trim: false }),
        popup,
    );
}

fn draw_confirm(frame: &mut Frame, theme: &Theme, area: Rect, title: &str, text: &str) {
    let popup = centered(area, 60, 5);
    frame.render_widget(Clear, popup);
    frame.render_widget(
        Paragraph::new(text)
            .style(theme.fg(Color::Yellow))
            .wrap(Wrap { trim: true })
            .block(Block::bordered().title(format!(" {title} "))),
        popup,
    );
}

fn draw_form(frame: &mut Frame, theme: &Theme, area: Rect, f: &crate::app::state::FormState) {
    let popup = centered(area, 70, 10);
    frame.render_widget(Clear, popup);
    let values = [
        f.form.task.clone(),
        f.form.labels.clone(),
        f.form
            .outcome
            .map_or("unknown (type any key to change)".to_string(), |o| {
                o.to_string()
            }),
        f.form.notes.clone(),
    ];
    let mut lines: Vec<Line> = FORM_FIELDS
        .iter()
        .zip(&values)
        .enumerate()
        .map(|(i, (name, value))| {
            let cursor = if i == f.field { "_" } else { "" };
            let style = if i == f.field {
                theme.fg(Color::Yellow).add_modifier(Modifier::BOLD)
            } else {
                Style::default()
            };
            Line::from(vec![
                Span::styled(format!("{name:>18}: "), style),
                Span::raw(format!("{value}{cursor}")),
            ])
        })
        .collect();
    lines.push(Line::from(""));
    lines.push(Line::from(
        "Tab next field, Enter save, Esc skip (episode kept as is)",
    ));
    if let Some(e) = &f.error {
        lines.push(Line::from(Span::styled(e.clone(), theme.alarm())));
    }
    frame.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(format!(" Label {} ", f.episode))),
        popup,
    );
}

/// The last `n` log lines, newest last.
pub(crate) fn log_lines(app: &App, theme: &Theme, n: usize) -> Vec<Line<'static>> {
    let skip = app.log.len().saturating_sub(n);
    app.log
        .iter()
        .skip(skip)
        .map(|l| {
            let style = match l.level {
                Level::Error => theme.fg(Color::Red),
                Level::Warn => theme.fg(Color::Yellow),
                Level::Info => Style::default(),
            };
            Line::from(Span::styled(l.text.clone(), style))
        })
        .collect()
}

type Term = Terminal<CrosstermBackend<Stdout>>;

fn restore_terminal() {
    let _ = crossterm::terminal::disable_raw_mode();
    let _ = crossterm::execute!(
        std::io::stdout(),
        crossterm::terminal::LeaveAlternateScreen,
        crossterm::cursor::Show
    );
}

fn setup_terminal() -> std::io::Result<Term> {
    crossterm::terminal::enable_raw_mode()?;
    crossterm::execute!(std::io::stdout(), crossterm::terminal::EnterAlternateScreen)?;
    Terminal::new(CrosstermBackend::new(std::io::stdout()))
}

/// Run the station in the terminal until the user quits. A panic restores
/// the terminal first and is reported in the log file.
pub fn run(mut session: Session) -> std::io::Result<()> {
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        restore_terminal();
        tracing::error!("panic: {info}");
        previous(info);
    }));
    let mut terminal = setup_terminal()?;
    let theme = Theme::from_env();
    let tx = session.sender();
    std::thread::Builder::new()
        .name("kata-keys".into())
        .spawn(move || loop {
            match crossterm::event::read() {
                Ok(crossterm::event::Event::Key(k)) => {
                    if tx.send(Event::Key(k)).is_err() {
                        return;
                    }
                }
                Ok(crossterm::event::Event::Resize(_, _)) => {
                    if tx.send(Event::Tick).is_err() {
                        return;
                    }
                }
                Ok(_) => {}
                Err(_) => return,
            }
        })?;
    let frame_every = Duration::from_millis(50);
    let mut last_draw = Instant::now() - frame_every;
    let result = (|| -> std::io::Result<()> {
        loop {
            let event = session
                .next_event(Duration::from_millis(100))
                .unwrap_or(Event::Tick);
            session.handle(event);
            // Drain what is queued before drawing, so a burst never lags.
            while let Some(e) = session.next_event(Duration::ZERO) {
                session.handle(e);
                if session.app.should_quit {
                    break;
                }
            }
            if session.app.should_quit {
                return Ok(());
            }
            if last_draw.elapsed() >= frame_every {
                terminal.draw(|f| draw(f, &session.app, &theme))?;
                last_draw = Instant::now();
            }
        }
    })();
    session.shutdown();
    restore_terminal();
    result
}

#[cfg(test)]
mod tests;
