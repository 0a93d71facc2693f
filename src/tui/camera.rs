//! Camera frames in the terminal, and the leader-follower table of a
//! mirrored robot. Frames are drawn with half blocks (`▀`: the top pixel
//! in the foreground colour, the bottom one in the background), which every
//! terminal and tmux shows, over SSH too; without colour (`NO_COLOR`) a
//! grey ramp of characters stands in.

use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Paragraph};
use ratatui::Frame as TermFrame;

use super::Theme;
use crate::app::state::App;
use crate::wire::image::Frame;

/// Characters from dark to light for frames without colour.
const RAMP: &[u8] = b" .:-=+*#%@";

/// Pixel `(x, y)` of `frame` sampled for a `w` x `h` grid (box average of
/// the pixels that fall in the cell).
fn sample(frame: &Frame, x: u32, y: u32, w: u32, h: u32) -> [u8; 3] {
    let (fw, fh) = (frame.width.max(1), frame.height.max(1));
    let (x0, x1) = (x * fw / w, ((x + 1) * fw / w).max(x * fw / w + 1).min(fw));
    let (y0, y1) = (y * fh / h, ((y + 1) * fh / h).max(y * fh / h + 1).min(fh));
    let mut sum = [0u32; 3];
    let mut n = 0u32;
    for yy in y0..y1 {
        for xx in x0..x1 {
            if let Some(p) = frame.pixel(xx, yy) {
                for c in 0..3 {
                    sum[c] += u32::from(p[c]);
                }
                n += 1;
            }
        }
    }
    let n = n.max(1);
    [(sum[0] / n) as u8, (sum[1] / n) as u8, (sum[2] / n) as u8]
}

fn luma(p: [u8; 3]) -> f64 {
    (0.299 * f64::from(p[0]) + 0.587 * f64::from(p[1]) + 0.114 * f64::from(p[2])) / 255.0
}

/// `frame` as lines of at most `cols` x `rows` cells, square pixels, its
/// aspect kept.
pub(crate) fn frame_lines(
    frame: &Frame,
    cols: u16,
    rows: u16,
    theme: &Theme,
) -> Vec<Line<'static>> {
    if frame.width == 0 || frame.height == 0 || cols == 0 || rows == 0 {
        return Vec::new();
    }
    // Pixels per cell: one across, two down.
    let scale = (f64::from(cols) / f64::from(frame.width))
        .min(2.0 * f64::from(rows) / f64::from(frame.height));
    let w = ((f64::from(frame.width) * scale).floor() as u32).max(1);
    let h = (((f64::from(frame.height) * scale).floor() as u32) / 2 * 2).max(2);
    (0..h / 2)
        .map(|row| {
            let spans: Vec<Span<'static>> = (0..w)
                .map(|x| {
                    let top = sample(frame, x, 2 * row, w, h);
                    let bottom = sample(frame, x, 2 * row + 1, w, h);
                    if theme.colour {
                        Span::styled(
                            "▀",
                            Style::default()
                                .fg(Color::Rgb(top[0], top[1], top[2]))
                                .bg(Color::Rgb(bottom[0], bottom[1], bottom[2])),
                        )
                    } else {
                        let v = (luma(top) + luma(bottom)) / 2.0;
                        let i =
                            ((v * (RAMP.len() - 1) as f64).round() as usize).min(RAMP.len() - 1);
                        Span::raw(char::from(RAMP[i]).to_string())
                    }
                })
                .collect();
            Line::from(spans)
        })
        .collect()
}

/// The camera panel: the live frame and, once a trained autoencoder is
/// loaded, its reconstruction beside it.
pub(crate) fn draw_camera(frame: &mut TermFrame, app: &App, theme: &Theme, area: Rect) {
    let [live, seen] =
        Layout::horizontal([Constraint::Ratio(1, 2), Constraint::Ratio(1, 2)]).areas(area);
    let inner = |r: Rect| (r.width.saturating_sub(2), r.height.saturating_sub(2));
    let camera_title = app
        .profile
        .camera
        .as_ref()
        .map_or(" camera ".to_string(), |c| format!(" camera {} ", c.topic));
    let (w, h) = inner(live);
    let lines = match &app.seen.frame {
        Some(f) => frame_lines(f, w, h, theme),
        None => vec![Line::from("no frame yet")],
    };
    frame.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(camera_title)),
        live,
    );
    let (w, h) = inner(seen);
    let lines = match &app.seen.reconstruction {
        Some(f) => frame_lines(f, w, h, theme),
        None => vec![
            Line::from("what the network sees"),
            Line::from("appears after training"),
        ],
    };
    frame.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(" autoencoder ")),
        seen,
    );
}

/// The mirror map's rows: each leader signal beside the follower command
/// it drives, in degrees for angles.
pub(crate) fn draw_mirror(frame: &mut TermFrame, app: &App, area: Rect) {
    let p = &app.profile;
    let last = app.history.back();
    let command = last.and_then(|t| t.command.as_deref());
    let state = last.map(|t| t.state.as_slice());
    let mut lines = vec![Line::from(format!(
        "{:<24} {:>8}   {:<20} {:>8}",
        "leader", "[deg]", "follower command", "[deg]"
    ))];
    for m in &p.mirror {
        let leader = p
            .observed_index(&m.leader)
            .and_then(|i| app.seen.observed.get(i).copied())
            .or_else(|| {
                p.signal_index(&m.leader)
                    .and_then(|i| state.and_then(|s| s.get(i).copied()))
            });
        let follower = p
            .command_signals()
            .iter()
            .position(|s| s.name == m.follower)
            .and_then(|i| command.and_then(|c| c.get(i).copied()));
        let deg = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{:.1}", v.to_degrees()));
        lines.push(Line::from(format!(
            "{:<24} {:>8} {} {:<20} {:>8}",
            m.leader,
            deg(leader),
            if m.sign < 0.0 { "-" } else { "=" },
            m.follower,
            deg(follower)
        )));
    }
    frame.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(" leader -> follower ")),
        area,
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_keep_their_aspect_and_brightness() {
        // Left half black, right half white.
        let mut rgb = Vec::new();
        for _y in 0..8 {
            for x in 0..8 {
                let v = if x < 4 { 0 } else { 255 };
                rgb.extend([v, v, v]);
            }
        }
        let f = Frame::new(8, 8, rgb).unwrap();
        let lines = frame_lines(&f, 40, 4, &Theme { colour: false });
        // 8 px square in 4 rows: 8 x 8 pixels, 8 columns.
        assert_eq!(lines.len(), 4);
        let text: Vec<String> = lines
            .iter()
            .map(|l| l.spans.iter().map(|s| s.content.as_ref()).collect())
            .collect();
        assert_eq!(text[0], "    @@@@");
        let coloured = frame_lines(&f, 40, 4, &Theme { colour: true });
        assert_eq!(coloured[0].spans[0].style.fg, Some(Color::Rgb(0, 0, 0)));
        assert_eq!(
            coloured[0].spans[7].style.bg,
            Some(Color::Rgb(255, 255, 255))
        );
        assert!(frame_lines(&f, 0, 4, &Theme { colour: true }).is_empty());
    }
}
