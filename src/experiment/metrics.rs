//! Figures of an experiment: forces, task error, speed, and how well `p`
//! embeds the styles (R^2 of a quadratic fit).

use serde::Serialize;

use crate::episode::Episode;
use crate::profile::{RobotProfile, SignalKind};

/// Mean over the ticks of `||f_t||_2` [N] ([`RobotProfile::tension_norm_n`]).
pub fn mean_force_n(profile: &RobotProfile, ep: &Episode) -> f64 {
    let n = ep.len().max(1) as f64;
    force_curve_n(profile, ep).iter().sum::<f64>() / n
}

/// `||f_t||_2` of every tick [N] (0 on a robot without tension signals).
pub fn force_curve_n(profile: &RobotProfile, ep: &Episode) -> Vec<f64> {
    ep.state
        .iter()
        .map(|s| profile.tension_norm_n(s).unwrap_or(0.0))
        .collect()
}

/// The first joint angle of every tick [deg] (NaN on a robot without one).
pub fn theta_curve_deg(profile: &RobotProfile, ep: &Episode) -> Vec<f64> {
    let angle = profile
        .state_indices_of_kind(SignalKind::JointAngle)
        .first()
        .copied();
    ep.state
        .iter()
        .map(|s| {
            angle
                .and_then(|i| s.get(i))
                .map_or(f64::NAN, |v| v.to_degrees())
        })
        .collect()
}

/// Metrics of one closed-loop run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunMetrics {
    /// The `p` it ran with.
    pub p: Vec<f64>,
    /// Mean over the run of `||f_t||_2` [N].
    pub mean_force_n: f64,
    /// |theta at the last tick - task| [deg].
    pub final_error_deg: f64,
    /// First tick within 10 deg of the task, if any.
    pub ticks_to_10deg: Option<usize>,
    /// Mean over the run of `||l_{t+1} - l_t||_2` of the commanded lengths [m/tick].
    pub mean_lvelocity_m_per_tick: f64,
}

impl RunMetrics {
    /// Measure `ep` of a robot laid out as `profile`, run with `p`, against
    /// the task angle.
    pub fn of(profile: &RobotProfile, ep: &Episode, p: &[f64], theta_task_deg: f64) -> Self {
        let theta = theta_curve_deg(profile, ep);
        let err = |t: f64| (t - theta_task_deg).abs();
        let lvel: Vec<f64> = ep
            .command
            .windows(2)
            .map(|w| distance(&w[1], &w[0]))
            .collect();
        Self {
            p: p.to_vec(),
            mean_force_n: mean_force_n(profile, ep),
            final_error_deg: theta.last().map_or(f64::NAN, |&t| err(t)),
            ticks_to_10deg: theta.iter().position(|&t| err(t) <= 10.0),
            mean_lvelocity_m_per_tick: lvel.iter().sum::<f64>() / lvel.len().max(1) as f64,
        }
    }
}

/// `||a - b||_2` over the common length of `a` and `b`.
pub fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// R^2 of the least-squares fit from every `p_i`, every product `p_i p_j`
/// (`i <= j`) and 1 to `y` over the points `ps` (all dimensions of `p`).
pub fn r2_quadratic(ps: &[Vec<f64>], y: &[f64]) -> f64 {
    let rows: Vec<Vec<f64>> = ps
        .iter()
        .map(|p| {
            let mut f = p.clone();
            for i in 0..p.len() {
                for j in i..p.len() {
                    f.push(p[i] * p[j]);
                }
            }
            f.push(1.0);
            f
        })
        .collect();
    r2_least_squares(&rows, y)
}

/// R^2 of the least-squares fit from `x` (and 1) to `y`, a linear read-out.
pub fn r2_linear(xs: &[Vec<f64>], y: &[f64]) -> f64 {
    let rows: Vec<Vec<f64>> = xs
        .iter()
        .map(|x| x.iter().copied().chain([1.0]).collect())
        .collect();
    r2_least_squares(&rows, y)
}

/// The least-squares linear read-out from `x` to `y`: one coefficient per
/// dimension of `x`, then the intercept; `None` when it cannot be fitted.
pub fn fit_linear(xs: &[Vec<f64>], y: &[f64]) -> Option<Vec<f64>> {
    let rows: Vec<Vec<f64>> = xs
        .iter()
        .map(|x| x.iter().copied().chain([1.0]).collect())
        .collect();
    least_squares(&rows, y)
}

/// Coefficients of the least-squares fit of `y` on the feature rows `rows`
/// (normal equations with a tiny ridge).
fn least_squares(rows: &[Vec<f64>], y: &[f64]) -> Option<Vec<f64>> {
    let n = rows.first().map(Vec::len)?;
    if rows.iter().any(|r| r.len() != n) || rows.len() != y.len() {
        return None;
    }
    let mut ata = vec![vec![0.0f64; n]; n];
    let mut aty = vec![0.0f64; n];
    for (r, &yi) in rows.iter().zip(y) {
        for i in 0..n {
            aty[i] += r[i] * yi;
            for j in 0..n {
                ata[i][j] += r[i] * r[j];
            }
        }
    }
    for (i, row) in ata.iter_mut().enumerate() {
        row[i] += 1e-12;
    }
    solve(ata, aty)
}

/// R^2 of the least-squares fit of `y` on the feature rows `rows` (normal
/// equations with a tiny ridge, so a degenerate design stays solvable);
/// NaN when `y` is constant or the rows are unusable.
pub fn r2_least_squares(rows: &[Vec<f64>], y: &[f64]) -> f64 {
    let Some(coef) = least_squares(rows, y) else {
        return f64::NAN;
    };
    let mean = y.iter().sum::<f64>() / y.len().max(1) as f64;
    let ss_tot: f64 = y.iter().map(|v| (v - mean) * (v - mean)).sum();
    let ss_res: f64 = rows
        .iter()
        .zip(y)
        .map(|(r, &yi)| {
            let pred: f64 = r.iter().zip(&coef).map(|(a, c)| a * c).sum();
            (yi - pred) * (yi - pred)
        })
        .sum();
    if ss_tot > 0.0 {
        1.0 - ss_res / ss_tot
    } else {
        f64::NAN
    }
}

/// `label r2, label r2` for a report line.
pub fn r2_summary(r2: &std::collections::BTreeMap<String, f64>) -> String {
    r2.iter()
        .map(|(k, v)| format!("{k} {v:.3}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Gaussian elimination with partial pivoting: `x` with `a x = b`.
#[allow(clippy::needless_range_loop)] // index arithmetic mirrors the textbook algorithm
fn solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Option<Vec<f64>> {
    let n = b.len();
    for col in 0..n {
        let piv = (col..n).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[piv][col].abs() < 1e-300 {
            return None;
        }
        a.swap(col, piv);
        b.swap(col, piv);
        for row in col + 1..n {
            let f = a[row][col] / a[col][col];
            for k in col..n {
                a[row][k] -= f * a[col][k];
            }
            b[row] -= f * b[col];
        }
    }
    let mut x = vec![0.0; n];
    for row in (0..n).rev() {
        let s: f64 = (row + 1..n).map(|k| a[row][k] * x[k]).sum();
        x[row] = (b[row] - s) / a[row][row];
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn r2_is_one_for_an_exact_quadratic_and_low_for_noise() {
        let ps: Vec<Vec<f64>> = (0..12)
            .map(|i| vec![(i as f64 * 0.7).sin(), (i as f64 * 1.3).cos()])
            .collect();
        let y: Vec<f64> = ps
            .iter()
            .map(|p| 3.0 * p[0] - p[1] * p[1] + 0.5 * p[0] * p[1] + 2.0)
            .collect();
        assert!((r2_quadratic(&ps, &y) - 1.0).abs() < 1e-9);
        let noise: Vec<f64> = (0..12).map(|i| ((i * 7919) % 13) as f64).collect();
        assert!(r2_quadratic(&ps, &noise) < 0.9);
        // Three dimensions: the third one counts.
        let ps3: Vec<Vec<f64>> = (0..30)
            .map(|i| {
                let t = i as f64;
                vec![(t * 0.7).sin(), (t * 1.3).cos(), (t * 0.37).sin()]
            })
            .collect();
        let y3: Vec<f64> = ps3.iter().map(|p| p[2] * p[2] - p[0] * p[2]).collect();
        assert!((r2_quadratic(&ps3, &y3) - 1.0).abs() < 1e-9);
        let two: Vec<Vec<f64>> = ps3.iter().map(|p| p[..2].to_vec()).collect();
        assert!(r2_quadratic(&two, &y3) < 0.9);
        // A linear read-out.
        let y_lin: Vec<f64> = ps3.iter().map(|p| 2.0 * p[0] - p[2] + 0.3).collect();
        assert!((r2_linear(&ps3, &y_lin) - 1.0).abs() < 1e-9);
        assert!(r2_linear(&ps3, &y3) < 0.9);
        assert!(r2_linear(&[], &[]).is_nan());
    }

    #[test]
    fn run_metrics_measure_force_error_and_speed() {
        let ep = Episode {
            id: "e".into(),
            labels: Default::default(),
            state: vec![
                vec![0.0, 3.0, 4.0, 0.0],
                vec![-85f64.to_radians(), 0.0, 0.0, 10.0],
            ],
            command: vec![vec![0.3, 0.3, 0.3], vec![0.3, 0.3, 0.34]],
        };
        let profile = crate::robots::profile("tendon-1dof").unwrap();
        let m = RunMetrics::of(&profile, &ep, &[0.0, 0.0], -90.0);
        assert!((m.mean_force_n - 7.5).abs() < 1e-12);
        assert!((m.final_error_deg - 5.0).abs() < 1e-9);
        assert_eq!(m.ticks_to_10deg, Some(1));
        assert!((m.mean_lvelocity_m_per_tick - 0.04).abs() < 1e-12);
    }
}

/// One acceptance criterion of the issue, evaluated.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Check {
    /// What is checked, in words.
    pub what: String,
    /// Whether it holds.
    pub pass: bool,
}

fn check(what: String, pass: bool) -> Check {
    Check { what, pass }
}

/// The least R^2 of the quadratic fit from `p` to each label.
pub const R2_MIN: f64 = 0.7;

/// The largest replay error (mean over episodes) [N].
pub const REPLAY_ERR_MAX_N: f64 = 40.0;

/// The training criteria of the issue: every label's R^2 (`r2`, label ->
/// R^2) at least [`R2_MIN`], the replay error `replay_err_n` [N] at most
/// [`REPLAY_ERR_MAX_N`]. Their texts start with `r2` and `replay`.
pub fn training_checks(
    r2: &std::collections::BTreeMap<String, f64>,
    replay_err_n: f64,
) -> Vec<Check> {
    let mut out: Vec<Check> = r2
        .iter()
        .map(|(label, r2)| {
            check(
                format!("r2_quadratic {label} {r2:.3} >= {R2_MIN}"),
                *r2 >= R2_MIN,
            )
        })
        .collect();
    out.push(check(
        format!("replay mean force error {replay_err_n:.1} N <= {REPLAY_ERR_MAX_N}"),
        replay_err_n <= REPLAY_ERR_MAX_N,
    ));
    out
}

/// The per-condition acceptance criteria of an experiment on `conditions`
/// (condition name -> metrics).
pub fn acceptance(
    kind: super::ExperimentKind,
    conditions: &std::collections::BTreeMap<String, RunMetrics>,
) -> Vec<Check> {
    let get = |n: &str| conditions.get(n);
    let force = |n: &str| get(n).map_or(f64::NAN, |m| m.mean_force_n);
    let mut out = Vec::new();
    match kind {
        super::ExperimentKind::Tendon1 => {
            let (a, abmin, abmax, bmin, bmax) = (
                force("A"),
                force("AB-min"),
                force("AB-max"),
                force("B-min"),
                force("B-max"),
            );
            out.push(check(
                format!("AB-min mean force {abmin:.1} N < A's {a:.1} N"),
                abmin < a,
            ));
            out.push(check(
                format!("AB-max / AB-min = {:.2} >= 2", abmax / abmin),
                abmax / abmin >= 2.0,
            ));
            out.push(check(
                format!("B-max / B-min = {:.2} >= 2", bmax / bmin),
                bmax / bmin >= 2.0,
            ));
            for n in ["A", "AB-min", "AB-max"] {
                let e = get(n).map_or(f64::NAN, |m| m.final_error_deg);
                out.push(check(format!("{n} final error {e:.1} deg <= 5"), e <= 5.0));
            }
        }
        super::ExperimentKind::Tendon2 => {
            let fmax = (force("Fmax-Vmin") + force("Fmax-Vmax")) / 2.0;
            let fmin = (force("Fmin-Vmin") + force("Fmin-Vmax")) / 2.0;
            out.push(check(
                format!("Fmax runs' mean force {fmax:.1} N >= 1.2 x Fmin runs' {fmin:.1} N"),
                fmax >= 1.2 * fmin,
            ));
            let ticks = |n: &str| {
                get(n)
                    .and_then(|m| m.ticks_to_10deg)
                    .map_or(f64::NAN, |t| t as f64)
            };
            let vmax = (ticks("Fmin-Vmax") + ticks("Fmax-Vmax")) / 2.0;
            let vmin = (ticks("Fmin-Vmin") + ticks("Fmax-Vmin")) / 2.0;
            out.push(check(
                format!("Vmax runs reach 10 deg at tick {vmax:.1}, >= 3 ticks before Vmin runs' {vmin:.1}"),
                vmin - vmax >= 3.0,
            ));
            for n in ["Fmin-Vmin", "Fmin-Vmax", "Fmax-Vmin", "Fmax-Vmax"] {
                let e = get(n).map_or(f64::NAN, |m| m.final_error_deg);
                out.push(check(
                    format!("{n} ends within 10 deg ({e:.1} deg)"),
                    e <= 10.0,
                ));
            }
        }
    }
    out
}
