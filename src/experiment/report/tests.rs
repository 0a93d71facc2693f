//! Unit tests of the plots and markdown helpers.

use super::*;

const PNG_SIG: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];

/// Asserts `paths` are a decodable-looking PNG (signature, size) and an SVG
/// containing every string of `labels`.
fn check_outputs(paths: &[PathBuf], labels: &[&str]) {
    assert_eq!(paths.len(), 2, "{paths:?}");
    let png = std::fs::read(&paths[0]).unwrap();
    assert!(paths[0].extension().unwrap() == "png");
    assert_eq!(&png[..8], &PNG_SIG, "PNG signature");
    assert!(png.len() > 4096, "PNG only {} bytes", png.len());
    // IHDR: width and height.
    let w = u32::from_be_bytes(png[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(png[20..24].try_into().unwrap());
    assert_eq!((w, h), FIGURE_SIZE);
    let svg = std::fs::read_to_string(&paths[1]).unwrap();
    assert!(paths[1].extension().unwrap() == "svg");
    assert!(svg.starts_with("<svg"), "{}", &svg[..svg.len().min(80)]);
    for l in labels {
        assert!(svg.contains(l), "SVG lacks {l:?}");
    }
}

fn example_set() -> PlotSet {
    let loss_history = (0..500)
        .map(|e| 0.5 * (-(e as f64) / 80.0).exp() + 2e-4)
        .collect();
    let mut pb_points = Vec::new();
    for (i, f) in [50, 100, 150].iter().enumerate() {
        for (j, r) in [0.02, 0.04, 0.06].iter().enumerate() {
            pb_points.push(PbPoint {
                label: format!("r={r:.2} f={f}"),
                p: vec![0.15 + 0.3 * j as f64, 0.1 + 0.35 * i as f64],
                group: format!("f_style={f}"),
            });
        }
    }
    let trail = |from: (f64, f64), to: (f64, f64)| {
        (0..12)
            .map(|k| {
                let a = k as f64 / 12.0;
                vec![from.0 + (to.0 - from.0) * a, from.1 + (to.1 - from.1) * a]
            })
            .collect()
    };
    let updated = vec![
        UpdatedPb {
            condition: "A".into(),
            p: vec![0.48, 0.52],
            trail: trail((0.5, 0.5), (0.48, 0.52)),
        },
        UpdatedPb {
            condition: "B-min".into(),
            p: vec![0.62, 0.12],
            trail: trail((0.5, 0.5), (0.62, 0.12)),
        },
        UpdatedPb {
            condition: "B-max".into(),
            p: vec![0.3, 0.85],
            trail: Vec::new(),
        },
    ];
    let curve = |label: String, k: f64, f: f64| {
        let theta_deg = (0..200)
            .map(|t| 45.0 * (1.0 - (-(t as f64) / k).exp()))
            .collect();
        let force_n = (0..200)
            .map(|t| f * (-(t as f64) / (k * 0.7)).exp() + 5.0)
            .collect();
        Curve {
            label,
            theta_deg,
            force_n,
        }
    };
    let demos = (0..9)
        .map(|i| {
            curve(
                format!("demo {i}"),
                15.0 + 4.0 * i as f64,
                40.0 + 10.0 * i as f64,
            )
        })
        .collect();
    let runs = vec![
        curve("A".into(), 25.0, 70.0),
        curve("B-min".into(), 40.0, 45.0),
        curve("B-max".into(), 12.0, 120.0),
    ];
    PlotSet {
        loss_history,
        pb_points,
        updated,
        demos,
        runs,
        theta_task_deg: 45.0,
    }
}

#[test]
fn loss_plot_writes_png_and_svg() {
    let dir = tempfile::tempdir().unwrap();
    let set = example_set();
    let out = plot_loss(&dir.path().join("loss"), &set.loss_history).unwrap();
    check_outputs(&out, &["Training loss", "epoch", "loss (log scale)"]);
}

#[test]
fn pb_space_plot_writes_png_and_svg() {
    let dir = tempfile::tempdir().unwrap();
    let set = example_set();
    let out = plot_pb_space(&dir.path().join("pb"), &set.pb_points, &set.updated).unwrap();
    check_outputs(
        &out,
        &[
            "Parametric bias space",
            "p1",
            "B-min",
            "r=0.04 f=100",
            "f_style=150",
            "update trail",
        ],
    );
}

#[test]
fn curves_plot_writes_png_and_svg() {
    let dir = tempfile::tempdir().unwrap();
    let set = example_set();
    let out = plot_curves(&dir.path().join("c"), &set.demos, &set.runs, 45.0).unwrap();
    check_outputs(
        &out,
        &[
            "angle θ [deg]",
            "||f|| [N]",
            "tick",
            "B-max",
            "demonstrations (9)",
            "task angle 45.0°",
        ],
    );
}

#[test]
fn panels_plot_writes_png_and_svg_with_every_panel_and_one_legend() {
    let dir = tempfile::tempdir().unwrap();
    let line = |legend: &str, group, bold, scale: f64| SeriesLine {
        legend: legend.into(),
        values: (0..40)
            .map(|i| scale * (i as f64 / 10.0).min(1.5))
            .collect(),
        group,
        bold,
    };
    let panels: Vec<SeriesPanel> = ["max, box yaw -17°", "min, box yaw 23°"]
        .iter()
        .map(|title| SeriesPanel {
            title: title.to_string(),
            lines: vec![
                line("before-1..3", 0, false, 1.0),
                line("before-ave", 0, true, 1.1),
                line("after-1..3", 3, false, 0.8),
                line("after-ave", 3, true, 0.9),
            ],
        })
        .collect();
    let out = plot_panels(
        &dir.path().join("td"),
        "θ distance",
        &panels,
        2,
        0.2,
        "dist [rad]",
    )
    .unwrap();
    check_outputs(
        &out,
        &[
            "θ distance",
            "max, box yaw -17°",
            "min, box yaw 23°",
            "time [s]",
            "dist [rad]",
            "before-ave",
            "after-1..3",
        ],
    );
    // The legend names each kind once, not once per panel.
    let svg = std::fs::read_to_string(&out[1]).unwrap();
    assert_eq!(svg.matches("\nbefore-ave\n").count(), 1, "{svg}");
}

#[test]
fn write_all_plots_writes_six_files_and_creates_dir() {
    let dir = tempfile::tempdir().unwrap();
    let sub = dir.path().join("nested").join("plots");
    let out = write_all_plots(&sub, &example_set()).unwrap();
    assert_eq!(out.len(), 6);
    for p in &out {
        assert!(std::fs::metadata(p).unwrap().len() > 0, "{p:?}");
    }
    // Optional: render the example for eyeballing.
    if let Some(d) = std::env::var_os("KATA_PLOT_DIR") {
        write_all_plots(Path::new(&d), &example_set()).unwrap();
    }
}

#[test]
fn stem_with_dots_keeps_its_name() {
    assert_eq!(
        with_suffix(Path::new("/x/run.v1"), "png"),
        PathBuf::from("/x/run.v1.png")
    );
}

#[test]
fn empty_inputs_do_not_panic() {
    let dir = tempfile::tempdir().unwrap();
    let out = write_all_plots(dir.path(), &PlotSet::default()).unwrap();
    assert_eq!(out.len(), 6);
    let svg = std::fs::read_to_string(&out[1]).unwrap();
    assert!(svg.contains("no finite positive loss values"));
    // Curves that exist but are empty, PB vectors of dimension 0.
    let c = Curve {
        label: "empty".into(),
        theta_deg: vec![],
        force_n: vec![],
    };
    plot_curves(
        &dir.path().join("c"),
        std::slice::from_ref(&c),
        std::slice::from_ref(&c),
        f64::NAN,
    )
    .unwrap();
    let p = PbPoint {
        label: "none".into(),
        p: vec![],
        group: "g".into(),
    };
    plot_pb_space(&dir.path().join("pb"), &[p], &[]).unwrap();
}

#[test]
fn nan_inf_and_constant_inputs_do_not_panic() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    plot_loss(
        &d.join("l1"),
        &[f64::NAN, 0.5, f64::INFINITY, -1.0, 0.0, 0.25],
    )
    .unwrap();
    plot_loss(&d.join("l2"), &[0.1; 10]).unwrap();
    plot_loss(&d.join("l3"), &[0.1]).unwrap();
    plot_loss(&d.join("l4"), &[f64::NAN; 4]).unwrap();
    let pts = vec![
        PbPoint {
            label: "nan".into(),
            p: vec![f64::NAN, 0.1],
            group: "a".into(),
        },
        PbPoint {
            label: "same".into(),
            p: vec![0.3, 0.3],
            group: "b".into(),
        },
    ];
    let up = vec![UpdatedPb {
        condition: "C".into(),
        p: vec![0.3, 0.3],
        trail: vec![vec![f64::INFINITY, 1.0], vec![0.3, 0.3]],
    }];
    let out = plot_pb_space(&d.join("pb"), &pts, &up).unwrap();
    check_outputs(&out, &["C", "same"]);
    let c = Curve {
        label: "flat".into(),
        theta_deg: vec![10.0, f64::NAN, 10.0, 10.0],
        force_n: vec![0.0; 4],
    };
    plot_curves(&d.join("c"), &[], &[c], f64::INFINITY).unwrap();
}

#[test]
fn pb_space_handles_1d_and_high_dimensional_p() {
    let dir = tempfile::tempdir().unwrap();
    let one = vec![
        PbPoint {
            label: "a".into(),
            p: vec![0.2],
            group: "g".into(),
        },
        PbPoint {
            label: "b".into(),
            p: vec![0.7],
            group: "g".into(),
        },
    ];
    let out = plot_pb_space(&dir.path().join("one"), &one, &[]).unwrap();
    check_outputs(&out, &["1-D PB"]);
    let four = vec![PbPoint {
        label: "a".into(),
        p: vec![0.2, 0.3, 0.4, 0.5],
        group: "g".into(),
    }];
    let up = vec![UpdatedPb {
        condition: "A".into(),
        p: vec![0.1, 0.2, 0.3, 0.4],
        trail: vec![],
    }];
    let out = plot_pb_space(&dir.path().join("four"), &four, &up).unwrap();
    check_outputs(&out, &["first 2 of 4 PB dimensions"]);
}

#[test]
fn draw_error_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let stem = dir.path().join("missing").join("loss");
    let err = plot_loss(&stem, &[1.0, 0.5]).unwrap_err();
    assert!(matches!(err, ReportError::Draw { .. }), "{err}");
    assert!(err.to_string().contains("loss.png"), "{err}");
}

#[test]
fn markdown_table_shape() {
    let rows = vec![
        vec!["A".to_string(), "1.0".to_string(), "x|y".to_string()],
        vec!["B".to_string()],
    ];
    let t = markdown_table(&["cond", "err", "note"], &rows);
    let lines: Vec<&str> = t.lines().collect();
    assert_eq!(lines.len(), 2 + rows.len());
    assert_eq!(lines[1], "| --- | --- | --- |");
    for l in &lines {
        let unescaped = l.replace("\\|", "");
        assert_eq!(unescaped.matches('|').count(), 4, "{l}");
    }
    assert!(lines[2].contains("x\\|y"));
    assert_eq!(lines[3], "| B |  |  |");
}

#[test]
fn fmt_opt_formats_and_dashes() {
    assert_eq!(fmt_opt(Some(1.23456), 2), "1.23");
    assert_eq!(fmt_opt(Some(2.0), 0), "2");
    assert_eq!(fmt_opt(None, 3), "—");
}
