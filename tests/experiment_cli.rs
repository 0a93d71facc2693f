//! `kata experiment` writes metrics.json in the documented shape, report.md
//! and the plots (a short run: the figures are checked in tests/acceptance.rs).

use std::path::Path;
use std::process::{Command, Output};

/// `kata experiment tendon-1` with 40 epochs at seed 3 into `out`.
fn short_experiment(out: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_kata"))
        .args([
            "experiment",
            "tendon-1",
            "--epochs",
            "40",
            "--seed",
            "3",
            "--out",
        ])
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn experiment_writes_metrics_report_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("exp");
    let run = short_experiment(&out);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let text = std::fs::read_to_string(out.join("metrics.json")).unwrap();
    let m: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(m["experiment"], "tendon-1");
    assert_eq!(m["seed"], 3);
    assert_eq!(m["epochs"], 40);
    let t = &m["training"];
    for key in ["final_loss", "wall_s", "replay_mean_force_abs_err_n"] {
        assert!(t[key].is_number(), "training.{key} missing: {t}");
    }
    assert!(t["r2_quadratic"]["r"].is_number() && t["r2_quadratic"]["f_style"].is_number());
    for cond in ["original", "A", "B-min", "B-max", "AB-min", "AB-max"] {
        let c = &m["conditions"][cond];
        assert_eq!(c["p"].as_array().map(Vec::len), Some(2), "{cond}: {c}");
        for key in [
            "mean_force_n",
            "final_error_deg",
            "mean_lvelocity_m_per_tick",
        ] {
            assert!(c[key].is_number(), "{cond}.{key} missing");
        }
        assert!(c["ticks_to_10deg"].is_number() || c["ticks_to_10deg"].is_null());
    }
    assert!(m["other_methods"]["literal"]["AB-min"]["mean_force_n"].is_number());
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("AB-max") && report.contains("literal"));
    for f in [
        "loss",
        "pb_space",
        "curves",
        "pb_space_literal",
        "curves_literal",
    ] {
        for ext in ["png", "svg"] {
            let len = std::fs::metadata(out.join(format!("{f}.{ext}")))
                .map(|m| m.len())
                .unwrap_or(0);
            assert!(len > 1000, "{f}.{ext} missing or empty");
        }
    }
    // A second run with the same seed and epochs reuses the saved model.
    let again = short_experiment(&out);
    assert!(again.status.success());
    let m2: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m2["training"]["final_loss"], m["training"]["final_loss"]);
    assert_eq!(m2["conditions"], m["conditions"]);
}
