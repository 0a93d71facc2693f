//! A seed sweep: one experiment at many seeds, one row per seed of every
//! acceptance check and the training figures, as a Markdown table
//! (`sweep.md`) and JSON (`sweep.json`). Pure: running the seeds and writing
//! the files is the caller's (`kata experiment --seeds`).

use std::collections::BTreeMap;

use serde::Serialize;

use super::metrics::Check;
use super::{ExperimentKind, Metrics};

/// Parse a seed list: `7`, `0-9`, `0,3,5-7` (ascending ranges, each seed
/// once, in the order given).
pub fn parse_seeds(text: &str) -> Result<Vec<u64>, String> {
    let mut out: Vec<u64> = Vec::new();
    for part in text.split(',').map(str::trim) {
        if part.is_empty() {
            return Err(format!("empty entry in seed list `{text}`"));
        }
        let (lo, hi) = match part.split_once('-') {
            Some((a, b)) => (parse_seed(a, text)?, parse_seed(b, text)?),
            None => {
                let s = parse_seed(part, text)?;
                (s, s)
            }
        };
        if hi < lo {
            return Err(format!("seed range `{part}` runs backwards"));
        }
        if hi - lo >= 10_000 {
            return Err(format!("seed range `{part}` has more than 10000 seeds"));
        }
        for s in lo..=hi {
            if !out.contains(&s) {
                out.push(s);
            }
        }
    }
    Ok(out)
}

fn parse_seed(s: &str, whole: &str) -> Result<u64, String> {
    s.trim().parse().map_err(|_| {
        format!(
            "`{}` in seed list `{whole}` is not a seed (0, 1, 2, ...)",
            s.trim()
        )
    })
}

/// One seed's row.
#[derive(Debug, Clone, Serialize)]
pub struct SeedRow {
    /// The seed.
    pub seed: u64,
    /// Training wall time [s].
    pub train_wall_s: f64,
    /// Epochs the run took.
    pub epochs_run: usize,
    /// Loss of the weights kept.
    pub final_loss: f64,
    /// R^2 per label.
    pub r2_quadratic: BTreeMap<String, f64>,
    /// Replay error [N].
    pub replay_err_n: f64,
    /// Every check, in [`Metrics::checks`] order.
    pub checks: Vec<Check>,
}

impl SeedRow {
    /// The row of one seed's metrics.
    pub fn of(m: &Metrics) -> Self {
        Self {
            seed: m.seed,
            train_wall_s: m.training.wall_s,
            epochs_run: m.training.epochs_run,
            final_loss: m.training.final_loss,
            r2_quadratic: m.training.r2_quadratic.clone(),
            replay_err_n: m.training.replay_mean_force_abs_err_n,
            checks: m.checks(),
        }
    }

    /// Whether every check passed.
    pub fn passed(&self) -> bool {
        self.checks.iter().all(|c| c.pass)
    }
}

/// A sweep's results so far.
#[derive(Debug, Clone, Serialize)]
pub struct Sweep {
    /// The experiment.
    pub experiment: ExperimentKind,
    /// Epoch bound of every run.
    pub epochs: usize,
    /// One row per finished seed, in the order run.
    pub rows: Vec<SeedRow>,
}

impl Sweep {
    /// Seeds that passed every check.
    pub fn passing(&self) -> usize {
        self.rows.iter().filter(|r| r.passed()).count()
    }

    /// The table: one row per seed, one column per check (`pass` or the
    /// check's text where it failed), then the training figures.
    pub fn markdown(&self) -> String {
        let names: Vec<String> = self
            .rows
            .first()
            .map(|r| r.checks.iter().map(|c| check_name(&c.what)).collect())
            .unwrap_or_default();
        let mut out = format!(
            "# kata experiment {} seed sweep: {} of {} seeds pass every check\n\n\
             Epoch bound {}; the headline PB method. A failed check shows its figures.\n\n",
            self.experiment.name(),
            self.passing(),
            self.rows.len(),
            self.epochs
        );
        out.push_str("| seed | all | train s | epochs | loss | ");
        for n in &names {
            out.push_str(n);
            out.push_str(" | ");
        }
        out.push('\n');
        out.push_str(&"|---".repeat(5 + names.len()));
        out.push_str("|\n");
        for r in &self.rows {
            out.push_str(&format!(
                "| {} | {} | {:.1} | {} | {:.2e} | ",
                r.seed,
                if r.passed() { "pass" } else { "FAIL" },
                r.train_wall_s,
                r.epochs_run,
                r.final_loss
            ));
            for c in &r.checks {
                if c.pass {
                    out.push_str("pass | ");
                } else {
                    out.push_str(&format!("FAIL: {} | ", c.what));
                }
            }
            out.push('\n');
        }
        out.push_str("\nChecks, with the figures of the first seed:\n\n");
        if let Some(r) = self.rows.first() {
            for (n, c) in names.iter().zip(&r.checks) {
                out.push_str(&format!("- {n}: {}\n", c.what));
            }
        }
        out
    }
}

/// A short column name for a check: its words before the first figure.
fn check_name(what: &str) -> String {
    let words: Vec<&str> = what
        .split_whitespace()
        .take_while(|w| {
            !(w.starts_with(|c: char| c.is_ascii_digit() || c == '(')
                || w.starts_with('-') && w[1..].starts_with(|c: char| c.is_ascii_digit())
                || matches!(*w, "=" | "<" | ">" | "<=" | ">="))
        })
        .collect();
    if words.is_empty() {
        what.to_string()
    } else {
        words.join(" ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_lists_take_single_seeds_ranges_and_mixtures() {
        assert_eq!(parse_seeds("7").unwrap(), vec![7]);
        assert_eq!(parse_seeds("0-3").unwrap(), vec![0, 1, 2, 3]);
        assert_eq!(parse_seeds("5, 1-2,5").unwrap(), vec![5, 1, 2]);
        assert!(parse_seeds("3-1").unwrap_err().contains("backwards"));
        assert!(parse_seeds("a").unwrap_err().contains("`a`"));
        assert!(parse_seeds("1,,2").unwrap_err().contains("empty"));
    }

    #[test]
    fn check_names_stop_at_the_first_figure() {
        assert_eq!(
            check_name("AB-min mean force 12.0 N < A's 14.0 N"),
            "AB-min mean force"
        );
        assert_eq!(
            check_name("replay mean force error 3.1 N <= 40"),
            "replay mean force error"
        );
        assert_eq!(check_name("B-max / B-min = 1.50 >= 2"), "B-max / B-min");
        assert_eq!(
            check_name("Fmin-Vmin ends within 10 deg (3.0 deg)"),
            "Fmin-Vmin ends within"
        );
    }

    fn row(seed: u64, pass: bool) -> SeedRow {
        SeedRow {
            seed,
            train_wall_s: 10.0,
            epochs_run: 900,
            final_loss: 1e-4,
            r2_quadratic: BTreeMap::new(),
            replay_err_n: 3.0,
            checks: vec![
                Check {
                    what: "replay mean force error 3.0 N <= 40".into(),
                    pass: true,
                },
                Check {
                    what: "B-max / B-min = 1.50 >= 2".into(),
                    pass,
                },
            ],
        }
    }

    #[test]
    fn the_table_counts_passing_seeds_and_shows_failed_figures() {
        let sweep = Sweep {
            experiment: ExperimentKind::Tendon1,
            epochs: 3000,
            rows: vec![row(0, true), row(1, false)],
        };
        assert_eq!(sweep.passing(), 1);
        let md = sweep.markdown();
        assert!(md.contains("1 of 2 seeds pass every check"), "{md}");
        assert!(md.contains("| 0 | pass |"), "{md}");
        assert!(md.contains("| 1 | FAIL |"), "{md}");
        assert!(md.contains("FAIL: B-max / B-min = 1.50 >= 2"), "{md}");
        assert!(
            md.contains("| replay mean force error | B-max / B-min | "),
            "{md}"
        );
    }
}
