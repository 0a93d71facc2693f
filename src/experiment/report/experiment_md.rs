//! metrics.json and report.md of an experiment.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::{
    fmt_opt, markdown_table, plot_curves, plot_loss, plot_pb_space, Curve, PbPoint, UpdatedPb,
};
use crate::experiment::metrics::{force_curve_n, theta_curve_deg};
use crate::experiment::{ConditionResult, ExperimentError, ExperimentOutcome};

fn curve(
    profile: &crate::profile::RobotProfile,
    label: &str,
    ep: &crate::episode::Episode,
) -> Curve {
    Curve {
        label: label.to_string(),
        theta_deg: theta_curve_deg(profile, ep),
        force_n: force_curve_n(profile, ep),
    }
}

fn condition_table(results: &BTreeMap<String, ConditionResult>, order: &[String]) -> String {
    let rows: Vec<Vec<String>> = order
        .iter()
        .filter_map(|n| results.get(n).map(|r| (n, &r.metrics)))
        .map(|(n, m)| {
            vec![
                n.clone(),
                format!(
                    "({})",
                    m.p.iter()
                        .map(|v| format!("{v:.3}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
                format!("{:.1}", m.mean_force_n),
                format!("{:.1}", m.final_error_deg),
                fmt_opt(m.ticks_to_10deg.map(|t| t as f64), 0),
                format!("{:.5}", m.mean_lvelocity_m_per_tick),
            ]
        })
        .collect();
    markdown_table(
        &[
            "condition",
            "p",
            "mean force [N]",
            "final error [deg]",
            "ticks to 10 deg",
            "mean l-velocity [m/tick]",
        ],
        &rows,
    )
}

fn checks_md(
    kind: crate::experiment::ExperimentKind,
    results: &BTreeMap<String, ConditionResult>,
) -> String {
    let mut s = String::new();
    for c in crate::experiment::condition_checks(kind, results) {
        let _ = writeln!(s, "- [{}] {}", if c.pass { "x" } else { " " }, c.what);
    }
    s
}

/// Write everything; returns the files written.
pub fn write(
    dir: &Path,
    outcome: &ExperimentOutcome,
    theta_task_deg: f64,
) -> Result<Vec<PathBuf>, ExperimentError> {
    std::fs::create_dir_all(dir).map_err(|e| ExperimentError::write(dir, e))?;
    let m = &outcome.metrics;
    let kind = m.experiment;
    let mut files = Vec::new();

    let json_path = dir.join("metrics.json");
    let json =
        serde_json::to_string_pretty(m).map_err(|e| ExperimentError::write(&json_path, e))?;
    std::fs::write(&json_path, json + "\n").map_err(|e| ExperimentError::write(&json_path, e))?;
    files.push(json_path);

    let labels = kind.style_labels();
    let pb_points: Vec<PbPoint> = outcome
        .demos
        .iter()
        .zip(&outcome.pks)
        .map(|(d, p)| {
            let l = |k: &str| d.labels.get(k).cloned().unwrap_or_default();
            PbPoint {
                label: format!(
                    "{}={} {}={}",
                    labels[0],
                    l(labels[0]),
                    labels[1],
                    l(labels[1])
                ),
                p: p.clone(),
                group: format!("{}={}", labels[1], l(labels[1])),
            }
        })
        .collect();
    let demos: Vec<Curve> = outcome
        .demos
        .iter()
        .map(|d| curve(&outcome.profile, &d.id, d))
        .collect();
    let order: Vec<String> = std::iter::once("original".to_string())
        .chain(
            crate::experiment::paper_conditions(kind, 1.0)
                .into_iter()
                .map(|c| c.name),
        )
        .collect();
    let mut methods: Vec<(&str, &BTreeMap<String, ConditionResult>)> = Vec::new();
    let head_name = m.methods.first().map_or("kata", |x| x.name.as_str());
    methods.push((head_name, &m.conditions));
    for (name, res) in &m.other_methods {
        methods.push((name.as_str(), res));
    }

    let loss = plot_loss(&dir.join("loss"), &outcome.loss_history)
        .map_err(|e| ExperimentError::write(dir, e))?;
    files.extend(loss);
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# kata experiment {} (seed {}, {} epochs)\n",
        kind.name(),
        m.seed,
        m.epochs
    );
    let _ = writeln!(md, "## Training\n");
    let _ = writeln!(
        md,
        "- final loss (MSE, z-space): {:.3e}\n- wall time: {:.1} s\n- R^2 of a quadratic fit p -> label: {}\n- replay mean-force error (own p_k, own r): {:.1} N\n",
        m.training.final_loss,
        m.training.wall_s,
        crate::experiment::metrics::r2_summary(&m.training.r2_quadratic),
        m.training.replay_mean_force_abs_err_n
    );
    let _ = writeln!(md, "![training loss](loss.png)\n");
    let replay_rows: Vec<Vec<String>> = m
        .replays
        .iter()
        .map(|(id, d, r)| {
            vec![
                id.clone(),
                format!("{d:.1}"),
                format!("{r:.1}"),
                format!("{:.1}", (d - r).abs()),
            ]
        })
        .collect();
    let _ = writeln!(
        md,
        "{}",
        markdown_table(
            &[
                "demonstration",
                "demo mean force [N]",
                "replay mean force [N]",
                "|error| [N]"
            ],
            &replay_rows
        )
    );

    for (mi, (name, results)) in methods.iter().enumerate() {
        let suffix = if mi == 0 {
            String::new()
        } else {
            format!("_{name}")
        };
        let updated: Vec<UpdatedPb> = order
            .iter()
            .filter(|n| n.as_str() != "original")
            .filter_map(|n| {
                results.get(n).map(|r| UpdatedPb {
                    condition: n.clone(),
                    p: r.metrics.p.clone(),
                    trail: r.trail.clone(),
                })
            })
            .collect();
        let runs: Vec<Curve> = order
            .iter()
            .filter_map(|n| {
                results
                    .get(n)
                    .and_then(|r| r.run.as_ref())
                    .map(|run| curve(&outcome.profile, n, &run.episode))
            })
            .collect();
        files.extend(
            plot_pb_space(&dir.join(format!("pb_space{suffix}")), &pb_points, &updated)
                .map_err(|e| ExperimentError::write(dir, e))?,
        );
        files.extend(
            plot_curves(
                &dir.join(format!("curves{suffix}")),
                &demos,
                &runs,
                theta_task_deg,
            )
            .map_err(|e| ExperimentError::write(dir, e))?,
        );
        let method = m.methods.iter().find(|x| x.name == *name);
        let _ = writeln!(
            md,
            "## PB update: {name}{}\n",
            if mi == 0 { " (headline)" } else { "" }
        );
        if let Some(method) = method {
            let s = &method.settings;
            let _ = writeln!(
                md,
                "Momentum SGD lr {}, momentum {}, {} iterations, alphas x{} {:?}, term A scaled {}, style terms scaled {}, gradient clip {}, region {}, start {}, reach guard {}, term A {}.\n",
                s.lr,
                s.momentum,
                s.iterations,
                method.alpha_scale,
                method.alpha_magnitudes,
                if s.scale_match { "yes" } else { "no" },
                if s.scale_style { "yes" } else { "no" },
                s.max_grad_norm.map_or("off".to_string(), |v| format!("{v}")),
                match method.region {
                    None => "off".to_string(),
                    Some(crate::experiment::RegionRule::Ball(m)) => format!("one ball around the p_k ({m} x their largest distance from the centroid)"),
                    Some(crate::experiment::RegionRule::Hull(m)) => {
                        format!("convex hull of the p_k, inflated by {m} about their centroid")
                    }
                    Some(crate::experiment::RegionRule::NearDemos(m)) => {
                        format!("balls around each p_k ({m} x the median nearest-neighbour distance)")
                    }
                },
                if method.start_at_best_pk { "best of p = 0 and the p_k" } else { "p = 0" },
                method.reach_slack.map_or("off".to_string(), |slack| format!(
                    "{:.0}% of the shortest demonstration's joint travel",
                    (1.0 - slack) * 100.0
                )),
                if s.match_unstyled {
                    "on the state channels no style term targets (all when a command is styled)"
                } else {
                    "on every state channel"
                },
            );
        }
        let _ = writeln!(md, "{}", condition_table(results, &order));
        let _ = writeln!(md, "Acceptance:\n\n{}", checks_md(kind, results));
        let _ = writeln!(
            md,
            "![PB space](pb_space{suffix}.png)\n\n![closed-loop runs](curves{suffix}.png)\n"
        );
    }
    let md_path = dir.join("report.md");
    std::fs::write(&md_path, md).map_err(|e| ExperimentError::write(&md_path, e))?;
    files.push(md_path);
    Ok(files)
}
