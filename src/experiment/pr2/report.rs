//! `pr2-box`'s outputs: `metrics.json`, `report.md` with the acceptance
//! checks, the PB space (PNG and SVG), `theta_dist.csv` (the paper's
//! `||theta_t - theta_init||_2` of every trial) and camera frames beside
//! their reconstructions (`frames.png`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::{Pr2Metrics, Pr2Outcome, Trial};
use crate::experiment::metrics::Check;
use crate::experiment::report::trials::{
    before_after_lines, series_csv, write_file, write_frame_sheet, write_metrics_json,
    write_pb_space,
};
use crate::experiment::report::{fmt_opt, markdown_table, plot_panels, SeriesPanel};
use crate::experiment::ExperimentError;

fn mean_time(trials: &[Trial]) -> Option<f64> {
    let times: Vec<f64> = trials.iter().filter_map(|t| t.time_to_open_s).collect();
    (times.len() == trials.len() && !times.is_empty())
        .then(|| times.iter().sum::<f64>() / times.len() as f64)
}

/// The acceptance checks on `m`.
pub fn acceptance(m: &Pr2Metrics) -> Vec<Check> {
    let mut checks = Vec::new();
    let all_open = m
        .conditions
        .values()
        .flatten()
        .all(|y| y.before.iter().chain(&y.after).all(|t| t.opened))
        && m.disturbance.reopened;
    checks.push(Check {
        what:
            "the box opens in every run (before, after, both yaws) and again after the disturbance"
                .into(),
        pass: all_open,
    });
    let ratio_check = |name: &str, want_faster: bool| {
        let mut ok = true;
        let mut parts = Vec::new();
        for y in m.conditions.get(name).into_iter().flatten() {
            let (b, a) = (mean_time(&y.before), mean_time(&y.after));
            let pass = match (b, a) {
                (Some(b), Some(a)) if want_faster => a <= 0.85 * b,
                (Some(b), Some(a)) => a >= 1.15 * b,
                _ => false,
            };
            ok &= pass;
            parts.push(format!(
                "yaw {:.0}: {} -> {} s",
                y.yaw_deg,
                fmt_opt(b, 1),
                fmt_opt(a, 1)
            ));
        }
        (ok, parts.join(", "))
    };
    let (ok, text) = ratio_check("jvelocity-max", true);
    checks.push(Check {
        what: format!("maximising jvelocity opens >= 15% sooner at each yaw ({text})"),
        pass: ok,
    });
    let (ok, text) = ratio_check("jvelocity-min", false);
    checks.push(Check {
        what: format!("minimising jvelocity opens >= 15% later at each yaw ({text})"),
        pass: ok,
    });
    let ae = &m.autoencoder;
    checks.push(Check {
        what: format!(
            "autoencoder held-out mean abs pixel error <= 0.03 ({:.4})",
            ae.mean_abs_pixel_error
        ),
        pass: ae.mean_abs_pixel_error <= 0.03,
    });
    checks.push(Check {
        what: format!(
            "lid angle linear in z, held-out R^2 >= 0.9 ({:.3})",
            ae.lid_r2
        ),
        pass: ae.lid_r2 >= 0.9,
    });
    let speed_r2 = m
        .training
        .r2_quadratic
        .get("speed")
        .copied()
        .unwrap_or(f64::NAN);
    checks.push(Check {
        what: format!("p_k organise by speed, quadratic R^2 >= 0.6 ({speed_r2:.3})"),
        pass: speed_r2 >= 0.6,
    });
    checks
}

fn trial_cells(trials: &[Trial]) -> String {
    trials
        .iter()
        .map(|t| fmt_opt(t.time_to_open_s, 1))
        .collect::<Vec<_>>()
        .join(" / ")
}

fn speed_cells(trials: &[Trial]) -> String {
    trials
        .iter()
        .map(|t| format!("{:.3}", t.mean_joint_speed_rad_s))
        .collect::<Vec<_>>()
        .join(" / ")
}

/// The paper's evaluation figure: a panel per condition and yaw with the
/// trials before and after the update and their averages.
fn theta_dist_panels(m: &Pr2Metrics) -> Vec<SeriesPanel> {
    fn series(trials: &[Trial]) -> Vec<&[f64]> {
        trials.iter().map(|t| t.theta_dist.as_slice()).collect()
    }
    let mut panels = Vec::new();
    for (name, ys) in &m.conditions {
        for y in ys {
            panels.push(SeriesPanel {
                title: format!("{name}, box yaw {:.0}°", y.yaw_deg),
                lines: before_after_lines(&series(&y.before), &series(&y.after)),
            });
        }
    }
    panels
}

/// Write every output of `outcome` into `dir`; returns the files.
pub fn write_pr2(dir: &Path, outcome: &Pr2Outcome) -> Result<Vec<PathBuf>, ExperimentError> {
    let m = &outcome.metrics;
    let mut files = vec![write_metrics_json(dir, m)?];

    // The PB space: every p_k, coloured by its speed bin, and the online trails.
    files.extend(write_pb_space(
        dir,
        &outcome.pks,
        &outcome.labels,
        [0.93, 1.27],
        &m.conditions,
    )?);

    // ||theta_t - theta_init||_2 of every trial, one column each.
    let mut columns: Vec<(String, &[f64])> = Vec::new();
    for (name, ys) in &m.conditions {
        for y in ys {
            for (k, t) in y.before.iter().enumerate() {
                columns.push((
                    format!("{name}_yaw{:.0}_before{}", y.yaw_deg, k + 1),
                    &t.theta_dist,
                ));
            }
            for (k, t) in y.after.iter().enumerate() {
                columns.push((
                    format!("{name}_yaw{:.0}_after{}", y.yaw_deg, k + 1),
                    &t.theta_dist,
                ));
            }
        }
    }
    let csv = series_csv(&columns);
    files.push(write_file(&dir.join("theta_dist.csv"), csv.as_bytes())?);
    files.extend(
        plot_panels(
            &dir.join("theta_dist"),
            "||θ_t - θ_init||: before (p = 0) and after the online update",
            &theta_dist_panels(m),
            2,
            outcome.period_s,
            "||θ - θ_init|| [rad]",
        )
        .map_err(|e| ExperimentError::write(&dir.join("theta_dist"), e))?,
    );

    files.extend(write_frame_sheet(dir, &outcome.frames)?);

    let mut md = String::new();
    let _ = writeln!(md, "# pr2-box: seed {}, {} epochs\n", m.seed, m.epochs);
    let _ = writeln!(
        md,
        "{} demonstrations (opened: {} of {}; in {} the lid was dropped after it opened and opened again), autoencoder {:.1} s ({:.0} images/s), RNNPB {:.1} s, final loss {:.3e}. The online updates run over the first {} ticks of their runs (the demonstrations' mean time to open).\n",
        m.options.demos,
        m.demos_opened.0,
        m.demos_opened.1,
        m.demos_reopened,
        m.autoencoder.wall_s,
        m.autoencoder.images_per_s,
        m.training.wall_s,
        m.training.final_loss,
        m.online_update_ticks
    );
    let _ = writeln!(md, "## Acceptance\n");
    for c in acceptance(m) {
        let _ = writeln!(md, "- [{}] {}", if c.pass { "x" } else { " " }, c.what);
    }
    let _ = writeln!(md, "\n## Time to open [s] and mean joint speed [rad/s]\n");
    let mut rows = Vec::new();
    for (name, ys) in &m.conditions {
        for y in ys {
            rows.push(vec![
                name.clone(),
                format!("{:.0}", y.yaw_deg),
                trial_cells(&y.before),
                trial_cells(&y.after),
                speed_cells(&y.before),
                speed_cells(&y.after),
                y.p_after
                    .iter()
                    .map(|v| format!("{v:.3}"))
                    .collect::<Vec<_>>()
                    .join(", "),
            ]);
        }
    }
    md.push_str(&markdown_table(
        &[
            "condition",
            "yaw [deg]",
            "before",
            "after",
            "speed before",
            "speed after",
            "p after",
        ],
        &rows,
    ));
    let d = &m.disturbance;
    let _ = writeln!(
        md,
        "\nDisturbance (the simulator closes the lid 1 s after it opened): disturbed {}, reopened {}, in {} s.\n",
        d.disturbed,
        d.reopened,
        fmt_opt(d.time_to_reopen_s, 1)
    );
    let _ = writeln!(
        md,
        "PB space: `pb_space.png`/`.svg` (first two dimensions of the 3-D p). `theta_dist.png`/`.svg`: the paper's figure, every trial before and after the update and their averages; `theta_dist.csv`: its data. `frames.png`: camera frames over their reconstructions."
    );
    files.push(write_file(&dir.join("report.md"), md.as_bytes())?);
    Ok(files)
}
