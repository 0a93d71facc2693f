//! Feature statistics as LeRobot writes them (`compute_stats.py`): per
//! entry min, max, mean, population std, count and the quantiles q01, q10,
//! q50, q90, q99; for images per channel over every pixel scaled to [0, 1],
//! shaped `(3, 1, 1)`. kata computes them exactly (LeRobot estimates the
//! quantiles from histograms; for 8-bit pixels a 256-bin histogram is exact).

use std::collections::BTreeMap;

use serde_json::{json, Value};

/// The quantiles LeRobot reports, with their key names.
pub const QUANTILES: [(f64, &str); 5] = [
    (0.01, "q01"),
    (0.10, "q10"),
    (0.50, "q50"),
    (0.90, "q90"),
    (0.99, "q99"),
];

/// Statistics of a vector feature, by stat name (`min`, ..., `q99`) to
/// one value per entry (`count`: one value).
pub type Stats = BTreeMap<String, Vec<f64>>;

/// The `q`-quantile of sorted `v` with numpy's default (linear) rule.
fn quantile_sorted(v: &[f64], q: f64) -> f64 {
    let pos = q * (v.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = (lo + 1).min(v.len() - 1);
    v[lo] + (v[hi] - v[lo]) * (pos - lo as f64)
}

/// Statistics of `rows` (each of the same width); empty for no rows.
pub fn vector_stats(rows: &[&[f64]]) -> Stats {
    let mut out = Stats::new();
    let Some(width) = rows.first().map(|r| r.len()) else {
        return out;
    };
    let n = rows.len() as f64;
    let mut columns: Vec<Vec<f64>> = vec![Vec::with_capacity(rows.len()); width];
    for r in rows {
        for (c, v) in columns.iter_mut().zip(r.iter()) {
            c.push(*v);
        }
    }
    let mut put = |key: &str, v: Vec<f64>| {
        out.insert(key.to_string(), v);
    };
    let mean: Vec<f64> = columns.iter().map(|c| c.iter().sum::<f64>() / n).collect();
    let std = columns
        .iter()
        .zip(&mean)
        .map(|(c, m)| (c.iter().map(|v| (v - m).powi(2)).sum::<f64>() / n).sqrt())
        .collect();
    for c in &mut columns {
        c.sort_by(f64::total_cmp);
    }
    put("min", columns.iter().map(|c| c[0]).collect());
    put("max", columns.iter().map(|c| c[c.len() - 1]).collect());
    put("mean", mean);
    put("std", std);
    put("count", vec![n]);
    for (q, key) in QUANTILES {
        put(key, columns.iter().map(|c| quantile_sorted(c, q)).collect());
    }
    out
}

/// Running statistics of RGB8 frames, per channel.
#[derive(Debug, Clone)]
pub struct ImageStats {
    /// Pixel counts per channel and byte value.
    histogram: [[u64; 256]; 3],
    /// Frames seen.
    frames: u64,
}

impl Default for ImageStats {
    fn default() -> Self {
        ImageStats {
            histogram: [[0; 256]; 3],
            frames: 0,
        }
    }
}

impl ImageStats {
    /// Add one frame's `rgb` bytes (R G B per pixel).
    pub fn add(&mut self, rgb: &[u8]) {
        for px in rgb.chunks_exact(3) {
            for (c, v) in px.iter().enumerate() {
                self.histogram[c][*v as usize] += 1;
            }
        }
        self.frames += 1;
    }

    /// The statistics as LeRobot's `stats.json` holds them: each stat
    /// shaped `(3, 1, 1)` (`count`: the frames, shaped `(1,)`); `None`
    /// before any frame.
    pub fn to_json(&self) -> Option<Value> {
        if self.frames == 0 {
            return None;
        }
        let per_channel = |f: &dyn Fn(&[u64; 256]) -> f64| -> Value {
            Value::Array(
                self.histogram
                    .iter()
                    .map(|h| json!([[f(h)]]))
                    .collect::<Vec<_>>(),
            )
        };
        let total = |h: &[u64; 256]| h.iter().sum::<u64>() as f64;
        let mean = |h: &[u64; 256]| {
            h.iter()
                .enumerate()
                .map(|(v, &n)| v as f64 / 255.0 * n as f64)
                .sum::<f64>()
                / total(h)
        };
        let std = |h: &[u64; 256]| {
            let m = mean(h);
            (h.iter()
                .enumerate()
                .map(|(v, &n)| (v as f64 / 255.0 - m).powi(2) * n as f64)
                .sum::<f64>()
                / total(h))
            .sqrt()
        };
        let min = |h: &[u64; 256]| h.iter().position(|&n| n > 0).unwrap_or(0) as f64 / 255.0;
        let max = |h: &[u64; 256]| h.iter().rposition(|&n| n > 0).unwrap_or(0) as f64 / 255.0;
        let mut out = serde_json::Map::new();
        out.insert("min".into(), per_channel(&min));
        out.insert("max".into(), per_channel(&max));
        out.insert("mean".into(), per_channel(&mean));
        out.insert("std".into(), per_channel(&std));
        out.insert("count".into(), json!([self.frames]));
        for (q, key) in QUANTILES {
            out.insert(
                key.into(),
                per_channel(&|h: &[u64; 256]| histogram_quantile(h, q) / 255.0),
            );
        }
        Some(Value::Object(out))
    }
}

/// The `q`-quantile (numpy's linear rule) of the values a histogram of
/// byte values counts.
fn histogram_quantile(h: &[u64; 256], q: f64) -> f64 {
    let n: u64 = h.iter().sum();
    let pos = q * (n - 1) as f64;
    let lo = pos.floor() as u64;
    let value_at = |i: u64| {
        let mut seen = 0;
        for (v, &c) in h.iter().enumerate() {
            seen += c;
            if seen > i {
                return v as f64;
            }
        }
        255.0
    };
    let (a, b) = (value_at(lo), value_at((lo + 1).min(n - 1)));
    a + (b - a) * (pos - lo as f64)
}

/// `stats` as a JSON object (stat name to list).
pub fn stats_json(stats: &Stats) -> Value {
    Value::Object(
        stats
            .iter()
            .map(|(k, v)| {
                let value = if k == "count" {
                    json!(v.iter().map(|c| *c as u64).collect::<Vec<_>>())
                } else {
                    json!(v)
                };
                (k.clone(), value)
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vector_stats_match_numpy_on_a_small_table() {
        let rows: Vec<Vec<f64>> = vec![vec![1.0, 10.0], vec![2.0, 30.0], vec![4.0, 20.0]];
        let refs: Vec<&[f64]> = rows.iter().map(|r| r.as_slice()).collect();
        let s = vector_stats(&refs);
        assert_eq!(s["min"], vec![1.0, 10.0]);
        assert_eq!(s["max"], vec![4.0, 30.0]);
        assert!((s["mean"][0] - 7.0 / 3.0).abs() < 1e-12);
        // numpy: np.std([1, 2, 4]) = 1.247219128924647
        assert!((s["std"][0] - 1.247_219_128_924_647).abs() < 1e-12);
        assert_eq!(s["count"], vec![3.0]);
        // numpy: np.quantile([1, 2, 4], 0.9) = 3.6; np.quantile([10, 30, 20], 0.1) = 12.0
        assert!((s["q90"][0] - 3.6).abs() < 1e-12);
        assert!((s["q10"][1] - 12.0).abs() < 1e-12);
        assert_eq!(s["q50"], vec![2.0, 20.0]);
    }

    #[test]
    fn image_stats_are_exact_per_channel() {
        let mut s = ImageStats::default();
        // Two pixels: (0, 255, 51) and (255, 255, 102).
        s.add(&[0, 255, 51, 255, 255, 102]);
        let v = s.to_json().unwrap();
        assert_eq!(v["min"], json!([[[0.0]], [[1.0]], [[0.2]]]));
        assert_eq!(v["max"], json!([[[1.0]], [[1.0]], [[0.4]]]));
        assert_eq!(v["mean"][0], json!([[0.5]]));
        assert_eq!(v["std"][0], json!([[0.5]]));
        assert_eq!(v["count"], json!([1]));
        // np.quantile([0, 1], 0.1) = 0.1
        let q10 = v["q10"][0][0][0].as_f64().unwrap();
        assert!((q10 - 0.1).abs() < 1e-12);
        assert!(ImageStats::default().to_json().is_none());
    }
}
