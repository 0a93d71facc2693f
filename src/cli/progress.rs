//! A one-line progress display on stderr: epoch, loss, elapsed, ETA.

use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

use crate::model::train::TrainProgress;

/// Redraws at most a few times a second; on a non-terminal prints a line every 10%.
pub struct ProgressLine {
    what: String,
    last: Option<Instant>,
    tty: bool,
    last_decile: usize,
}

fn hms(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    format!("{}:{:02}:{:02}", s / 3600, (s / 60) % 60, s % 60)
}

impl ProgressLine {
    /// A progress line labelled `what`.
    pub fn new(what: impl Into<String>) -> Self {
        Self {
            what: what.into(),
            last: None,
            tty: std::io::stderr().is_terminal(),
            last_decile: 0,
        }
    }

    /// Show `p`.
    pub fn update(&mut self, p: &TrainProgress) {
        let frac = p.epoch as f64 / p.epochs.max(1) as f64;
        let line = format!(
            "{} [{:<30}] {:>3.0}% epoch {}/{} loss {:.3e} elapsed {} eta {}",
            self.what,
            "=".repeat((frac * 30.0) as usize),
            frac * 100.0,
            p.epoch,
            p.epochs,
            p.loss,
            hms(p.elapsed_s),
            hms(p.eta_s)
        );
        if self.tty {
            if self
                .last
                .is_some_and(|t| t.elapsed() < Duration::from_millis(200))
                && p.epoch < p.epochs
            {
                return;
            }
            self.last = Some(Instant::now());
            eprint!("\r{line}");
            let _ = std::io::stderr().flush();
        } else {
            let decile = (frac * 10.0) as usize;
            if decile > self.last_decile || p.epoch == p.epochs {
                self.last_decile = decile;
                eprintln!("{line}");
            }
        }
    }

    /// End the line.
    pub fn finish(&mut self) {
        if self.tty {
            eprintln!();
        }
    }
}

/// A progress line on stderr for work counted in units (episodes, bytes):
/// `label DONE/TOTAL, elapsed, ETA`, `show(done, total)` writing the
/// counts, at most twice a second and always at the end.
pub fn counted(label: &'static str, show: fn(u64, u64) -> String) -> impl FnMut(u64, u64) {
    let start = Instant::now();
    let mut shown: Option<Instant> = None;
    move |done, total| {
        if done < total && shown.is_some_and(|t| t.elapsed() < Duration::from_millis(500)) {
            return;
        }
        shown = Some(Instant::now());
        let elapsed = start.elapsed().as_secs_f64();
        let eta = elapsed / done.max(1) as f64 * total.saturating_sub(done) as f64;
        eprintln!(
            "{label} {}, {elapsed:.1} s, ETA {eta:.1} s",
            show(done, total)
        );
    }
}
