//! `musashi-box`'s outputs: `metrics.json`, `report.md` with the acceptance
//! checks, the paper's figures (`lvelocity`: `||l_t - l_init||_2` of the
//! length-velocity trials; `tension`: `||f_t||_2` of the tension trials;
//! PNG and SVG, with their data as CSV), the PB space with the `p_k` and the
//! trails of `p`, and camera frames beside their reconstructions.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::styles::{self, StyleYaw};
use super::{MusashiMetrics, MusashiOutcome, Trial, YawResult};
use crate::experiment::metrics::Check;
use crate::experiment::report::trials::{
    before_after_lines, series_csv, write_file, write_frame_sheet, write_metrics_json,
    write_pb_space,
};
use crate::experiment::report::{fmt_opt, markdown_table, plot_panels, SeriesPanel};
use crate::experiment::ExperimentError;

/// Mean time to close over `trials`; `None` unless every one closed.
pub fn mean_time(trials: &[Trial]) -> Option<f64> {
    let times: Vec<f64> = trials.iter().filter_map(|t| t.time_to_close_s).collect();
    (times.len() == trials.len() && !times.is_empty())
        .then(|| times.iter().sum::<f64>() / times.len() as f64)
}

/// Mean `||f||` over `trials` [N].
pub fn mean_tension(trials: &[Trial]) -> f64 {
    trials.iter().map(|t| t.mean_tension_norm_n).sum::<f64>() / trials.len().max(1) as f64
}

fn yaws<'a>(m: &'a MusashiMetrics, name: &str) -> &'a [YawResult] {
    m.conditions
        .get(name)
        .map(Vec::as_slice)
        .unwrap_or_default()
}

/// The acceptance checks on `m`.
pub fn acceptance(m: &MusashiMetrics) -> Vec<Check> {
    let mut checks = Vec::new();
    let bi = &m.body_image;
    checks.push(Check {
        what: format!(
            "the learned body image predicts held-out lengths within 1 mm RMS, better than the nominal map ({:.3} mm vs {:.3} mm)",
            bi.rms_mm, bi.nominal_rms_mm
        ),
        pass: bi.rms_mm <= 1.0 && bi.rms_mm < bi.nominal_rms_mm,
    });
    let all_closed = m
        .conditions
        .values()
        .flatten()
        .all(|y| y.before.iter().chain(&y.after).all(|t| t.closed));
    checks.push(Check {
        what: "the box closes in every run (before and after, both conditions, both yaws)".into(),
        pass: all_closed,
    });
    let mut ok = true;
    let mut parts = Vec::new();
    for y in yaws(m, "lvelocity-max") {
        let (b, a) = (mean_time(&y.before), mean_time(&y.after));
        // 1e-9 s: three equal times' mean is not exactly the time.
        ok &= matches!((b, a), (Some(b), Some(a)) if a <= 0.8 * b + 1e-9);
        parts.push(format!(
            "yaw {:.0}: {} -> {} s",
            y.yaw_deg,
            fmt_opt(b, 1),
            fmt_opt(a, 1)
        ));
    }
    checks.push(Check {
        what: format!(
            "maximising lvelocity closes >= 20% sooner at each yaw ({})",
            parts.join(", ")
        ),
        pass: ok && !parts.is_empty(),
    });
    let f = yaws(m, "tension-min");
    let ratios: Vec<f64> = f
        .iter()
        .map(|y| mean_tension(&y.after) / mean_tension(&y.before))
        .collect();
    let text = f
        .iter()
        .zip(&ratios)
        .map(|(y, r)| {
            format!(
                "yaw {:.0}: {:.1} -> {:.1} N ({:+.1}%)",
                y.yaw_deg,
                mean_tension(&y.before),
                mean_tension(&y.after),
                (r - 1.0) * 100.0
            )
        })
        .collect::<Vec<_>>()
        .join(", ");
    checks.push(Check {
        what: format!(
            "minimising tension: mean ||f|| not higher at either yaw, >= 5% lower at one ({text})"
        ),
        pass: !ratios.is_empty()
            && ratios.iter().all(|r| *r <= 1.0)
            && ratios.iter().any(|r| *r <= 0.95),
    });
    checks.push(Check {
        what: format!(
            "the trails of p for v1 and v2 point the same way, cosine >= 0.5 ({:.3})",
            m.pb_trail_cosine_v1_v2
        ),
        pass: m.pb_trail_cosine_v1_v2 >= 0.5,
    });
    checks
}

fn panels(m: &MusashiMetrics, name: &str, series: fn(&Trial) -> &[f64]) -> Vec<SeriesPanel> {
    yaws(m, name)
        .iter()
        .enumerate()
        .map(|(k, y)| {
            let tag = if name == "lvelocity-max" { "v" } else { "f" };
            SeriesPanel {
                title: format!("{tag}{}: {name}, box yaw {:.0}°", k + 1, y.yaw_deg),
                lines: before_after_lines(
                    &y.before.iter().map(series).collect::<Vec<_>>(),
                    &y.after.iter().map(series).collect::<Vec<_>>(),
                ),
            }
        })
        .collect()
}

fn columns<'a>(
    m: &'a MusashiMetrics,
    name: &str,
    series: fn(&Trial) -> &[f64],
) -> Vec<(String, &'a [f64])> {
    let mut out = Vec::new();
    for y in yaws(m, name) {
        for (when, trials) in [("before", &y.before), ("after", &y.after)] {
            for (k, t) in trials.iter().enumerate() {
                out.push((
                    format!("{name}_yaw{:.0}_{when}{}", y.yaw_deg, k + 1),
                    series(t),
                ));
            }
        }
    }
    out
}

fn trial_row(name: &str, y: &YawResult) -> Vec<String> {
    let cells = |trials: &[Trial], f: &dyn Fn(&Trial) -> String| {
        trials.iter().map(f).collect::<Vec<_>>().join(" / ")
    };
    let time = |t: &Trial| fmt_opt(t.time_to_close_s, 1);
    let force = |t: &Trial| format!("{:.1}", t.mean_tension_norm_n);
    let speed = |t: &Trial| format!("{:.2}", t.mean_lvelocity_m_s * 1000.0);
    vec![
        name.to_string(),
        format!("{:.0}", y.yaw_deg),
        cells(&y.before, &time),
        cells(&y.after, &time),
        cells(&y.before, &force),
        cells(&y.after, &force),
        cells(&y.before, &speed),
        cells(&y.after, &speed),
        y.p_after
            .iter()
            .map(|v| format!("{v:.3}"))
            .collect::<Vec<_>>()
            .join(", "),
    ]
}

fn trials_table(conditions: &std::collections::BTreeMap<String, Vec<YawResult>>) -> String {
    let rows: Vec<Vec<String>> = conditions
        .iter()
        .flat_map(|(name, ys)| ys.iter().map(move |y| trial_row(name, y)))
        .collect();
    markdown_table(
        &[
            "condition",
            "yaw [deg]",
            "close before",
            "close after",
            "||f|| before",
            "||f|| after",
            "l' before",
            "l' after",
            "p after",
        ],
        &rows,
    )
}

/// Write every output of `outcome` into `dir`; returns the files.
pub fn write_musashi(
    dir: &Path,
    outcome: &MusashiOutcome,
) -> Result<Vec<PathBuf>, ExperimentError> {
    let m = &outcome.metrics;
    let mut files = vec![write_metrics_json(dir, m)?];

    files.extend(write_pb_space(
        dir,
        &outcome.pks,
        &outcome.labels,
        [0.83, 1.07],
        &m.conditions,
    )?);

    for (stem, name, series, title, unit) in [
        (
            "lvelocity",
            "lvelocity-max",
            Trial::l_dist as fn(&Trial) -> &[f64],
            "||l_t - l_init||: before (p = 0) and after maximising muscle-length velocity",
            "||l - l_init|| [m]",
        ),
        (
            "tension",
            "tension-min",
            Trial::f_norm,
            "||f_t||: before (p = 0) and after minimising muscle tension",
            "||f|| [N]",
        ),
    ] {
        let csv = series_csv(&columns(m, name, series));
        files.push(write_file(
            &dir.join(format!("{stem}.csv")),
            csv.as_bytes(),
        )?);
        files.extend(
            plot_panels(
                &dir.join(stem),
                title,
                &panels(m, name, series),
                2,
                outcome.period_s,
                unit,
            )
            .map_err(|e| ExperimentError::write(&dir.join(stem), e))?,
        );
    }
    files.extend(write_frame_sheet(dir, &outcome.frames)?);

    let mut md = String::new();
    let c = &m.capture;
    let _ = writeln!(md, "# musashi-box: seed {}, {} epochs\n", m.seed, m.epochs);
    let _ = writeln!(
        md,
        "Body image: held-out RMS {:.3} mm (nominal map {:.3} mm). {} demonstrations (speed {:.1}-{:.1}x, box yaw within ±{:.0}°, f_ref {:.0}-{:.0} N) through the tracker (90 Hz, tremor), its calibration ({:.1} mm off the true frame at the hand), IK and the learned body image: {} of {} closed the box, in {:.1} s on average; the IK could not reach the target at {} ticks. Autoencoder {:.1} s ({:.0} images/s, held-out pixel error {:.4}, lid R^2 {:.3}); RNNPB {:.1} s, final loss {:.3e}, R^2 of p_k: speed {:.3}, yaw {:.3}, f_ref {:.3}. The online updates run over the first {} ticks of their runs, take the tension cost over a whole task's rollout ({} ticks) and refuse a step whose rollout moves the muscle target lengths less than {:.1} mm from the start.\n",
        m.body_image.rms_mm,
        m.body_image.nominal_rms_mm,
        m.options.demos,
        m.options.speed_range[0],
        m.options.speed_range[1],
        m.options.yaw_range_deg,
        m.options.f_ref_range_n[0],
        m.options.f_ref_range_n[1],
        c.calibration_error_mm,
        c.demos_closed.0,
        c.demos_closed.1,
        c.mean_time_to_close_s,
        c.unreachable_ticks,
        m.autoencoder.wall_s,
        m.autoencoder.images_per_s,
        m.autoencoder.mean_abs_pixel_error,
        m.autoencoder.lid_r2,
        m.training.wall_s,
        m.training.final_loss,
        m.training.r2_quadratic.get("speed").copied().unwrap_or(f64::NAN),
        m.training.r2_quadratic.get("yaw_deg").copied().unwrap_or(f64::NAN),
        m.training.r2_quadratic.get("f_ref_n").copied().unwrap_or(f64::NAN),
        m.online_update_ticks,
        m.online_task_ticks,
        m.reach_min_travel_m.unwrap_or(0.0) * 1e3
    );
    let _ = writeln!(md, "## Acceptance\n");
    for c in acceptance(m) {
        let _ = writeln!(md, "- [{}] {}", if c.pass { "x" } else { " " }, c.what);
    }
    let _ = writeln!(
        md,
        "\n## Trials: time to close [s], mean ||f|| [N], mean muscle-length speed [mm/s]\n"
    );
    md.push_str(&trials_table(&m.conditions));
    let _ = writeln!(
        md,
        "\nThe same with term B over the update's window alone and no reach guard (`conditions_window_only`, the settings before 2026-12-22):\n"
    );
    md.push_str(&trials_table(&m.conditions_window_only));
    md.push_str(&styles_table(&m.styles));
    files.push(write_file(
        &dir.join("styles.csv"),
        styles::csv(&outcome.style_trials).as_bytes(),
    )?);
    let _ = writeln!(
        md,
        "\nCosine of the v1 and v2 displacements of p: {:.3}.\n\n`styles.csv`: the trials at every held p_k; `lvelocity.png`/`.svg`: ||l_t - l_init|| of every v1/v2 trial before and after, with averages (`lvelocity.csv`); `tension.png`/`.svg`: ||f_t|| of every f1/f2 trial (`tension.csv`); `pb_space.png`/`.svg`: the p_k (first two of three dimensions) coloured by speed, and the trails of p; `frames.png`: camera frames over their reconstructions.",
        m.pb_trail_cosine_v1_v2
    );
    files.push(write_file(&dir.join("report.md"), md.as_bytes())?);
    Ok(files)
}

/// The report's section on the held `p_k` ([`styles`]).
fn styles_table(styles: &[StyleYaw]) -> String {
    let rows: Vec<Vec<String>> = styles
        .iter()
        .map(|s| {
            vec![
                format!("{:.0}", s.yaw_deg),
                format!("{} of {}", s.closed.0, s.closed.1),
                fmt_opt(s.p0_time_to_close_s, 1),
                fmt_opt(s.soonest_close_s, 1),
                format!("{:.1}", s.p0_mean_tension_norm_n),
                fmt_opt(s.least_tension_n, 1),
                format!("{:.2}", s.r_time_speed),
                format!("{:.2}", s.r_tension_f_ref),
            ]
        })
        .collect();
    format!(
        "\n## The demonstrated styles in closed loop\n\nOne trial at every trained p_k, held, at each yaw: the best an update inside their hull could reach, and whether the closed loop keeps the demonstrations' styles (r: Pearson correlation over the p_k that closed).\n\n{}",
        markdown_table(
            &[
                "yaw [deg]",
                "p_k closed",
                "close at p = 0 [s]",
                "soonest [s]",
                "||f|| at p = 0 [N]",
                "least [N]",
                "r(time, speed)",
                "r(||f||, f_ref)",
            ],
            &rows,
        )
    )
}
