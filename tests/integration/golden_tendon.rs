//! The tendon arm and its demonstrator reproduce the golden episode of
//! `shared/golden/` row by row, both through the library and through the binary.

use std::path::Path;

use kata::episode::csv::{header, write_csv};
use kata::sim::tendon::TendonParams;
use kata::teleop::scripted::record_tendon_demo;

const GOLDEN: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../shared/golden/tendon-demo_r0.04_f100_b0.10.csv"
);

/// Tolerances per column after `t`: theta [rad], three tensions [N], three lengths [m].
const TOL: [f64; 7] = [1e-6, 1e-3, 1e-3, 1e-3, 1e-7, 1e-7, 1e-7];

/// Header and numeric rows (tick index first) of a CSV file.
fn read_rows(path: &Path) -> (String, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let head = lines.next().unwrap().trim().to_string();
    let rows = lines
        .map(|l| {
            l.split(',')
                .map(|v| v.trim().parse::<f64>().unwrap())
                .collect()
        })
        .collect();
    (head, rows)
}

fn compare_with_golden(path: &Path) {
    let (gh, golden) = read_rows(Path::new(GOLDEN));
    let (h, rows) = read_rows(path);
    assert_eq!(h, gh, "header");
    assert_eq!(rows.len(), golden.len(), "number of rows");
    for (t, (row, want)) in rows.iter().zip(&golden).enumerate() {
        assert_eq!(row.len(), 8, "row {t} width");
        assert_eq!(row[0], want[0], "tick index of row {t}");
        for c in 0..7 {
            let (got, exp) = (row[c + 1], want[c + 1]);
            assert!(
                (got - exp).abs() <= TOL[c],
                "row {t}, column {}: got {got}, golden {exp} (tolerance {})",
                c + 1,
                TOL[c]
            );
        }
    }
}

#[test]
fn library_demo_matches_golden_csv() {
    let profile = kata::robots::profile("tendon-1dof").unwrap();
    let mut params = TendonParams::from_profile(&profile).unwrap();
    params.r_m = 0.04;
    let ep = record_tendon_demo(&params, 100.0, 0.1, 60, None);
    assert_eq!(ep.id, "demo_r0.04_f100_b0.10");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("lib.csv");
    write_csv(&path, &ep, &profile, profile.control_period_s()).unwrap();
    assert_eq!(read_rows(&path).0, header(&profile));
    compare_with_golden(&path);
}

#[test]
fn binary_demo_matches_golden_csv() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("demo.csv");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_kata"))
        .args([
            "sim",
            "tendon",
            "demo",
            "--r",
            "0.04",
            "--f-style",
            "100",
            "--beta",
            "0.1",
        ])
        .args(["--steps", "60", "--no-noise", "--csv"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "kata failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("final angle -89.7"), "{stdout}");
    compare_with_golden(&path);
}
