//! Per-channel z-score normalisation of `x = (s, u)`, stored with the model.

use serde::{Deserialize, Serialize};

/// Mean and population standard deviation of each channel of `x`, over all
/// valid training steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normalizer {
    /// Channel means, in physical units.
    pub mean: Vec<f64>,
    /// Channel population standard deviations, in physical units (never 0).
    pub std: Vec<f64>,
}

/// Smallest std used, so constant channels do not divide by zero.
const MIN_STD: f64 = 1e-8;

impl Normalizer {
    /// Fit to rows of `x` (each row one step, all rows valid).
    pub fn fit<'a>(rows: impl IntoIterator<Item = &'a [f64]>, n_x: usize) -> Self {
        let mut sum = vec![0.0; n_x];
        let mut sum_sq = vec![0.0; n_x];
        let mut n = 0usize;
        for row in rows {
            for (c, &v) in row.iter().take(n_x).enumerate() {
                sum[c] += v;
                sum_sq[c] += v * v;
            }
            n += 1;
        }
        let n = n.max(1) as f64;
        let mean: Vec<f64> = sum.iter().map(|s| s / n).collect();
        let std = sum_sq
            .iter()
            .zip(&mean)
            .map(|(sq, m)| (sq / n - m * m).max(0.0).sqrt().max(MIN_STD))
            .collect();
        Self { mean, std }
    }
    /// Number of channels.
    pub fn len(&self) -> usize {
        self.mean.len()
    }
    /// True when it has no channels.
    pub fn is_empty(&self) -> bool {
        self.mean.is_empty()
    }
    /// Physical row -> z-scores (written into `out`).
    pub fn to_z(&self, x: &[f64], out: &mut [f32]) {
        for c in 0..self.len() {
            out[c] = ((x[c] - self.mean[c]) / self.std[c]) as f32;
        }
    }
    /// z-scores -> physical row.
    pub fn from_z(&self, z: &[f32]) -> Vec<f64> {
        (0..self.len())
            .map(|c| z[c] as f64 * self.std[c] + self.mean[c])
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fit_gives_population_moments_and_round_trips() {
        let rows = [vec![1.0, 5.0], vec![3.0, 5.0]];
        let n = Normalizer::fit(rows.iter().map(|r| r.as_slice()), 2);
        assert_eq!(n.mean, vec![2.0, 5.0]);
        assert!((n.std[0] - 1.0).abs() < 1e-12);
        assert_eq!(n.std[1], MIN_STD);
        let mut z = [0.0f32; 2];
        n.to_z(&[3.0, 5.0], &mut z);
        assert_eq!(z, [1.0, 0.0]);
        let back = n.from_z(&z);
        assert!((back[0] - 3.0).abs() < 1e-6 && (back[1] - 5.0).abs() < 1e-6);
    }
}
