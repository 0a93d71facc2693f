//! What the camera experiments' reports (`pr2-box`, `musashi-box`) share:
//! the paper's before/after figure of a per-tick series, its CSV, and a
//! sheet of camera frames over their reconstructions.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use std::collections::BTreeMap;

use super::{plot_pb_space, PbPoint, SeriesLine, UpdatedPb};
use crate::experiment::pipeline::YawResult;
use crate::experiment::ExperimentError;
use crate::wire::image::{encode_png, Frame};

/// Write `bytes` to `path` atomically; returns the path.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<PathBuf, ExperimentError> {
    crate::durable::write_atomic(path, bytes).map_err(|e| ExperimentError::write(path, e))?;
    Ok(path.to_path_buf())
}

/// Create `dir` and write `metrics` into it as pretty `metrics.json`;
/// returns its path.
pub fn write_metrics_json(
    dir: &Path,
    metrics: &impl serde::Serialize,
) -> Result<PathBuf, ExperimentError> {
    std::fs::create_dir_all(dir).map_err(|e| ExperimentError::write(dir, e))?;
    let path = dir.join("metrics.json");
    let json = serde_json::to_vec_pretty(metrics).map_err(|e| ExperimentError::write(&path, e))?;
    write_file(&path, &json)
}

/// Per tick, the mean over the series that reach it.
pub fn mean_series(series: &[&[f64]]) -> Vec<f64> {
    let len = series.iter().map(|s| s.len()).max().unwrap_or(0);
    (0..len)
        .map(|i| {
            let at: Vec<f64> = series.iter().filter_map(|s| s.get(i).copied()).collect();
            at.iter().sum::<f64>() / at.len().max(1) as f64
        })
        .collect()
}

/// The lines of one before/after panel of the paper's figure: every trial
/// thin, each group's average bold.
pub fn before_after_lines(before: &[&[f64]], after: &[&[f64]]) -> Vec<SeriesLine> {
    let mut lines = Vec::new();
    for (when, group, trials) in [("before", 0, before), ("after", 3, after)] {
        for t in trials {
            lines.push(SeriesLine {
                legend: format!("{when}-1..{}", trials.len()),
                values: t.to_vec(),
                group,
                bold: false,
            });
        }
        if !trials.is_empty() {
            lines.push(SeriesLine {
                legend: format!("{when}-ave"),
                values: mean_series(trials),
                group,
                bold: true,
            });
        }
    }
    lines
}

/// Per-tick series as CSV: a `tick` column, then one column each (empty
/// past a series' end).
pub fn series_csv(columns: &[(String, &[f64])]) -> String {
    let rows = columns.iter().map(|(_, c)| c.len()).max().unwrap_or(0);
    let mut csv = String::from("tick");
    for (name, _) in columns {
        let _ = write!(csv, ",{name}");
    }
    csv.push('\n');
    for t in 0..rows {
        let _ = write!(csv, "{t}");
        for (_, c) in columns {
            match c.get(t) {
                Some(v) => {
                    let _ = write!(csv, ",{v:.5}");
                }
                None => csv.push(','),
            }
        }
        csv.push('\n');
    }
    csv
}

/// The PB space (`pb_space.png` and `.svg` in `dir`): every trained `p_k`,
/// labelled by its demonstration's speed and box yaw and coloured by its
/// speed, below `speed_bins[0]`, below `speed_bins[1]` or above; and every
/// online update's trail and end, per condition and yaw.
pub fn write_pb_space<T>(
    dir: &Path,
    pks: &[Vec<f64>],
    labels: &[BTreeMap<String, String>],
    speed_bins: [f64; 2],
    conditions: &BTreeMap<String, Vec<YawResult<T>>>,
) -> Result<Vec<PathBuf>, ExperimentError> {
    let points: Vec<PbPoint> = pks
        .iter()
        .zip(labels)
        .map(|(p, l)| {
            let num =
                |key: &str| -> f64 { l.get(key).and_then(|s| s.parse().ok()).unwrap_or(f64::NAN) };
            let (speed, yaw) = (num("speed"), num("yaw_deg"));
            let [slow, fast] = speed_bins;
            let bin = if speed < slow {
                format!("slow (<{slow})")
            } else if speed < fast {
                "medium".to_string()
            } else {
                format!("fast (>={fast})")
            };
            PbPoint {
                label: format!("{speed:.2}x {yaw:.0}deg"),
                p: p.clone(),
                group: format!("speed {bin}"),
            }
        })
        .collect();
    let updated: Vec<UpdatedPb> = conditions
        .iter()
        .flat_map(|(name, ys)| {
            ys.iter().map(move |y| UpdatedPb {
                condition: format!("{name} {:.0}deg", y.yaw_deg),
                p: y.p_after.clone(),
                trail: y.p_trail.clone(),
            })
        })
        .collect();
    let stem = dir.join("pb_space");
    plot_pb_space(&stem, &points, &updated).map_err(|e| ExperimentError::write(&stem, e))
}

/// Camera frames (top row) over their reconstructions (bottom row), as one
/// frame.
pub fn frame_sheet(pairs: &[(Frame, Frame)]) -> Option<Frame> {
    let (first, _) = pairs.first()?;
    let (w, h) = (first.width as usize, first.height as usize);
    let cols = pairs.len();
    let mut rgb = vec![0u8; cols * w * 2 * h * 3];
    for (c, (orig, recon)) in pairs.iter().enumerate() {
        for (r, f) in [orig, recon].into_iter().enumerate() {
            if f.width as usize != w || f.height as usize != h {
                return None;
            }
            for y in 0..h {
                let src = &f.rgb[y * w * 3..(y + 1) * w * 3];
                let row = r * h + y;
                let at = (row * cols * w + c * w) * 3;
                rgb[at..at + w * 3].copy_from_slice(src);
            }
        }
    }
    Frame::new((cols * w) as u32, (2 * h) as u32, rgb).ok()
}

/// Write [`frame_sheet`] of `pairs`, three times enlarged, as
/// `frames.png` in `dir`; `None` when there are no frames.
pub fn write_frame_sheet(
    dir: &Path,
    pairs: &[(Frame, Frame)],
) -> Result<Option<PathBuf>, ExperimentError> {
    let Some(sheet) = frame_sheet(pairs) else {
        return Ok(None);
    };
    let path = dir.join("frames.png");
    let png = encode_png(&sheet.clone().resized(sheet.width * 3, sheet.height * 3))
        .map_err(|e| ExperimentError::write(&path, e))?;
    write_file(&path, &png).map(Some)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mean_of_uneven_series_averages_what_reaches_each_tick() {
        let (a, b) = ([1.0, 2.0, 3.0], [3.0, 4.0]);
        assert_eq!(mean_series(&[&a, &b]), vec![2.0, 3.0, 3.0]);
        let lines = before_after_lines(&[&a, &b], &[&b]);
        assert_eq!(lines.len(), 5);
        assert!(lines[2].bold && lines[4].bold && !lines[3].bold);
        assert_eq!(lines[3].group, 3);
        let csv = series_csv(&[("a".into(), &a), ("b".into(), &b)]);
        assert_eq!(
            csv,
            "tick,a,b\n0,1.00000,3.00000\n1,2.00000,4.00000\n2,3.00000,\n"
        );
    }
}
