//! `kata experiment` writes metrics.json in the documented shape, report.md
//! and the plots (a short run: the figures are checked in tests/integration/acceptance.rs).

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

/// `kata experiment pr2-box`, reduced: the whole path (mirrored
/// demonstrations, autoencoder, RNNPB, online updates, disturbance) runs and
/// writes metrics.json in the issue's shape, report.md and the figures.
/// The two online conditions of a camera experiment's `metrics.json`, in
/// the shape both share: two yaws each, a 3-D `p_after`, the guard's
/// refused steps, and one trial before and after (a reduced run), each of
/// which `check` looks at.
fn for_each_trial(m: &serde_json::Value, conds: [&str; 2], check: impl Fn(&serde_json::Value)) {
    for cond in conds {
        let yaws = m["conditions"][cond].as_array().unwrap();
        assert_eq!(yaws.len(), 2, "{cond}");
        for y in yaws {
            assert!(y["yaw_deg"].is_number());
            assert_eq!(y["p_after"].as_array().map(Vec::len), Some(3));
            assert!(y["refused_steps"].is_u64(), "{cond}: {y}");
            for phase in ["before", "after"] {
                let trials = y[phase].as_array().unwrap();
                assert_eq!(trials.len(), 1);
                trials.iter().for_each(&check);
            }
        }
    }
}

#[test]
fn pr2_box_writes_metrics_in_the_documented_shape() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("pr2");
    let run_once = || {
        Command::new(env!("CARGO_BIN_EXE_kata"))
            .args([
                "experiment",
                "pr2-box",
                "--demos",
                "3",
                "--ae-epochs",
                "1",
                "--epochs",
                "20",
                "--trials",
                "1",
                "--seed",
                "5",
                "--out",
            ])
            .arg(&out)
            .output()
            .unwrap()
    };
    let run = run_once();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let text = std::fs::read_to_string(out.join("metrics.json")).unwrap();
    let m: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(m["experiment"], "pr2-box");
    assert_eq!(m["seed"], 5);
    assert_eq!(m["epochs"], 20);
    let ae = &m["autoencoder"];
    for key in ["mean_abs_pixel_error", "wall_s"] {
        assert!(ae[key].is_number(), "autoencoder.{key}: {ae}");
    }
    assert!(ae["lid_r2"].is_number() || ae["lid_r2"].is_null());
    let t = &m["training"];
    assert!(t["final_loss"].is_number() && t["wall_s"].is_number());
    assert!(t["r2_quadratic"].get("speed").is_some() && t["r2_quadratic"].get("yaw_deg").is_some());
    for_each_trial(&m, ["jvelocity-max", "jvelocity-min"], |trial| {
        assert!(trial["opened"].is_boolean());
        assert!(trial["mean_joint_speed_rad_s"].is_number());
        assert!(trial["time_to_open_s"].is_number() || trial["time_to_open_s"].is_null());
    });
    assert!(m["disturbance"]["reopened"].is_boolean());
    let demos = m["demos_opened"].as_array().unwrap();
    assert_eq!(demos[1], 3);
    assert_eq!(demos[0], 3, "every scripted demonstration opens the box");
    for f in [
        "report.md",
        "pb_space.png",
        "pb_space.svg",
        "theta_dist.csv",
        "theta_dist.png",
        "theta_dist.svg",
        "frames.png",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let csv = std::fs::read_to_string(out.join("theta_dist.csv")).unwrap();
    assert!(csv.lines().count() > 80, "one row per tick");
    // A second run on the same options uses the kept models and gives the
    // same figures.
    for f in [
        "vision.safetensors",
        "vision.json",
        "rnnpb.safetensors",
        "rnnpb.key",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let again = run_once();
    assert!(again.status.success());
    let text2 = std::fs::read_to_string(out.join("metrics.json")).unwrap();
    let m2: serde_json::Value = serde_json::from_str(&text2).unwrap();
    assert_eq!(m2["autoencoder"], m["autoencoder"]);
    assert_eq!(m2["training"], m["training"]);
    assert_eq!(m2["conditions"], m["conditions"]);
}

/// `kata experiment musashi-box`, reduced: the whole path (the body image
/// babbled and fitted, demonstrations through the tracker stream, IK and
/// the body image, autoencoder, RNNPB, online length-velocity and tension
/// updates) runs and writes metrics.json in the issue's shape, report.md and
/// the figures; a rerun reuses the kept models.
#[test]
fn musashi_box_writes_metrics_in_the_documented_shape() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("musashi");
    let run_with = |epochs: &str, more: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_kata"))
            .args([
                "experiment",
                "musashi-box",
                "--demos",
                "3",
                "--ae-epochs",
                "1",
                "--epochs",
                epochs,
                "--trials",
                "1",
                "--seed",
                "5",
                "--out",
            ])
            .arg(&out)
            .args(more)
            .output()
            .unwrap()
    };
    let run_once_at = |epochs: &str| run_with(epochs, &[]);
    let run_once = || run_once_at("20");
    let refused = run_with("20", &["--alpha-scale", "0"]);
    assert!(!refused.status.success());
    let said = String::from_utf8_lossy(&refused.stderr);
    assert!(
        said.contains("--alpha-scale") && said.contains("above zero"),
        "{said}"
    );
    let run = run_once();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let text = std::fs::read_to_string(out.join("metrics.json")).unwrap();
    let m: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(m["experiment"], "musashi-box");
    assert_eq!(m["seed"], 5);
    assert_eq!(m["epochs"], 20);
    let bi = &m["body_image"];
    assert!(bi["rms_mm"].as_f64().unwrap() < bi["nominal_rms_mm"].as_f64().unwrap());
    assert!(m["autoencoder"]["mean_abs_pixel_error"].is_number());
    let t = &m["training"];
    assert!(t["final_loss"].is_number() && t["wall_s"].is_number());
    assert!(t["r2_quadratic"].get("speed").is_some() && t["r2_quadratic"].get("yaw_deg").is_some());
    for_each_trial(&m, ["lvelocity-max", "tension-min"], |trial| {
        assert!(trial["closed"].is_boolean());
        assert!(trial["mean_tension_norm_n"].as_f64().unwrap() > 0.0);
        assert!(trial["mean_lvelocity_m_s"].is_number());
        assert!(trial["time_to_close_s"].is_number() || trial["time_to_close_s"].is_null());
    });
    assert!(m["pb_trail_cosine_v1_v2"].is_number() || m["pb_trail_cosine_v1_v2"].is_null());
    // The updates take tension over a whole demonstration's length and guard
    // the muscle lengths' travel; the window-only settings run beside them.
    assert_eq!(m["online_task_ticks"], m["options"]["steps"]);
    assert!(m["reach_min_travel_m"].as_f64().unwrap() > 0.0);
    for cond in ["lvelocity-max", "tension-min"] {
        assert_eq!(
            m["conditions_window_only"][cond].as_array().map(Vec::len),
            Some(2)
        );
    }
    let demos = m["capture"]["demos_closed"].as_array().unwrap();
    assert_eq!(demos[1], 3);
    assert_eq!(demos[0], 3, "every scripted demonstration closes the box");
    for f in [
        "report.md",
        "pb_space.png",
        "pb_space.svg",
        "lvelocity.csv",
        "lvelocity.png",
        "lvelocity.svg",
        "tension.csv",
        "tension.png",
        "tension.svg",
        "frames.png",
        "body_image.json",
        "rnnpb.key",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let csv = std::fs::read_to_string(out.join("tension.csv")).unwrap();
    assert!(csv.lines().count() > 60, "one row per tick");
    // Every p_k held, and p = 0, at each of the two yaws.
    let styles = m["styles"].as_array().unwrap();
    assert_eq!(styles.len(), 2);
    for s in styles {
        assert_eq!(s["closed"][1], 3);
        assert!(s["p0_mean_tension_norm_n"].as_f64().unwrap() > 0.0);
    }
    let styles_csv = std::fs::read_to_string(out.join("styles.csv")).unwrap();
    assert_eq!(styles_csv.lines().count(), 1 + 2 * (1 + 3));
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("## The demonstrated styles in closed loop"));
    let again = run_once();
    assert!(again.status.success());
    let m2: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m2["body_image"], m["body_image"]);
    assert_eq!(m2["training"], m["training"]);
    assert_eq!(m2["conditions"], m["conditions"]);
    assert_eq!(m2["styles"], m["styles"]);
    assert_eq!(m2["options"]["alpha_scale"], 1.0);
    // Other alphas: the models are kept and the scale is on record.
    let halved = run_with("20", &["--alpha-scale", "0.5"]);
    assert!(halved.status.success());
    let mh: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(mh["options"]["alpha_scale"], 0.5);
    assert_eq!(mh["training"], m["training"]);
    assert_eq!(mh["styles"], m["styles"]);
    // Other RNNPB epochs retrain the RNNPB alone: the autoencoder is kept.
    let other = run_once_at("21");
    assert!(other.status.success());
    let m3: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m3["epochs"], 21);
    assert_eq!(m3["autoencoder"], m["autoencoder"]);
    assert_ne!(m3["training"], m["training"]);
}

/// `kata experiment tendon-2 --seeds 4-5`, reduced: every seed gets its own
/// directory and a row of every check in sweep.md and sweep.json.
#[test]
fn seed_sweep_writes_one_table_of_every_check_at_every_seed() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    let run = Command::new(env!("CARGO_BIN_EXE_kata"))
        .args([
            "experiment",
            "tendon-2",
            "--epochs",
            "30",
            "--seeds",
            "4-5",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(s["experiment"], "tendon-2");
    let rows = s["rows"].as_array().unwrap();
    assert_eq!(
        rows.iter().map(|r| r["seed"].as_u64()).collect::<Vec<_>>(),
        [Some(4), Some(5)]
    );
    for r in rows {
        let checks = r["checks"].as_array().unwrap();
        // r^2 of both labels, the replay error, two separations, four task ends.
        assert_eq!(checks.len(), 9, "{r}");
        assert!(checks.iter().all(|c| c["pass"].is_boolean()));
        let seed = r["seed"].as_u64().unwrap();
        let m: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(out.join(format!("seed-{seed}/metrics.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!(m["seed"], seed);
        assert_eq!(m["training"]["final_loss"], r["final_loss"]);
    }
    let passing = rows
        .iter()
        .filter(|r| {
            r["checks"]
                .as_array()
                .unwrap()
                .iter()
                .all(|c| c["pass"] == true)
        })
        .count();
    let table = std::fs::read_to_string(out.join("sweep.md")).unwrap();
    assert!(
        table.contains(&format!("{passing} of 2 seeds pass every check")),
        "{table}"
    );
    assert!(
        table.contains("| 4 |") && table.contains("| 5 |"),
        "{table}"
    );
    assert!(stderr.contains("seeds pass every check"), "{stderr}");
    // --seeds is for the tendon experiments, and says so.
    let pr2 = Command::new(env!("CARGO_BIN_EXE_kata"))
        .args(["experiment", "pr2-box", "--seeds", "0-1", "--out"])
        .arg(dir.path().join("pr2"))
        .output()
        .unwrap();
    assert!(!pr2.status.success());
    assert!(String::from_utf8_lossy(&pr2.stderr).contains("--seeds"));
}
